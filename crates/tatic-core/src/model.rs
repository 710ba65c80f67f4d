//! The immutable robot model: a serial chain of bodies, one per modelled joint. Links that are
//! rigidly attached (fixed joints, or movable joints the user chose not to model, which are
//! locked at 0) are merged into the body that carries them, as Pinocchio does with frames.

use crate::error::{Error, Result};
use crate::spatial::{Inertia, Se3, Vec3};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    Revolute,
    Prismatic,
}

#[derive(Clone, Debug)]
pub struct Body {
    /// Name of the joint that moves this body.
    pub joint_name: String,
    /// Name of the URDF link the body is named after (the joint's child link).
    pub link_name: String,
    pub kind: JointKind,
    /// Unit joint axis in the body frame (URDF: the joint frame is the child link frame).
    pub axis: Vec3,
    /// Placement of the joint frame in the parent body's frame at q = 0.
    pub placement: Se3,
    /// Inertia of the body and everything rigidly attached to it, in the body frame.
    pub inertia: Inertia,
}

/// A link's contact shell for the on-link position fit: the centreline from `a` (s = 0, link
/// base) to `b` (s = 1, link tip) in link coordinates, and the shell radius.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactSegment {
    pub a: Vec3,
    pub b: Vec3,
    pub radius: f64,
}

impl ContactSegment {
    #[inline]
    pub fn point(&self, s: f64) -> Vec3 {
        self.a + (self.b - self.a) * s
    }
}

/// Viscous plus smoothed-Coulomb joint friction, tau_f = Fv qd + Fc tanh(qd / v_c).
#[derive(Clone, Debug, PartialEq)]
pub struct Friction {
    pub viscous: Vec<f64>,
    pub coulomb: Vec<f64>,
    pub coulomb_velocity: f64,
}

impl Friction {
    pub fn zero(n: usize) -> Self {
        Self { viscous: vec![0.0; n], coulomb: vec![0.0; n], coulomb_velocity: 0.02 }
    }

    pub fn validate(&self, n: usize) -> Result<()> {
        if self.viscous.len() != n || self.coulomb.len() != n {
            return Err(Error::Config(format!(
                "friction: viscous and coulomb need {n} values each, got {} and {}",
                self.viscous.len(),
                self.coulomb.len()
            )));
        }
        let all = self.viscous.iter().chain(self.coulomb.iter());
        if all.clone().any(|x| !x.is_finite() || *x < 0.0) {
            return Err(Error::Config("friction coefficients must be finite and >= 0".into()));
        }
        if !(self.coulomb_velocity.is_finite() && self.coulomb_velocity > 0.0) {
            return Err(Error::Config("friction: coulomb_velocity must be > 0".into()));
        }
        Ok(())
    }

    #[inline]
    pub fn torque_into(&self, qd: &[f64], out: &mut [f64]) {
        for j in 0..qd.len() {
            out[j] = self.viscous[j] * qd[j] + self.coulomb[j] * (qd[j] / self.coulomb_velocity).tanh();
        }
    }
}

/// Where a named URDF link sits: on which body (None: the fixed base) and with what offset.
#[derive(Clone, Debug)]
pub struct Frame {
    pub name: String,
    pub body: Option<usize>,
    pub placement: Se3,
}

#[derive(Clone, Debug)]
pub struct Model {
    pub name: String,
    pub bodies: Vec<Body>,
    /// Every URDF link, including merged ones.
    pub frames: Vec<Frame>,
    pub gravity: Vec3,
    /// One optional contact segment per body.
    pub contact: Vec<ContactSegment>,
    pub friction: Friction,
}

impl Model {
    #[inline]
    pub fn dof(&self) -> usize {
        self.bodies.len()
    }

    pub fn joint_names(&self) -> Vec<String> {
        self.bodies.iter().map(|b| b.joint_name.clone()).collect()
    }

    pub fn link_names(&self) -> Vec<String> {
        self.bodies.iter().map(|b| b.link_name.clone()).collect()
    }

    /// Index of a body (one of `link_names`) by name.
    pub fn body_index(&self, link: &str) -> Result<usize> {
        self.bodies
            .iter()
            .position(|b| b.link_name == link)
            .ok_or_else(|| Error::UnknownLink(link.to_string()))
    }

    pub fn check_body_index(&self, index: i64) -> Result<usize> {
        if index >= 0 && (index as usize) < self.dof() {
            Ok(index as usize)
        } else {
            Err(Error::LinkIndex { index, n: self.dof() })
        }
    }

    pub fn frame(&self, link: &str) -> Result<&Frame> {
        self.frames.iter().find(|f| f.name == link).ok_or_else(|| Error::UnknownLink(link.to_string()))
    }

    /// Default contact segments: from the body origin to the next body's joint origin, which
    /// is where a link's material runs on most arms; the last body reaches its farthest
    /// attached frame. Radius 5 cm. A robot file should override these.
    pub fn default_contact(bodies: &[Body], frames: &[Frame]) -> Vec<ContactSegment> {
        let n = bodies.len();
        (0..n)
            .map(|i| {
                let b = if i + 1 < n {
                    bodies[i + 1].placement.pos
                } else {
                    frames
                        .iter()
                        .filter(|f| f.body == Some(i))
                        .map(|f| f.placement.pos)
                        .max_by(|x, y| x.norm().total_cmp(&y.norm()))
                        .unwrap_or_else(Vec3::zeros)
                };
                ContactSegment { a: Vec3::zeros(), b, radius: 0.05 }
            })
            .collect()
    }

    pub fn set_contact(&mut self, body: usize, seg: ContactSegment) -> Result<()> {
        let ok = seg.a.iter().chain(seg.b.iter()).all(|x| x.is_finite())
            && seg.radius.is_finite()
            && seg.radius >= 0.0;
        if !ok {
            return Err(Error::Config(format!(
                "contact segment of '{}' must be finite with radius >= 0",
                self.bodies[body].link_name
            )));
        }
        self.contact[body] = seg;
        Ok(())
    }

    pub fn set_friction(&mut self, friction: Friction) -> Result<()> {
        friction.validate(self.dof())?;
        self.friction = friction;
        Ok(())
    }
}
