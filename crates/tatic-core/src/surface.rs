//! Contact evidence accumulated over a whole contact, on the surface of each link's capsule.
//!
//! Why: one 20-sample window rarely identifies the touched link or the point (links 1-3 have
//! fewer joints than unknowns, links 6 and 7 fit each other's pushes). Two physical facts add
//! constraints. The contact point stays fixed on the link while q changes, so every window of
//! the contact constrains the same point; and a person pushes *into* the surface, so the force
//! lies in a friction cone around the inward normal (the idea of the Contact Particle Filter,
//! Manuelli & Tedrake 2016). A grasp-and-pull is kept as a second hypothesis with a penalty.
//!
//! How: for each link, each window is reduced to the normal equations of the whitened
//! least-squares problem tau = J(p)^T f, as a polynomial in the contact point p (link frame):
//! with x = (1, p), the rows are g(p) = sum_i x_i G_i, so P(p) = sum_ik x_i x_k S_ik and
//! b(p) = sum_i x_i beta_i. Each window's cost is then evaluated on a fixed grid of surface
//! points (a 3x3 solve each, independent of the window length) and added, with a forgetting
//! factor, to a running cost per (link, point). The running minimum per link is the link's
//! evidence, and a tempered softmax over links is the posterior. The force is re-fitted per
//! window (a person's push changes over a contact), the point is not.

use nalgebra::{Matrix3, Vector3};

use crate::dynamics::Data;
use crate::model::{JointKind, Model};
use crate::spatial::Vec3;

#[derive(Clone, Debug, PartialEq)]
pub struct SurfaceOptions {
    /// Friction-cone half-angle around the inward normal (rad).
    pub cone_angle: f64,
    /// Cost (noise units, per window) that the unconstrained grasp/pull hypothesis pays.
    pub pull_penalty: f64,
    /// Per-window forgetting factor of the accumulated costs, in (0, 1].
    pub forget: f64,
    /// Cost per window per joint in the candidate's chain: prefers the proximal link when two
    /// explain the torques equally well (a distal link has more columns to fit noise with).
    pub link_penalty: f64,
    /// Tempering of the accumulated costs in the posterior (residuals are correlated in time,
    /// so one window carries far fewer independent samples than its length).
    pub temperature: f64,
    /// Grid points along the segment and around it.
    pub n_s: usize,
    pub n_phi: usize,
    pub f_max: f64,
    pub reg: f64,
}

impl Default for SurfaceOptions {
    fn default() -> Self {
        Self {
            cone_angle: 45f64.to_radians(),
            pull_penalty: 20.0,
            forget: 0.95,
            link_penalty: 1.0,
            temperature: 20.0,
            n_s: 9,
            n_phi: 12,
            f_max: 150.0,
            reg: 1e-6,
        }
    }
}

/// A window reduced to polynomial normal equations in the contact point.
#[derive(Clone, Copy, Debug)]
struct PolyNormal {
    /// S[i][k] = sum over rows of G_i G_k^T (x_0 = 1, x_1..3 = p).
    s: [[Matrix3<f64>; 4]; 4],
    beta: [Vector3<f64>; 4],
    c: f64,
}

impl Default for PolyNormal {
    fn default() -> Self {
        Self { s: [[Matrix3::zeros(); 4]; 4], beta: [Vector3::zeros(); 4], c: 0.0 }
    }
}

/// `PolyNormal` folded for evaluation: the symmetric part of each coefficient matrix as its 6
/// unique entries (xx, xy, xz, yy, yz, zz), so P(p) costs 60 multiply-adds.
#[derive(Clone, Copy, Debug, Default)]
struct SymNormal {
    /// Indexed like `PAIRS`.
    m: [[f64; 6]; 10],
    beta: [Vector3<f64>; 4],
    c: f64,
}

const PAIRS: [(usize, usize); 10] =
    [(0, 0), (0, 1), (0, 2), (0, 3), (1, 1), (1, 2), (1, 3), (2, 2), (2, 3), (3, 3)];

