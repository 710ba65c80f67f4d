//! Builds a [`Model`] from a URDF: finds the serial chain, merges rigidly attached links into
//! the body that carries them, and locks movable joints that are not modelled at 0.

use std::collections::HashMap;
use std::path::Path;

use crate::error::{Error, Result};
use crate::model::{Body, Frame, Friction, JointKind, Model};
use crate::spatial::{rpy, Inertia, Mat3, Se3, Vec3};

fn pose(p: &urdf_rs::Pose) -> Se3 {
    Se3::new(rpy(p.rpy[0], p.rpy[1], p.rpy[2]), Vec3::new(p.xyz[0], p.xyz[1], p.xyz[2]))
}

fn is_movable(j: &urdf_rs::Joint) -> bool {
    matches!(
        j.joint_type,
        urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous | urdf_rs::JointType::Prismatic
    )
}

fn link_inertia(link: &urdf_rs::Link) -> Result<Inertia> {
    let inl = &link.inertial;
    let m = inl.mass.value;
    let i = &inl.inertia;
    let vals = [m, i.ixx, i.ixy, i.ixz, i.iyy, i.iyz, i.izz];
    if vals.iter().any(|x| !x.is_finite()) || m < 0.0 {
        return Err(Error::Urdf(format!("link '{}' has a non-finite or negative inertial", link.name)));
    }
    let frame = pose(&inl.origin);
    let tensor = Mat3::new(i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz);
    let i_com = frame.rot * tensor * frame.rot.transpose();
    Ok(Inertia::from_com(m, frame.pos, i_com))
}

/// Loads a URDF file. `joints`: names of the joints to model, base to tip; `None` picks the
/// chain of movable joints from the root to the deepest leaf (it must be unambiguous).
pub fn model_from_urdf_file(path: &Path, joints: Option<&[String]>) -> Result<Model> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::Urdf(format!("cannot read '{}': {e}", path.display())))?;
    model_from_urdf_str(&text, joints)
}

pub fn model_from_urdf_str(text: &str, joints: Option<&[String]>) -> Result<Model> {
    let robot = urdf_rs::read_from_string(text).map_err(|e| Error::Urdf(format!("cannot parse: {e}")))?;
    build(&robot, joints)
}

struct Tree<'a> {
    robot: &'a urdf_rs::Robot,
    link_index: HashMap<&'a str, usize>,
    /// Joint index whose child is the link, per link.
    parent_joint: Vec<Option<usize>>,
    /// Joint indices leaving each link.
    children: Vec<Vec<usize>>,
    root: usize,
}

impl<'a> Tree<'a> {
    fn new(robot: &'a urdf_rs::Robot) -> Result<Self> {
        if robot.links.is_empty() {
            return Err(Error::Urdf("no links".into()));
        }
        let mut link_index = HashMap::new();
        for (i, l) in robot.links.iter().enumerate() {
            if link_index.insert(l.name.as_str(), i).is_some() {
                return Err(Error::Urdf(format!("duplicate link '{}'", l.name)));
            }
        }
        let mut parent_joint = vec![None; robot.links.len()];
        let mut children = vec![Vec::new(); robot.links.len()];
        let mut names = HashMap::new();
        for (ji, j) in robot.joints.iter().enumerate() {
            if names.insert(j.name.as_str(), ji).is_some() {
                return Err(Error::Urdf(format!("duplicate joint '{}'", j.name)));
            }
            let p = *link_index.get(j.parent.link.as_str()).ok_or_else(|| {
                Error::Urdf(format!("joint '{}' names unknown parent link '{}'", j.name, j.parent.link))
            })?;
            let c = *link_index.get(j.child.link.as_str()).ok_or_else(|| {
                Error::Urdf(format!("joint '{}' names unknown child link '{}'", j.name, j.child.link))
            })?;
            if parent_joint[c].is_some() {
                return Err(Error::Urdf(format!(
                    "link '{}' has more than one parent joint: not a tree",
                    j.child.link
                )));
            }
            match j.joint_type {
                urdf_rs::JointType::Floating | urdf_rs::JointType::Planar | urdf_rs::JointType::Spherical => {
                    return Err(Error::Urdf(format!(
                        "joint '{}' is {:?}: only revolute, continuous, prismatic and fixed joints are supported",
                        j.name, j.joint_type
                    )))
                }
                _ => {}
            }
            parent_joint[c] = Some(ji);
            children[p].push(ji);
        }
        let roots: Vec<usize> = (0..robot.links.len()).filter(|&i| parent_joint[i].is_none()).collect();
        if roots.len() != 1 {
            return Err(Error::Urdf(format!(
                "expected one root link, found {} ({})",
                roots.len(),
                roots.iter().map(|&i| robot.links[i].name.as_str()).collect::<Vec<_>>().join(", ")
            )));
        }
        let tree = Tree { robot, link_index, parent_joint, children, root: roots[0] };
        tree.check_acyclic()?;
        Ok(tree)
    }

    fn check_acyclic(&self) -> Result<()> {
        let mut seen = vec![false; self.robot.links.len()];
        let mut stack = vec![self.root];
        let mut count = 0;
        while let Some(l) = stack.pop() {
            if seen[l] {
                return Err(Error::Urdf("kinematic loop".into()));
            }
            seen[l] = true;
            count += 1;
            for &j in &self.children[l] {
                stack.push(self.link_index[self.robot.joints[j].child.link.as_str()]);
            }
        }
        if count != self.robot.links.len() {
            return Err(Error::Urdf("some links are not connected to the root (kinematic loop)".into()));
        }
        Ok(())
    }

