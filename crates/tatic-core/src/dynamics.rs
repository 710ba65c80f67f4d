//! Rigid-body algorithms on a serial chain, named as Pinocchio names them. Every function
//! takes the immutable [`Model`] and a reusable [`Data`] workspace, and allocates nothing.

use nalgebra::{DMatrix, Matrix6, Vector6};

use crate::model::{JointKind, Model};
use crate::spatial::{
    axis_angle, cross_bar_matrix, cross_force_matrix, cross_motion_matrix, Force, Inertia, Motion, Se3, Vec3,
};

/// Scratch space for one model; create once, reuse for every call.
#[derive(Clone, Debug)]
pub struct Data {
    /// Placement of body i in its parent (body i-1, or the base for i = 0).
    pub li_m_i: Vec<Se3>,
    /// Placement of body i in the world.
    pub o_m_i: Vec<Se3>,
    pub v: Vec<Motion>,
    pub a: Vec<Motion>,
    pub f: Vec<Force>,
    pub composite: Vec<Inertia>,
    pub mass_matrix: DMatrix<f64>,
    s_world: Vec<Motion>,
    v_world: Vec<Motion>,
    sdot_world: Vec<Motion>,
    ic6: Vec<Matrix6<f64>>,
    bc6: Vec<Matrix6<f64>>,
    momentum_world: Vec<Force>,
}

impl Data {
    pub fn new(model: &Model) -> Self {
        let n = model.dof();
        Self {
            li_m_i: vec![Se3::IDENTITY; n],
            o_m_i: vec![Se3::IDENTITY; n],
            v: vec![Motion::ZERO; n],
            a: vec![Motion::ZERO; n],
            f: vec![Force::ZERO; n],
            composite: vec![Inertia::ZERO; n],
            mass_matrix: DMatrix::zeros(n, n),
            s_world: vec![Motion::ZERO; n],
            v_world: vec![Motion::ZERO; n],
            sdot_world: vec![Motion::ZERO; n],
            ic6: vec![Matrix6::zeros(); n],
            bc6: vec![Matrix6::zeros(); n],
            momentum_world: vec![Force::ZERO; n],
        }
    }
}

#[inline]
fn subspace(kind: JointKind, axis: &Vec3) -> Motion {
    match kind {
        JointKind::Revolute => Motion::new(*axis, Vec3::zeros()),
        JointKind::Prismatic => Motion::new(Vec3::zeros(), *axis),
    }
}

#[inline]
fn joint_placement(model: &Model, i: usize, qi: f64) -> Se3 {
    let b = &model.bodies[i];
    match b.kind {
        // Most arms (the Panda included) turn about their joint frame's z; composing with Rz
        // directly skips the general Rodrigues product.
        JointKind::Revolute if b.axis == Vec3::z() => {
            let (s, c) = qi.sin_cos();
            let r = &b.placement.rot;
            let c0 = r.column(0) * c + r.column(1) * s;
            let c1 = r.column(1) * c - r.column(0) * s;
            Se3::new(nalgebra::Matrix3::from_columns(&[c0, c1, r.column(2).into_owned()]), b.placement.pos)
        }
        JointKind::Revolute => Se3::new(b.placement.rot * axis_angle(&b.axis, qi), b.placement.pos),
        JointKind::Prismatic => Se3::new(b.placement.rot, b.placement.pos + b.placement.rot * b.axis * qi),
    }
}

/// Placements of every body, local and in the world.
pub fn forward_kinematics(model: &Model, data: &mut Data, q: &[f64]) {
    for i in 0..model.dof() {
        let li = joint_placement(model, i, q[i]);
        data.li_m_i[i] = li;
        data.o_m_i[i] = if i == 0 { li } else { data.o_m_i[i - 1].compose(&li) };
    }
}

