//! Spatial algebra on (angular, linear) pairs of 3-vectors, without 6x6 matrices in the hot
//! path. Conventions follow Featherstone: a motion is (w, v) with v the velocity of the point
//! at the frame origin; a force is (n, f) with n the moment about the origin.

use nalgebra::{Matrix3, Matrix6, Vector3};

pub type Vec3 = Vector3<f64>;
pub type Mat3 = Matrix3<f64>;

#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Motion {
    pub w: Vec3,
    pub v: Vec3,
}

#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Force {
    pub n: Vec3,
    pub f: Vec3,
}

impl Motion {
    pub const ZERO: Motion = Motion { w: Vec3::new(0.0, 0.0, 0.0), v: Vec3::new(0.0, 0.0, 0.0) };

    #[inline]
    pub fn new(w: Vec3, v: Vec3) -> Self {
        Self { w, v }
    }

    /// Motion cross product `self × m`.
    #[inline]
    pub fn cross(&self, m: &Motion) -> Motion {
        Motion { w: self.w.cross(&m.w), v: self.w.cross(&m.v) + self.v.cross(&m.w) }
    }

    /// Force cross product `self ×* h`.
    #[inline]
    pub fn cross_force(&self, h: &Force) -> Force {
        Force { n: self.w.cross(&h.n) + self.v.cross(&h.f), f: self.w.cross(&h.f) }
    }

    #[inline]
    pub fn dot(&self, h: &Force) -> f64 {
        self.w.dot(&h.n) + self.v.dot(&h.f)
    }

    #[inline]
    pub fn scale(&self, s: f64) -> Motion {
        Motion { w: self.w * s, v: self.v * s }
    }
}

impl std::ops::Add for Motion {
    type Output = Motion;
    #[inline]
    fn add(self, o: Motion) -> Motion {
        Motion { w: self.w + o.w, v: self.v + o.v }
    }
}

impl std::ops::Sub for Motion {
    type Output = Motion;
    #[inline]
    fn sub(self, o: Motion) -> Motion {
        Motion { w: self.w - o.w, v: self.v - o.v }
    }
}

impl Force {
    pub const ZERO: Force = Force { n: Vec3::new(0.0, 0.0, 0.0), f: Vec3::new(0.0, 0.0, 0.0) };
}

impl std::ops::Add for Force {
    type Output = Force;
    #[inline]
    fn add(self, o: Force) -> Force {
        Force { n: self.n + o.n, f: self.f + o.f }
    }
}

impl std::ops::AddAssign for Force {
    #[inline]
    fn add_assign(&mut self, o: Force) {
        self.n += o.n;
        self.f += o.f;
    }
}

/// A rigid transform: `rot` maps child coordinates to parent coordinates, `pos` is the child
/// origin in parent coordinates (Pinocchio's `SE3` with the same meaning).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Se3 {
    pub rot: Mat3,
    pub pos: Vec3,
}

impl Default for Se3 {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Se3 {
    pub const IDENTITY: Se3 =
        Se3 { rot: Mat3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0), pos: Vec3::new(0.0, 0.0, 0.0) };

    #[inline]
    pub fn new(rot: Mat3, pos: Vec3) -> Self {
        Self { rot, pos }
    }

    #[inline]
    pub fn compose(&self, other: &Se3) -> Se3 {
        Se3 { rot: self.rot * other.rot, pos: self.rot * other.pos + self.pos }
    }

    #[inline]
    pub fn act_point(&self, p: &Vec3) -> Vec3 {
        self.rot * p + self.pos
    }

    /// Motion given in parent coordinates, expressed in child coordinates.
    #[inline]
    pub fn motion_to_child(&self, m: &Motion) -> Motion {
        let rt = self.rot.transpose();
        Motion { w: rt * m.w, v: rt * (m.v + m.w.cross(&self.pos)) }
    }

    /// Force given in child coordinates, expressed in parent coordinates.
    #[inline]
    pub fn force_to_parent(&self, h: &Force) -> Force {
        let f = self.rot * h.f;
        Force { n: self.rot * h.n + self.pos.cross(&f), f }
    }