impl SymNormal {
    fn from(p: &PolyNormal) -> Self {
        let mut m = [[0.0; 6]; 10];
        for (idx, &(i, k)) in PAIRS.iter().enumerate() {
            let a = if i == k { p.s[i][i] } else { p.s[i][k] + p.s[i][k].transpose() };
            m[idx] = [a[(0, 0)], a[(0, 1)], a[(0, 2)], a[(1, 1)], a[(1, 2)], a[(2, 2)]];
        }
        Self { m, beta: p.beta, c: p.c }
    }

    #[inline]
    fn at(&self, w: &[f64; 10], x: &[f64; 4]) -> (Matrix3<f64>, Vector3<f64>) {
        let mut e = [0.0; 6];
        for (idx, wi) in w.iter().enumerate() {
            let m = &self.m[idx];
            for t in 0..6 {
                e[t] += wi * m[t];
            }
        }
        let pm = Matrix3::new(e[0], e[1], e[2], e[1], e[3], e[4], e[2], e[4], e[5]);
        let b = self.beta[0] * x[0] + self.beta[1] * x[1] + self.beta[2] * x[2] + self.beta[3] * x[3];
        (pm, b)
    }
}

/// A candidate contact point on a link's capsule, in link coordinates.
#[derive(Clone, Copy, Debug)]
struct GridPoint {
    p: Vec3,
    /// x = (1, p) and the products x_i x_k in `PAIRS` order (a diagonal pair once).
    x: [f64; 4],
    w: [f64; 10],
    /// Unit inward normal (the direction a push points).
    n: Vec3,
    s: f64,
    phi: f64,
    /// (i_s, i_phi) on the cylinder; None on the end caps.
    ij: Option<(usize, usize)>,
}

/// Per-window fit of the force at a fixed point: cone-constrained push or free pull.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointFit {
    /// Force in the link frame (N).
    pub f: Vec3,
    pub cost: f64,
    pub push: bool,
}

/// The estimate at the posterior's pick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceEstimate {
    pub link: usize,
    /// Position along the segment, 0 = a, 1 = b (beyond [0, 1] on the end caps).
    pub s: f64,
    /// Angle around the segment (rad), from the link frame axis most perpendicular to it.
    pub angle: f64,
    pub point_link: Vec3,
    /// Force of the latest window, link frame.
    pub f_link: Vec3,
    /// Cost of the latest window at that point (noise units).
    pub cost: f64,
    pub push: bool,
}

fn perp_basis(d: &Vec3) -> (Vec3, Vec3) {
    let d = if d.norm() > 1e-12 { d.normalize() } else { Vec3::z() };
    // The link axis least aligned with d gives a well-conditioned first perpendicular.
    let mut e = Vec3::x();
    if d.y.abs() < d.x.abs().min(d.z.abs()) {
        e = Vec3::y();
    } else if d.z.abs() < d.x.abs().min(d.y.abs()) {
        e = Vec3::z();
    } else if d.x.abs() > 0.9 {
        e = Vec3::y();
    }
    let u = (e - d * d.dot(&e)).normalize();
    let v = d.cross(&u);
    (u, v)
}

fn grid_point(p: Vec3, n: Vec3, s: f64, phi: f64, ij: Option<(usize, usize)>) -> GridPoint {
    let x = [1.0, p.x, p.y, p.z];
    let mut w = [0.0; 10];
    for (idx, &(i, k)) in PAIRS.iter().enumerate() {
        w[idx] = x[i] * x[k];
    }
    GridPoint { p, x, w, n, s, phi, ij }
}