/// Recursive Newton-Euler: writes M(q) qdd + C(q, qd) qd + g(q) into `tau`. `qd` or `qdd` set
/// to `None` stand for zero, and `with_gravity = false` drops g(q).
pub fn rnea_into(
    model: &Model,
    data: &mut Data,
    q: &[f64],
    qd: Option<&[f64]>,
    qdd: Option<&[f64]>,
    with_gravity: bool,
    tau: &mut [f64],
) {
    let n = model.dof();
    forward_kinematics(model, data, q);
    let a_base = if with_gravity { Motion::new(Vec3::zeros(), -model.gravity) } else { Motion::ZERO };
    for i in 0..n {
        let body = &model.bodies[i];
        let s = subspace(body.kind, &body.axis);
        let x = &data.li_m_i[i];
        let (vp, ap) = if i == 0 { (Motion::ZERO, a_base) } else { (data.v[i - 1], data.a[i - 1]) };
        let qdi = qd.map_or(0.0, |v| v[i]);
        let qddi = qdd.map_or(0.0, |v| v[i]);
        let vj = s.scale(qdi);
        let v = x.motion_to_child(&vp) + vj;
        let a = x.motion_to_child(&ap) + s.scale(qddi) + v.cross(&vj);
        let inertia = &body.inertia;
        data.f[i] = inertia.mul(&a) + v.cross_force(&inertia.mul(&v));
        data.v[i] = v;
        data.a[i] = a;
    }
    for i in (0..n).rev() {
        let body = &model.bodies[i];
        tau[i] = subspace(body.kind, &body.axis).dot(&data.f[i]);
        if i > 0 {
            let fp = data.li_m_i[i].force_to_parent(&data.f[i]);
            data.f[i - 1] += fp;
        }
    }
}

pub fn rnea(model: &Model, data: &mut Data, q: &[f64], qd: &[f64], qdd: &[f64], tau: &mut [f64]) {
    rnea_into(model, data, q, Some(qd), Some(qdd), true, tau);
}

pub fn nonlinear_effects(model: &Model, data: &mut Data, q: &[f64], qd: &[f64], out: &mut [f64]) {
    rnea_into(model, data, q, Some(qd), None, true, out);
}

pub fn gravity_torque(model: &Model, data: &mut Data, q: &[f64], out: &mut [f64]) {
    rnea_into(model, data, q, None, None, true, out);
}

/// Composite rigid-body algorithm: fills `data.mass_matrix` (both triangles).
pub fn crba(model: &Model, data: &mut Data, q: &[f64]) {
    let n = model.dof();
    forward_kinematics(model, data, q);
    for i in 0..n {
        data.composite[i] = model.bodies[i].inertia;
    }
    for i in (1..n).rev() {
        let child = data.composite[i].to_parent(&data.li_m_i[i]);
        data.composite[i - 1] = data.composite[i - 1].add(&child);
    }
    for i in 0..n {
        let bi = &model.bodies[i];
        let si = subspace(bi.kind, &bi.axis);
        let mut f = data.composite[i].mul(&si);
        data.mass_matrix[(i, i)] = si.dot(&f);
        let mut j = i;
        while j > 0 {
            f = data.li_m_i[j].force_to_parent(&f);
            j -= 1;
            let bj = &model.bodies[j];
            let mij = subspace(bj.kind, &bj.axis).dot(&f);
            data.mass_matrix[(i, j)] = mij;
            data.mass_matrix[(j, i)] = mij;
        }
    }
}

/// World-frame joint subspaces, body velocities and their derivatives, shared by the Coriolis
/// algorithms below.
fn world_velocities(model: &Model, data: &mut Data, q: &[f64], qd: &[f64]) {
    forward_kinematics(model, data, q);
    for i in 0..model.dof() {
        let b = &model.bodies[i];
        let m = &data.o_m_i[i];
        let s_local = subspace(b.kind, &b.axis);
        let s = m.motion_to_parent(&s_local);
        let vp = if i == 0 { Motion::ZERO } else { data.v_world[i - 1] };
        let v = vp + s.scale(qd[i]);
        data.s_world[i] = s;
        data.v_world[i] = v;
        data.sdot_world[i] = v.cross(&s);
    }
}

#[inline]
fn m6(m: &Motion) -> Vector6<f64> {
    Vector6::new(m.w.x, m.w.y, m.w.z, m.v.x, m.v.y, m.v.z)
}