    /// Motion given in child coordinates, expressed in parent coordinates.
    #[inline]
    pub fn motion_to_parent(&self, m: &Motion) -> Motion {
        let w = self.rot * m.w;
        Motion { w, v: self.rot * m.v + self.pos.cross(&w) }
    }
}

#[inline]
pub fn skew(a: &Vec3) -> Mat3 {
    Mat3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// Spatial inertia as (mass, first moment m·c, rotational inertia about the frame origin);
/// this form stays well defined for massless bodies and composes by plain addition.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Inertia {
    pub mass: f64,
    pub mc: Vec3,
    pub io: Mat3,
}

impl Default for Inertia {
    fn default() -> Self {
        Self::ZERO
    }
}

impl Inertia {
    pub const ZERO: Inertia = Inertia {
        mass: 0.0,
        mc: Vec3::new(0.0, 0.0, 0.0),
        io: Mat3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// From mass, centre of mass and the inertia tensor about the centre of mass.
    pub fn from_com(mass: f64, com: Vec3, i_com: Mat3) -> Self {
        let sc = skew(&com);
        Self { mass, mc: com * mass, io: i_com - sc * sc * mass }
    }

    #[inline]
    pub fn mul(&self, m: &Motion) -> Force {
        Force { n: self.io * m.w + self.mc.cross(&m.v), f: m.v * self.mass - self.mc.cross(&m.w) }
    }

    /// This inertia (given in child coordinates) expressed in parent coordinates.
    pub fn to_parent(&self, x: &Se3) -> Inertia {
        let my = x.rot * self.mc;
        let sp = skew(&x.pos);
        let smy = skew(&my);
        Inertia {
            mass: self.mass,
            mc: my + x.pos * self.mass,
            io: x.rot * self.io * x.rot.transpose() - sp * sp * self.mass - sp * smy - smy * sp,
        }
    }

    #[inline]
    pub fn add(&self, o: &Inertia) -> Inertia {
        Inertia { mass: self.mass + o.mass, mc: self.mc + o.mc, io: self.io + o.io }
    }

    /// The 6x6 matrix acting on (w, v) and returning (n, f).
    pub fn matrix(&self) -> Matrix6<f64> {
        let mut m = Matrix6::zeros();
        let s = skew(&self.mc);
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.io);
        m.fixed_view_mut::<3, 3>(0, 3).copy_from(&s);
        m.fixed_view_mut::<3, 3>(3, 0).copy_from(&s.transpose());
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(&(Mat3::identity() * self.mass));
        m
    }
}

/// `v ×*` as a 6x6 matrix.
pub fn cross_force_matrix(v: &Motion) -> Matrix6<f64> {
    let mut m = Matrix6::zeros();
    let sw = skew(&v.w);
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&sw);
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(&skew(&v.v));
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&sw);
    m
}

/// `v ×` as a 6x6 matrix.
pub fn cross_motion_matrix(v: &Motion) -> Matrix6<f64> {
    let mut m = Matrix6::zeros();
    let sw = skew(&v.w);
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&sw);
    m.fixed_view_mut::<3, 3>(3, 0).copy_from(&skew(&v.v));
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&sw);
    m
}

/// `h ×̄`, the matrix with `(h ×̄) m = m ×* h` (Echeandia & Wensing's operator).
pub fn cross_bar_matrix(h: &Force) -> Matrix6<f64> {
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-skew(&h.n)));
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-skew(&h.f)));
    m.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-skew(&h.f)));
    m
}

/// Rotation about a unit axis (Rodrigues).
#[inline]
pub fn axis_angle(axis: &Vec3, angle: f64) -> Mat3 {
    let (s, c) = angle.sin_cos();
    let k = skew(axis);
    Mat3::identity() + k * s + k * k * (1.0 - c)
}

/// URDF's fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll).
pub fn rpy(roll: f64, pitch: f64, yaw: f64) -> Mat3 {
    let (sr, cr) = roll.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    let (sy, cy) = yaw.sin_cos();
    Mat3::new(
        cy * cp,
        cy * sp * sr - sy * cr,
        cy * sp * cr + sy * sr,
        sy * cp,
        sy * sp * sr + cy * cr,
        sy * sp * cr - cy * sr,
        -sp,
        cp * sr,
        cp * cr,
    )
}