fn grid_for(model: &Model, link: usize, n_s: usize, n_phi: usize) -> Vec<GridPoint> {
    let seg = model.contact[link];
    let d = seg.b - seg.a;
    let len = d.norm();
    let (u, v) = perp_basis(&d);
    let axis = if len > 1e-12 { d / len } else { Vec3::z() };
    let r = seg.radius;
    let mut out = Vec::with_capacity(n_s * n_phi + 2 * (n_phi + 1));
    for i in 0..n_s {
        let s = if n_s == 1 { 0.5 } else { i as f64 / (n_s - 1) as f64 };
        for j in 0..n_phi {
            let phi = 2.0 * std::f64::consts::PI * j as f64 / n_phi as f64;
            let radial = u * phi.cos() + v * phi.sin();
            out.push(grid_point(seg.point(s) + radial * r, -radial, s, phi, Some((i, j))));
        }
    }
    // End caps: a ring at 45 degrees and the pole, at each end.
    let ds = if len > 1e-12 { r / len } else { 0.0 };
    for (end, sign) in [(seg.a, -1.0), (seg.b, 1.0)] {
        let s_end = if sign < 0.0 { 0.0 } else { 1.0 };
        for j in 0..n_phi {
            let phi = 2.0 * std::f64::consts::PI * j as f64 / n_phi as f64;
            let radial = (u * phi.cos() + v * phi.sin()) * std::f64::consts::FRAC_1_SQRT_2
                + axis * (sign * std::f64::consts::FRAC_1_SQRT_2);
            out.push(grid_point(
                end + radial * r,
                -radial,
                s_end + sign * ds * std::f64::consts::FRAC_1_SQRT_2,
                phi,
                None,
            ));
        }
        out.push(grid_point(end + axis * (sign * r), -axis * sign, s_end + sign * ds, 0.0, None));
    }
    out
}

/// Euclidean projection onto the cone {f : f.n >= |f| cos(angle)}.
#[inline]
fn project_cone(f: &Vec3, n: &Vec3, tan_a: f64) -> Vec3 {
    let a = f.dot(n);
    let perp = f - n * a;
    let rho = perp.norm();
    if rho <= a * tan_a {
        return *f;
    }
    if tan_a * rho <= -a {
        return Vec3::zeros();
    }
    let t = (a + rho * tan_a) / (1.0 + tan_a * tan_a);
    n * t + perp * (t * tan_a / rho.max(1e-300))
}

#[inline]
fn cost_of(pm: &Matrix3<f64>, b: &Vector3<f64>, c: f64, f: &Vec3) -> f64 {
    (0.5 * (c - 2.0 * f.dot(b) + f.dot(&(pm * f)))).max(0.0)
}

#[inline]
fn clamp_norm(mut f: Vec3, f_max: f64) -> Vec3 {
    let n = f.norm();
    if n > f_max {
        f *= f_max / n;
    }
    f
}

/// Solves the symmetric 3x3 system by its adjugate (cheaper than a general inverse).
#[inline]
fn solve_sym(a: &Matrix3<f64>, b: &Vector3<f64>) -> Vector3<f64> {
    let (a00, a01, a02, a11, a12, a22) = (a[(0, 0)], a[(0, 1)], a[(0, 2)], a[(1, 1)], a[(1, 2)], a[(2, 2)]);
    let c00 = a11 * a22 - a12 * a12;
    let c01 = a02 * a12 - a01 * a22;
    let c02 = a01 * a12 - a02 * a11;
    let det = a00 * c00 + a01 * c01 + a02 * c02;
    // NaN counts as singular too.
    if det.is_nan() || det.abs() <= 1e-300 {
        return Vector3::zeros();
    }
    let c11 = a00 * a22 - a02 * a02;
    let c12 = a01 * a02 - a00 * a12;
    let c22 = a00 * a11 - a01 * a01;
    Vector3::new(
        c00 * b.x + c01 * b.y + c02 * b.z,
        c01 * b.x + c11 * b.y + c12 * b.z,
        c02 * b.x + c12 * b.y + c22 * b.z,
    ) / det
}

fn fit_point(normal: &SymNormal, g: &GridPoint, opts: &SurfaceOptions, tan_a: f64) -> PointFit {
    let (pm, b) = normal.at(&g.w, &g.x);
    fit_at(&pm, &b, normal.c, &g.n, opts, tan_a)
}

/// `project_cone` computed without branches (every case evaluated, then selected), so a grid
/// sweep, where the case changes from point to point, does not stall on mispredictions; the
/// selected value is the same expression, so the same bits.
#[inline(always)]
fn project_cone_select(f: &Vec3, n: &Vec3, tan_a: f64) -> Vec3 {
    let a = f.dot(n);
    let perp = f - n * a;
    let rho = perp.norm();
    let t = (a + rho * tan_a) / (1.0 + tan_a * tan_a);
    let proj = n * t + perp * (t * tan_a / rho.max(1e-300));
    let inside = rho <= a * tan_a;
    let zero = tan_a * rho <= -a;
    Vec3::from_fn(|r, _| {
        let v = if zero { 0.0 } else { proj[r] };
        if inside {
            f[r]
        } else {
            v
        }
    })
}