    fn child_of(&self, joint: usize) -> usize {
        self.link_index[self.robot.joints[joint].child.link.as_str()]
    }

    /// Movable joints from the root to `link`.
    fn movable_path(&self, link: usize) -> Vec<usize> {
        let mut out = Vec::new();
        let mut l = link;
        while let Some(j) = self.parent_joint[l] {
            let joint = &self.robot.joints[j];
            if is_movable(joint) && joint.mimic.is_none() {
                out.push(j);
            }
            l = self.link_index[joint.parent.link.as_str()];
        }
        out.reverse();
        out
    }

    fn default_chain(&self) -> Result<Vec<usize>> {
        let leaves = (0..self.robot.links.len()).filter(|&l| self.children[l].is_empty());
        let mut best: Vec<usize> = Vec::new();
        let mut rival: Option<Vec<usize>> = None;
        for leaf in leaves {
            let path = self.movable_path(leaf);
            if path.len() > best.len() {
                best = path;
                rival = None;
            } else if path.len() == best.len() && path != best && !path.is_empty() {
                rival = Some(path);
            }
        }
        if let Some(r) = rival {
            let names = |p: &[usize]| {
                p.iter().map(|&j| self.robot.joints[j].name.as_str()).collect::<Vec<_>>().join(",")
            };
            return Err(Error::Urdf(format!(
                "the URDF has several movable chains of equal length ([{}] and [{}]); pass joints=[...]",
                names(&best),
                names(&r)
            )));
        }
        if best.is_empty() {
            return Err(Error::Urdf("no movable joints".into()));
        }
        Ok(best)
    }
}

fn build(robot: &urdf_rs::Robot, joints: Option<&[String]>) -> Result<Model> {
    let tree = Tree::new(robot)?;
    let chain: Vec<usize> = match joints {
        None => tree.default_chain()?,
        Some(names) => {
            if names.is_empty() {
                return Err(Error::Urdf("joints=[] selects no joint".into()));
            }
            let mut out = Vec::with_capacity(names.len());
            for n in names {
                let ji = robot
                    .joints
                    .iter()
                    .position(|j| &j.name == n)
                    .ok_or_else(|| Error::Urdf(format!("unknown joint '{n}'")))?;
                if !is_movable(&robot.joints[ji]) {
                    return Err(Error::Urdf(format!("joint '{n}' is fixed and cannot be modelled")));
                }
                if out.contains(&ji) {
                    return Err(Error::Urdf(format!("joint '{n}' listed twice")));
                }
                out.push(ji);
            }
            out
        }
    };
    let body_of_joint: HashMap<usize, usize> = chain.iter().enumerate().map(|(b, &j)| (j, b)).collect();

    let mut bodies: Vec<Option<Body>> = vec![None; chain.len()];
    let mut inertias = vec![Inertia::ZERO; chain.len()];
    let mut frames = Vec::with_capacity(robot.links.len());
    // Depth-first walk carrying (link, the body it is rigidly attached to, placement in it).
    let mut stack: Vec<(usize, Option<usize>, Se3)> = vec![(tree.root, None, Se3::IDENTITY)];
    while let Some((link, body, placement)) = stack.pop() {
        let l = &robot.links[link];
        frames.push(Frame { name: l.name.clone(), body, placement });
        if let Some(b) = body {
            inertias[b] = inertias[b].add(&link_inertia(l)?.to_parent(&placement));
        } else {
            link_inertia(l)?; // validated even though the fixed base carries no dynamics
        }
        for &ji in &tree.children[link] {
            let joint = &robot.joints[ji];
            let origin = placement.compose(&pose(&joint.origin));
            let child = tree.child_of(ji);
            if let Some(&b) = body_of_joint.get(&ji) {
                let expected_parent = if b == 0 { None } else { Some(b - 1) };
                if body != expected_parent {
                    return Err(Error::Urdf(format!(
                        "joint '{}' is not next along the chain: joints must be listed base to tip on one serial chain",
                        joint.name
                    )));
                }
                let a = Vec3::new(joint.axis.xyz[0], joint.axis.xyz[1], joint.axis.xyz[2]);
                let norm = a.norm();
                if !(norm.is_finite() && norm > 1e-12) {
                    return Err(Error::Urdf(format!("joint '{}' has a zero or invalid axis", joint.name)));
                }
                let kind = if joint.joint_type == urdf_rs::JointType::Prismatic {
                    JointKind::Prismatic
                } else {
                    JointKind::Revolute
                };
                bodies[b] = Some(Body {
                    joint_name: joint.name.clone(),
                    link_name: robot.links[child].name.clone(),
                    kind,
                    axis: a / norm,
                    placement: origin,
                    inertia: Inertia::ZERO,
                });
                stack.push((child, Some(b), Se3::IDENTITY));
            } else {
                // Fixed, or movable but not modelled: locked at q = 0.
                stack.push((child, body, origin));
            }
        }
    }
    let mut out = Vec::with_capacity(chain.len());
    for (b, body) in bodies.into_iter().enumerate() {
        let mut body = body.ok_or_else(|| {
            Error::Urdf(format!(
                "joint '{}' is not reachable along the chain from the root",
                robot.joints[chain[b]].name
            ))
        })?;
        body.inertia = inertias[b];
        out.push(body);
    }
    let n = out.len();
    let contact = Model::default_contact(&out, &frames);
    Ok(Model {
        name: robot.name.clone(),
        bodies: out,
        frames,
        gravity: Vec3::new(0.0, 0.0, -9.81),
        contact,
        friction: Friction::zero(n),
    })
}