/// The Christoffel-consistent Coriolis matrix (Mdot = C + C^T), after Echeandia & Wensing
/// (2021): C = sum_i J_i^T (I_i Jdot_i + B(I_i, v_i) J_i) with world-frame quantities, folded
/// into composite sums so the cost is O(n^2).
pub fn coriolis_matrix(model: &Model, data: &mut Data, q: &[f64], qd: &[f64], out: &mut DMatrix<f64>) {
    let n = model.dof();
    world_velocities(model, data, q, qd);
    for i in (0..n).rev() {
        let iw = model.bodies[i].inertia.to_parent(&data.o_m_i[i]);
        let imat = iw.matrix();
        let v = data.v_world[i];
        let h = iw.mul(&v);
        let b = (cross_force_matrix(&v) * imat - imat * cross_motion_matrix(&v) + cross_bar_matrix(&h)) * 0.5;
        if i + 1 < n {
            data.ic6[i] = imat + data.ic6[i + 1];
            data.bc6[i] = b + data.bc6[i + 1];
        } else {
            data.ic6[i] = imat;
            data.bc6[i] = b;
        }
    }
    for j in 0..n {
        let sj = m6(&data.s_world[j]);
        for k in 0..n {
            let m = j.max(k);
            let col = data.ic6[m] * m6(&data.sdot_world[k]) + data.bc6[m] * m6(&data.s_world[k]);
            out[(j, k)] = sj.dot(&col);
        }
    }
}

/// C(q, qd)^T qd in O(n): component i is dT/dq_i = -(S_i x v_i) . sum_{b >= i} I_b v_b, the
/// term the generalized-momentum observer needs.
pub fn coriolis_transpose_times_velocity(
    model: &Model,
    data: &mut Data,
    q: &[f64],
    qd: &[f64],
    out: &mut [f64],
) {
    let n = model.dof();
    world_velocities(model, data, q, qd);
    for i in (0..n).rev() {
        let iw = model.bodies[i].inertia.to_parent(&data.o_m_i[i]);
        let h = iw.mul(&data.v_world[i]);
        data.momentum_world[i] = if i + 1 < n { h + data.momentum_world[i + 1] } else { h };
    }
    for i in 0..n {
        let sv = data.s_world[i].cross(&data.v_world[i]);
        out[i] = -sv.dot(&data.momentum_world[i]);
    }
}

/// Translational Jacobian (3 x n, row-major into `out`) of a point given in the coordinates of
/// body `body`, expressed in the world frame. Needs `forward_kinematics` first.
pub fn point_jacobian_into(model: &Model, data: &Data, body: usize, point: &Vec3, out: &mut [f64]) {
    let n = model.dof();
    let p = data.o_m_i[body].act_point(point);
    for j in 0..n {
        let col = if j <= body {
            let b = &model.bodies[j];
            let m = &data.o_m_i[j];
            let z = m.rot * b.axis;
            match b.kind {
                JointKind::Revolute => z.cross(&(p - m.pos)),
                JointKind::Prismatic => z,
            }
        } else {
            Vec3::zeros()
        };
        out[j] = col.x;
        out[n + j] = col.y;
        out[2 * n + j] = col.z;
    }
}

/// World placement of a named URDF link (body or merged frame). Needs `forward_kinematics`.
pub fn frame_placement(data: &Data, frame: &crate::model::Frame) -> Se3 {
    match frame.body {
        Some(b) => data.o_m_i[b].compose(&frame.placement),
        None => frame.placement,
    }
}

/// Everything the generalized-momentum observer needs, in one O(n) pass over world-frame
/// quantities: p = M(q) qd and beta = g(q) - C(q, qd)^T qd. With H_i the spatial momentum of
/// the subtree of body i and G_i its gravity wrench, p_i = S_i . H_i,
/// (C^T qd)_i = -(S_i x v_i) . H_i and g_i = -S_i . G_i.
pub fn momentum_terms(
    model: &Model,
    data: &mut Data,
    q: &[f64],
    qd: &[f64],
    p: &mut [f64],
    beta: &mut [f64],
) {
    let n = model.dof();
    world_velocities(model, data, q, qd);
    let mut h_sub = Force::ZERO;
    let mut g_sub = Force::ZERO;
    for i in (0..n).rev() {
        let iw = model.bodies[i].inertia.to_parent(&data.o_m_i[i]);
        h_sub += iw.mul(&data.v_world[i]);
        g_sub += Force { n: iw.mc.cross(&model.gravity), f: model.gravity * iw.mass };
        let s = &data.s_world[i];
        p[i] = s.dot(&h_sub);
        let ctq = -s.cross(&data.v_world[i]).dot(&h_sub);
        beta[i] = -s.dot(&g_sub) - ctq;
    }
}