/// `clamp_norm` as a select (see `project_cone_select`).
#[inline(always)]
fn clamp_norm_select(f: Vec3, f_max: f64) -> Vec3 {
    let n = f.norm();
    let scaled = f * (f_max / n);
    if n > f_max {
        scaled
    } else {
        f
    }
}

/// The cost of `fit_at`, for the grid sweep (only the cost is needed there).
#[inline(always)]
fn cost_at(pm: &Matrix3<f64>, b: &Vector3<f64>, c: f64, n: &Vec3, opts: &SurfaceOptions, tan_a: f64) -> f64 {
    let reg = pm + Matrix3::identity() * opts.reg;
    let free = solve_sym(&reg, b);
    let free =
        if free.iter().all(|x| x.is_finite()) { clamp_norm_select(free, opts.f_max) } else { Vec3::zeros() };
    let push_f = clamp_norm_select(project_cone_select(&free, n, tan_a), opts.f_max);
    let c_push = cost_of(pm, b, c, &push_f);
    let c_pull = cost_of(pm, b, c, &free) + opts.pull_penalty;
    if c_push <= c_pull {
        c_push
    } else {
        c_pull
    }
}

/// The force fit at one point, given P(p) and b(p) there.
#[inline]
fn fit_at(
    pm: &Matrix3<f64>,
    b: &Vector3<f64>,
    c: f64,
    n: &Vec3,
    opts: &SurfaceOptions,
    tan_a: f64,
) -> PointFit {
    let reg = pm + Matrix3::identity() * opts.reg;
    let free = solve_sym(&reg, b);
    let free = if free.iter().all(|x| x.is_finite()) { clamp_norm(free, opts.f_max) } else { Vec3::zeros() };
    let push_f = clamp_norm(project_cone(&free, n, tan_a), opts.f_max);
    let c_push = cost_of(pm, b, c, &push_f);
    let c_pull = cost_of(pm, b, c, &free) + opts.pull_penalty;
    if c_push <= c_pull {
        PointFit { f: push_f, cost: c_push, push: true }
    } else {
        PointFit { f: free, cost: c_pull, push: false }
    }
}

/// One link's grid with x and the products x_i x_k laid out per coefficient (structure of
/// arrays), so P(p) and b(p) are evaluated for all points in loops the compiler vectorises;
/// each point's sums keep the order of `SymNormal::at`, so the results are the same bits.
#[derive(Clone, Debug)]
struct GridSoa {
    w: [Vec<f64>; 10],
    x: [Vec<f64>; 4],
}

impl GridSoa {
    fn from(grid: &[GridPoint]) -> Self {
        Self {
            w: std::array::from_fn(|idx| grid.iter().map(|g| g.w[idx]).collect()),
            x: std::array::from_fn(|i| grid.iter().map(|g| g.x[i]).collect()),
        }
    }
}

/// Sums of one window's rows for one link, from which `PolyNormal` follows exactly: for a
/// revolute joint the rows are g_0 = o x z and g_k = z x e_k, whose entries are +-z_a or 0, so
/// every entry of S_ik (i, k >= 1) is +-sum z_a z_b, of S_0k +-sum g0_r z_a, and of beta_k
/// +-sum z_a t; the same terms in the same order, a sign flip being exact.
#[derive(Clone, Copy, Debug, Default)]
struct RowSums {
    s00: [[f64; 3]; 3],
    n: [[f64; 3]; 3],
    m: [[f64; 3]; 3],
    b0: [f64; 3],
    bz: [f64; 3],
    c: f64,
}

/// Row r of z x e_k (k = 1..3 for x, y, z) as (sign, index into z); None where it is 0.
const CROSS: [[Option<(f64, usize)>; 3]; 3] = [
    [None, Some((1.0, 2)), Some((-1.0, 1))],
    [Some((-1.0, 2)), None, Some((1.0, 0))],
    [Some((1.0, 1)), Some((-1.0, 0)), None],
];

