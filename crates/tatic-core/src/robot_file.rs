//! tatic's per-robot data file (`<urdf stem>.tatic.json`, schema `tatic.robot/1`): contact
//! segments per link and joint friction, the parts of a robot a URDF cannot describe.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::error::{Error, Result};
use crate::model::{ContactSegment, Friction, Model};
use crate::spatial::Vec3;

pub const SCHEMA: &str = "tatic.robot/1";

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Segment {
    a: [f64; 3],
    b: [f64; 3],
    radius: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FrictionSpec {
    viscous: Vec<f64>,
    coulomb: Vec<f64>,
    coulomb_velocity: f64,
}

#[derive(Debug, Deserialize)]
struct RobotFile {
    schema: String,
    #[serde(default)]
    contact: BTreeMap<String, Segment>,
    friction: Option<FrictionSpec>,
}

/// The data file that sits next to a URDF by convention, if there is one.
pub fn sibling_of(urdf: &Path) -> Option<PathBuf> {
    let stem = urdf.file_stem()?.to_str()?;
    let p = urdf.with_file_name(format!("{stem}.tatic.json"));
    p.is_file().then_some(p)
}

pub fn apply_file(model: &mut Model, path: &Path) -> Result<()> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::Config(format!("cannot read robot file '{}': {e}", path.display())))?;
    apply_str(model, &text).map_err(|e| Error::Config(format!("robot file '{}': {e}", path.display())))
}

pub fn apply_str(model: &mut Model, text: &str) -> Result<()> {
    let file: RobotFile = serde_json::from_str(text).map_err(|e| Error::Config(e.to_string()))?;
    if file.schema != SCHEMA {
        return Err(Error::Config(format!("schema is '{}', expected '{SCHEMA}'", file.schema)));
    }
    for (link, seg) in &file.contact {
        let body = model.body_index(link)?;
        let seg = ContactSegment { a: Vec3::from(seg.a), b: Vec3::from(seg.b), radius: seg.radius };
        model.set_contact(body, seg)?;
    }
    if let Some(f) = file.friction {
        model.set_friction(Friction {
            viscous: f.viscous,
            coulomb: f.coulomb,
            coulomb_velocity: f.coulomb_velocity,
        })?;
    }
    Ok(())
}