impl RowSums {
    /// Adds a row's g_0 terms. S_00 and sum z z^T are symmetric term by term (a b == b a), so
    /// only their upper triangles are summed; `poly` mirrors them.
    #[inline(always)]
    fn add_g0(&mut self, g0: [f64; 3], t: f64) {
        for r in 0..3 {
            self.b0[r] += g0[r] * t;
            for c in r..3 {
                self.s00[r][c] += g0[r] * g0[c];
            }
        }
    }

    /// Adds a revolute joint's row: g_0 = o x z and (through z) g_1..3.
    #[inline(always)]
    fn add_revolute(&mut self, g0: [f64; 3], z: [f64; 3], t: f64) {
        for r in 0..3 {
            for c in 0..3 {
                self.n[r][c] += g0[r] * z[c];
            }
            for c in r..3 {
                self.m[r][c] += z[r] * z[c];
            }
            self.bz[r] += z[r] * t;
        }
        self.add_g0(g0, t);
    }

    fn poly(&self) -> PolyNormal {
        let mut p = PolyNormal { c: self.c, ..PolyNormal::default() };
        let sym = |m: &[[f64; 3]; 3], a: usize, b: usize| if a <= b { m[a][b] } else { m[b][a] };
        p.s[0][0] = Matrix3::from_fn(|r, c| sym(&self.s00, r, c));
        p.beta[0] = Vector3::new(self.b0[0], self.b0[1], self.b0[2]);
        for k in 1..4 {
            let tk = &CROSS[k - 1];
            p.s[0][k] = Matrix3::from_fn(|r, c| tk[c].map_or(0.0, |(sg, a)| sg * self.n[r][a]));
            p.beta[k] = Vector3::from_fn(|r, _| tk[r].map_or(0.0, |(sg, a)| sg * self.bz[a]));
            for i in 1..=k {
                let ti = &CROSS[i - 1];
                p.s[i][k] = Matrix3::from_fn(|r, c| match (ti[r], tk[c]) {
                    (Some((si, a)), Some((sk, b))) => si * sk * sym(&self.m, a, b),
                    _ => 0.0,
                });
            }
        }
        p
    }
}

/// Running evidence over (link, surface point) for one contact.
#[derive(Clone, Debug)]
pub struct SurfaceEvidence {
    opts: SurfaceOptions,
    tan_a: f64,
    grids: Vec<Vec<GridPoint>>,
    soa: Vec<GridSoa>,
    /// Per-window scratch: P(p) (6 unique entries) and b(p) at every grid point of a link.
    pe: [Vec<f64>; 6],
    pb: [Vec<f64>; 3],
    rows: Vec<RowSums>,
    /// Accumulated cost per link and grid point.
    acc: Vec<Vec<f64>>,
    /// Accumulated link penalty (same forgetting as the costs).
    penalty: Vec<f64>,
    latest: Vec<PolyNormal>,
    folded: Vec<SymNormal>,
    posterior: Vec<f64>,
    evidence: Vec<f64>,
    windows: usize,
    /// Per-sample scratch: joint axes and origins in the world.
    z: Vec<Vec3>,
    o: Vec<Vec3>,
}

impl SurfaceEvidence {
    pub fn new(model: &Model, opts: SurfaceOptions) -> Self {
        let n = model.dof();
        let grids: Vec<Vec<GridPoint>> = (0..n).map(|l| grid_for(model, l, opts.n_s, opts.n_phi)).collect();
        let acc = grids.iter().map(|g| vec![0.0; g.len()]).collect();
        let soa = grids.iter().map(|g| GridSoa::from(g)).collect();
        let np = grids.iter().map(Vec::len).max().unwrap_or(0);
        Self {
            soa,
            pe: std::array::from_fn(|_| vec![0.0; np]),
            pb: std::array::from_fn(|_| vec![0.0; np]),
            rows: vec![RowSums::default(); n],
            tan_a: opts.cone_angle.tan(),
            opts,
            grids,
            acc,
            penalty: vec![0.0; n],
            latest: vec![PolyNormal::default(); n],
            folded: vec![SymNormal::default(); n],
            posterior: vec![0.0; n],
            evidence: vec![0.0; n],
            windows: 0,
            z: vec![Vec3::zeros(); n],
            o: vec![Vec3::zeros(); n],
        }
    }

    pub fn reset(&mut self) {
        self.acc.iter_mut().for_each(|a| a.iter_mut().for_each(|x| *x = 0.0));
        self.penalty.iter_mut().for_each(|x| *x = 0.0);
        self.posterior.iter_mut().for_each(|x| *x = 0.0);
        self.windows = 0;
    }

    pub fn windows(&self) -> usize {
        self.windows
    }

    /// Posterior over links (sums to 1 after the first window; zeros before).
    pub fn posterior(&self) -> &[f64] {
        &self.posterior
    }

    /// Adds one window. `rows` yields (q, tau_ext); `w` are the whitening weights (W_tau).
    /// `data` is scratch (forward kinematics is recomputed per row).
    pub fn add_window<'a>(
        &mut self,
        model: &Model,
        data: &mut Data,
        rows: impl Iterator<Item = (&'a [f64], &'a [f64])>,
        w: &[f64],
    ) {
        let n = model.dof();
        for r in self.rows.iter_mut().take(n) {
            *r = RowSums::default();
        }
        for (q, tau) in rows {
            crate::dynamics::forward_kinematics(model, data, q);
            for j in 0..n {
                let b = &model.bodies[j];
                let m = &data.o_m_i[j];
                self.z[j] = m.rot * b.axis;
                self.o[j] = m.pos;
            }
            let c_row: f64 = (0..n).map(|j| (w[j] * tau[j]).powi(2)).sum();
            for l in 0..n {
                let ml = &data.o_m_i[l];
                let rt = ml.rot.transpose();
                let acc = &mut self.rows[l];
                acc.c += c_row;
                for j in 0..=l {
                    let wj = w[j];
                    if wj == 0.0 {
                        continue;
                    }
                    let zl = rt * self.z[j] * wj;
                    let t = tau[j] * wj;
                    let zl = [zl.x, zl.y, zl.z];
                    match model.bodies[j].kind {
                        JointKind::Revolute => {
                            let ol = rt * (self.o[j] - ml.pos);
                            let g0 = ol.cross(&Vec3::new(zl[0], zl[1], zl[2]));
                            acc.add_revolute([g0.x, g0.y, g0.z], zl, t);
                        }
                        // g_1..3 = 0: only S_00 and beta_0 get terms.
                        JointKind::Prismatic => acc.add_g0(zl, t),
                    }
                }
            }
        }
        let lam = if self.windows == 0 { 0.0 } else { self.opts.forget };
        for l in 0..n {
            self.latest[l] = self.rows[l].poly();
            self.folded[l] = SymNormal::from(&self.latest[l]);
            let normal = self.folded[l];
            let soa = &self.soa[l];
            let np = self.grids[l].len();
            // P(p) and b(p) at every point, in the order of `SymNormal::at`.
            for (t, e) in self.pe.iter_mut().enumerate() {
                let e = &mut e[..np];
                e.fill(0.0);
                for (wi, m) in soa.w.iter().zip(normal.m.iter()) {
                    let mt = m[t];
                    for (ev, &wv) in e.iter_mut().zip(&wi[..np]) {
                        *ev += wv * mt;
                    }
                }
            }
            for (r, bv) in self.pb.iter_mut().enumerate() {
                let (b0, b1, b2, b3) =
                    (normal.beta[0][r], normal.beta[1][r], normal.beta[2][r], normal.beta[3][r]);
                let (x0, x1, x2, x3) = (&soa.x[0][..np], &soa.x[1][..np], &soa.x[2][..np], &soa.x[3][..np]);
                for (k, out) in bv[..np].iter_mut().enumerate() {
                    *out = b0 * x0[k] + b1 * x1[k] + b2 * x2[k] + b3 * x3[k];
                }
            }
            let (mut best, mut best_i) = (f64::INFINITY, 0);
            let e = &self.pe;
            for (gi, g) in self.grids[l].iter().enumerate() {
                let pm = Matrix3::new(
                    e[0][gi], e[1][gi], e[2][gi], e[1][gi], e[3][gi], e[4][gi], e[2][gi], e[4][gi], e[5][gi],
                );
                let b = Vector3::new(self.pb[0][gi], self.pb[1][gi], self.pb[2][gi]);
                let c = cost_at(&pm, &b, normal.c, &g.n, &self.opts, self.tan_a);
                let a = lam * self.acc[l][gi] + c;
                self.acc[l][gi] = a;
                if a < best {
                    best = a;
                    best_i = gi;
                }
            }
            // The grid's minimum overstates a link's cost by how far its true point lies from
            // the nearest grid point; the parabolas through the neighbours take most of that
            // out, so links with different grids compare fairly.
            best -= self.vertex_drop(l, best_i);
            self.penalty[l] = lam * self.penalty[l] + self.opts.link_penalty * (l + 1) as f64;
            self.evidence[l] = best + self.penalty[l];
        }
        self.windows += 1;
        let e_min = self.evidence.iter().copied().fold(f64::INFINITY, f64::min);
        let t = self.opts.temperature.max(1e-12);
        let mut z = 0.0;
        for l in 0..n {
            let p = (-(self.evidence[l] - e_min) / t).exp();
            self.posterior[l] = p;
            z += p;
        }
        for p in self.posterior.iter_mut() {
            *p /= z;
        }
    }

    /// How far below the grid point `gi` the parabolas in s and in the angle reach.
    fn vertex_drop(&self, l: usize, gi: usize) -> f64 {
        let Some((i, j)) = self.grids[l][gi].ij else { return 0.0 };
        let (ns, nphi) = (self.opts.n_s, self.opts.n_phi);
        let acc = &self.acc[l];
        let at = |i: usize, j: usize| acc[i * nphi + j];
        let c0 = at(i, j);
        let drop = |cm: f64, cp: f64| {
            let den = cm - 2.0 * c0 + cp;
            if den > 1e-300 {
                ((cm - cp) * (cm - cp) / (8.0 * den)).min(0.5 * (cm.min(cp) - c0).max(0.0))
            } else {
                0.0
            }
        };
        let mut d = drop(at(i, (j + nphi - 1) % nphi), at(i, (j + 1) % nphi));
        if i > 0 && i + 1 < ns {
            d += drop(at(i - 1, j), at(i + 1, j));
        }
        d.min(c0).max(0.0)
    }

    /// Accumulated evidence per link (min accumulated cost + link penalty; noise units).
    pub fn evidence(&self) -> &[f64] {
        &self.evidence
    }

    /// Link with the highest posterior.
    pub fn pick(&self) -> Option<usize> {
        if self.windows == 0 {
            return None;
        }
        let mut best = 0;
        for l in 1..self.posterior.len() {
            if self.posterior[l] > self.posterior[best] {
                best = l;
            }
        }
        Some(best)
    }

    /// The accumulated-cost minimum on `link`, refined between grid points by a parabola in s
    /// and in the angle, with the latest window's force at that point.
    pub fn estimate(&self, model: &Model, link: usize) -> Option<SurfaceEstimate> {
        if self.windows == 0 {
            return None;
        }
        let grid = &self.grids[link];
        let acc = &self.acc[link];
        let (gi, _) =
            acc.iter().enumerate().fold((0, f64::INFINITY), |b, (i, &c)| if c < b.1 { (i, c) } else { b });
        let g = grid[gi];
        let mut point = g;
        if let Some((i, j)) = g.ij {
            let (ns, nphi) = (self.opts.n_s, self.opts.n_phi);
            let at = |i: usize, j: usize| acc[i * nphi + j];
            let c0 = at(i, j);
            let mut s = g.s;
            if i > 0 && i + 1 < ns {
                s += parabola(at(i - 1, j), c0, at(i + 1, j)) / (ns - 1) as f64;
            }
            let phi = g.phi
                + parabola(at(i, (j + nphi - 1) % nphi), c0, at(i, (j + 1) % nphi))
                    * 2.0
                    * std::f64::consts::PI
                    / nphi as f64;
            let seg = model.contact[link];
            let (u, v) = perp_basis(&(seg.b - seg.a));
            let radial = u * phi.cos() + v * phi.sin();
            point = grid_point(seg.point(s) + radial * seg.radius, -radial, s, phi, g.ij);
        }
        let fit = fit_point(&self.folded[link], &point, &self.opts, self.tan_a);
        Some(SurfaceEstimate {
            link,
            s: point.s,
            angle: point.phi,
            point_link: point.p,
            f_link: fit.f,
            cost: fit.cost,
            push: fit.push,
        })
    }
}

/// Offset in [-0.5, 0.5] grid steps of the vertex of the parabola through three points.
#[inline]
fn parabola(cm: f64, c0: f64, cp: f64) -> f64 {
    let den = cm - 2.0 * c0 + cp;
    if den > 1e-300 {
        (0.5 * (cm - cp) / den).clamp(-0.5, 0.5)
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cone_projection_is_idempotent_and_inside() {
        let n = Vec3::z();
        let tan_a = 1.0;
        for f in [Vec3::new(1.0, 0.0, 2.0), Vec3::new(3.0, 1.0, 0.5), Vec3::new(0.1, 0.0, -5.0)] {
            let p = project_cone(&f, &n, tan_a);
            let p2 = project_cone(&p, &n, tan_a);
            assert!((p - p2).norm() < 1e-12);
            let perp = (p - n * p.dot(&n)).norm();
            assert!(perp <= p.dot(&n) * tan_a + 1e-12);
        }
    }

    /// Deterministic pseudo-random numbers in [-1, 1).
    fn rng(seed: &mut u64) -> f64 {
        *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (*seed >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }

    fn rvec(seed: &mut u64, scale: f64) -> Vec3 {
        Vec3::new(rng(seed), rng(seed), rng(seed)) * scale
    }

    #[test]
    fn branchless_forms_give_the_same_bits() {
        let mut seed = 7;
        let opts = SurfaceOptions::default();
        let tan_a = opts.cone_angle.tan();
        for _ in 0..20_000 {
            let f = rvec(&mut seed, 300.0);
            let n = rvec(&mut seed, 1.0).normalize();
            assert_eq!(project_cone_select(&f, &n, tan_a), project_cone(&f, &n, tan_a));
            assert_eq!(clamp_norm_select(f, opts.f_max), clamp_norm(f, opts.f_max));
            let a = Matrix3::from_fn(|_, _| rng(&mut seed));
            let pm = a * a.transpose() * 10.0;
            let b = rvec(&mut seed, 50.0);
            let c = 100.0 * rng(&mut seed).abs();
            let fit = fit_at(&pm, &b, c, &n, &opts, tan_a);
            assert_eq!(cost_at(&pm, &b, c, &n, &opts, tan_a).to_bits(), fit.cost.to_bits());
        }
    }

    #[test]
    fn row_sums_equal_the_direct_normal_equations() {
        // The rows g_0 = o x z, g_k = z x e_k accumulated directly, as the estimator did before
        // `RowSums`, must give the same bits.
        let mut seed = 11;
        let mut direct = PolyNormal::default();
        let mut sums = RowSums::default();
        for _ in 0..200 {
            let zl = rvec(&mut seed, 3.0);
            let ol = rvec(&mut seed, 0.8);
            let t = 5.0 * rng(&mut seed);
            let g = [ol.cross(&zl), zl.cross(&Vec3::x()), zl.cross(&Vec3::y()), zl.cross(&Vec3::z())];
            for i in 0..4 {
                direct.beta[i] += g[i] * t;
                for k in i..4 {
                    direct.s[i][k] += g[i] * g[k].transpose();
                }
            }
            sums.add_revolute([g[0].x, g[0].y, g[0].z], [zl.x, zl.y, zl.z], t);
        }
        let p = sums.poly();
        for i in 0..4 {
            assert_eq!(p.beta[i], direct.beta[i]);
            for k in 0..4 {
                assert_eq!(p.s[i][k], direct.s[i][k], "S[{i}][{k}]");
            }
        }
    }

    #[test]
    fn parabola_vertex() {
        // c(x) = (x - 0.3)^2 sampled at -1, 0, 1.
        let off = parabola(1.69, 0.09, 0.49);
        assert!((off - 0.3).abs() < 1e-12);
    }
}
