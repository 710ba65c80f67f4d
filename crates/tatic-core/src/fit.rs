//! Constrained force and on-link position fit (paper Eq. 6-7).
//!
//! The contact point p_c(s) = a + s (b - a) is affine in s, so its Jacobian is too:
//! J(s) = J_a + s (J_b - J_a). The normal equations of the least-squares problem in f are then
//! a quadratic in s with 3x3 coefficients, accumulated once per window; each evaluation of the
//! 1-D cost over s is a 3x3 solve, independent of the window length.

use nalgebra::{Matrix3, Vector3};

use crate::dynamics::{self, Data};
use crate::error::{check_finite, Error, Result};
use crate::model::Model;
use crate::spatial::Vec3;

#[derive(Clone, Debug, PartialEq)]
pub struct FitOptions {
    /// Force bound ||f|| <= f_max (N).
    pub f_max: f64,
    /// Tikhonov weight on ||f||^2.
    pub reg: f64,
    /// Points of the uniform grid over s in [0, 1] before the Brent refinement.
    pub grid: usize,
    /// Absolute tolerance on s for the Brent search.
    pub s_tol: f64,
    /// Per-joint row weights of the least-squares problem (None: unweighted, as in the paper).
    /// With the detector's W_tau (1 / noise level) the cost is in noise units, so costs of
    /// different links can be compared against an absolute gain.
    pub weights: Option<Vec<f64>>,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self { f_max: 150.0, reg: 1e-6, grid: 21, s_tol: 1e-10, weights: None }
    }
}

impl FitOptions {
    pub fn validate(&self) -> Result<()> {
        if !(self.f_max.is_finite() && self.f_max > 0.0) {
            return Err(Error::Config("f_max must be > 0".into()));
        }
        if !(self.reg.is_finite() && self.reg >= 0.0) {
            return Err(Error::Config("reg must be >= 0".into()));
        }
        if self.grid < 2 || self.grid > 100_000 {
            return Err(Error::Config(format!("grid must have 2..=100000 points, got {}", self.grid)));
        }
        if !(self.s_tol.is_finite() && self.s_tol > 0.0) {
            return Err(Error::Config("s_tol must be > 0".into()));
        }
        Ok(())
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactFit {
    pub link: usize,
    /// Normalized position along the link's centreline, 0 = base, 1 = tip.
    pub s: f64,
    /// Contact force in the world frame (N).
    pub f: Vec3,
    /// 1/2 sum_r ||tau_ext[r] - J(s)^T f||^2 over the window (Nm^2).
    pub cost: f64,
    /// Contact point in the world frame at the window's last sample.
    pub point: Vec3,
}

/// The window reduced to the quadratic-in-s normal equations.
#[derive(Clone, Copy, Debug, Default)]
struct Normal {
    p0: Matrix3<f64>,
    p1: Matrix3<f64>,
    p2: Matrix3<f64>,
    b0: Vector3<f64>,
    b1: Vector3<f64>,
    c: f64,
}

impl Normal {
    #[inline]
    fn force_and_cost(&self, s: f64, opts: &FitOptions) -> (Vec3, f64) {
        let p = self.p0 + (self.p1 + self.p1.transpose()) * s + self.p2 * (s * s);
        let b = self.b0 + self.b1 * s;
        let reg = p + Matrix3::identity() * opts.reg;
        let mut f = reg.try_inverse().map_or_else(Vector3::zeros, |inv| inv * b);
        if !f.iter().all(|x| x.is_finite()) {
            f = Vector3::zeros();
        }
        let norm = f.norm();
        if norm > opts.f_max {
            f *= opts.f_max / norm;
        }
        let cost = 0.5 * (self.c - 2.0 * f.dot(&b) + f.dot(&(p * f)));
        (f, cost.max(0.0))
    }
}

/// Reusable buffers for the Jacobians at the two segment ends.
#[derive(Clone, Debug)]
pub struct FitWorkspace {
    ja: Vec<f64>,
    jb: Vec<f64>,
    /// Per sample of the window: J_a^T, (J_b - J_a)^T as (n, 3) rows, and tau_ext. They grow
    /// to the longest window seen and are then reused, so steady-state fitting allocates nothing.
    rows_ja: Vec<Vector3<f64>>,
    rows_d: Vec<Vector3<f64>>,
    rows_tau: Vec<f64>,
}

impl FitWorkspace {
    pub fn new(model: &Model) -> Self {
        Self {
            ja: vec![0.0; 3 * model.dof()],
            jb: vec![0.0; 3 * model.dof()],
            rows_ja: Vec::new(),
            rows_d: Vec::new(),
            rows_tau: Vec::new(),
        }
    }
}

/// Window given as an iterator of (q, tau_ext) rows.
fn accumulate<'a>(
    model: &Model,
    data: &mut Data,
    ws: &mut FitWorkspace,
    link: usize,
    rows: impl Iterator<Item = (&'a [f64], &'a [f64])>,
    weights: Option<&[f64]>,
) -> (Normal, usize) {
    let n = model.dof();
    let seg = model.contact[link];
    let mut acc = Normal::default();
    let mut count = 0;
    ws.rows_ja.clear();
    ws.rows_d.clear();
    ws.rows_tau.clear();
    for (q, tau) in rows {
        dynamics::forward_kinematics(model, data, q);
        dynamics::point_jacobian_into(model, data, link, &seg.a, &mut ws.ja);
        dynamics::point_jacobian_into(model, data, link, &seg.b, &mut ws.jb);
        let mut ja_t = Vector3::zeros();
        let mut d_t = Vector3::zeros();
        for j in 0..n {
            let w = weights.map_or(1.0, |w| w[j]);
            let ja = Vector3::new(ws.ja[j], ws.ja[n + j], ws.ja[2 * n + j]) * w;
            let jb = Vector3::new(ws.jb[j], ws.jb[n + j], ws.jb[2 * n + j]) * w;
            let d = jb - ja;
            let tau_j = tau[j] * w;
            acc.p0 += ja * ja.transpose();
            acc.p1 += ja * d.transpose();
            acc.p2 += d * d.transpose();
            ja_t += ja * tau_j;
            d_t += d * tau_j;
            acc.c += tau_j * tau_j;
            ws.rows_ja.push(ja);
            ws.rows_d.push(d);
            ws.rows_tau.push(tau_j);
        }
        acc.b0 += ja_t;
        acc.b1 += d_t;
        count += 1;
    }
    (acc, count)
}

/// Brent's derivative-free minimization on [lo, hi] (golden section with parabolic steps).
fn brent(mut lo: f64, mut hi: f64, tol: f64, mut f: impl FnMut(f64) -> f64) -> (f64, f64) {
    const GOLD: f64 = 0.381_966_011_250_105_1;
    let mut x = lo + GOLD * (hi - lo);
    let (mut w, mut v) = (x, x);
    let mut fx = f(x);
    let (mut fw, mut fv) = (fx, fx);
    let (mut d, mut e) = (0.0_f64, 0.0_f64);
    for _ in 0..100 {
        let m = 0.5 * (lo + hi);
        let tol1 = tol + 1e-12 * x.abs();
        let tol2 = 2.0 * tol1;
        if (x - m).abs() <= tol2 - 0.5 * (hi - lo) {
            break;
        }
        let mut golden = true;
        if e.abs() > tol1 {
            let r = (x - w) * (fx - fv);
            let mut q = (x - v) * (fx - fw);
            let mut p = (x - v) * q - (x - w) * r;
            q = 2.0 * (q - r);
            if q > 0.0 {
                p = -p;
            }
            q = q.abs();
            if p.abs() < (0.5 * q * e).abs() && p > q * (lo - x) && p < q * (hi - x) {
                e = d;
                d = p / q;
                let u = x + d;
                if (u - lo) < tol2 || (hi - u) < tol2 {
                    d = if x < m { tol1 } else { -tol1 };
                }
                golden = false;
            }
        }
        if golden {
            e = if x < m { hi - x } else { lo - x };
            d = GOLD * e;
        }
        let u = if d.abs() >= tol1 { x + d } else { x + tol1.copysign(d) };
        let fu = f(u);
        if fu <= fx {
            if u < x {
                hi = x;
            } else {
                lo = x;
            }
            v = w;
            fv = fw;
            w = x;
            fw = fx;
            x = u;
            fx = fu;
        } else {
            if u < x {
                lo = u;
            } else {
                hi = u;
            }
            if fu <= fw || w == x {
                v = w;
                fv = fw;
                w = u;
                fw = fu;
            } else if fu <= fv || v == x || v == w {
                v = u;
                fv = fu;
            }
        }
    }
    (x, fx)
}

fn solve(normal: &Normal, opts: &FitOptions) -> (f64, Vec3, f64) {
    let g = opts.grid;
    let mut best = (0usize, f64::INFINITY);
    for k in 0..g {
        let s = k as f64 / (g - 1) as f64;
        let (_, c) = normal.force_and_cost(s, opts);
        if c < best.1 {
            best = (k, c);
        }
    }
    let step = 1.0 / (g - 1) as f64;
    let lo = (best.0 as f64 - 1.0).max(0.0) * step;
    let hi = ((best.0 + 1) as f64 * step).min(1.0);
    let (mut s, mut c) = brent(lo, hi, opts.s_tol, |s| normal.force_and_cost(s, opts).1);
    // The bracket ends are feasible too, and Brent never evaluates them exactly.
    for edge in [lo, hi] {
        let ce = normal.force_and_cost(edge, opts).1;
        if ce < c {
            s = edge;
            c = ce;
        }
    }
    let (f, cost) = normal.force_and_cost(s, opts);
    (s, f, cost)
}

/// Fits (s, f) on `link` over a window of samples. `q` and `tau_ext` are row-major (N, n).
pub fn fit_contact_rows(
    model: &Model,
    data: &mut Data,
    ws: &mut FitWorkspace,
    link: usize,
    q: &[f64],
    tau_ext: &[f64],
    opts: &FitOptions,
) -> Result<ContactFit> {
    let n = model.dof();
    check_window(model, link, q, tau_ext)?;
    check_weights(model, opts)?;
    let rows = q.chunks_exact(n).zip(tau_ext.chunks_exact(n));
    let (normal, _) = accumulate(model, data, ws, link, rows, opts.weights.as_deref());
    let last = &q[q.len() - n..];
    Ok(finish(model, data, ws, link, &normal, last, opts))
}

pub(crate) fn fit_contact_iter<'a>(
    model: &Model,
    data: &mut Data,
    ws: &mut FitWorkspace,
    link: usize,
    rows: impl Iterator<Item = (&'a [f64], &'a [f64])>,
    last_q: &[f64],
    opts: &FitOptions,
) -> ContactFit {
    let (normal, _) = accumulate(model, data, ws, link, rows, opts.weights.as_deref());
    finish(model, data, ws, link, &normal, last_q, opts)
}

/// 1/2 sum ||tau - (J_a + s D)^T f||^2 from the stored rows: exact, unlike the expanded
/// quadratic form, whose cancellation limits s to about sqrt(machine epsilon).
fn direct_cost(ws: &FitWorkspace, s: f64, f: &Vec3) -> f64 {
    let mut c = 0.0;
    for ((ja, d), tau) in ws.rows_ja.iter().zip(&ws.rows_d).zip(&ws.rows_tau) {
        let r = tau - (ja + d * s).dot(f);
        c += r * r;
    }
    0.5 * c
}

/// Gauss-Newton on (s, f) jointly from the grid/Brent solution, on the same Tikhonov
/// objective (data cost + reg/2 ||f||^2); a step is kept only where it lowers that objective
/// and stays feasible. Converges quadratically on consistent data. Returns the data cost.
fn polish(ws: &FitWorkspace, s0: f64, f0: Vec3, opts: &FitOptions) -> (f64, Vec3, f64) {
    let objective = |s: f64, f: &Vec3| direct_cost(ws, s, f) + 0.5 * opts.reg * f.norm_squared();
    let mut best = (s0, f0, objective(s0, &f0));
    for _ in 0..8 {
        let (s, f, _) = best;
        let mut jtj = nalgebra::Matrix4::<f64>::zeros();
        let mut jtr = nalgebra::Vector4::<f64>::zeros();
        for ((ja, d), tau) in ws.rows_ja.iter().zip(&ws.rows_d).zip(&ws.rows_tau) {
            let a = ja + d * s;
            let r = tau - a.dot(&f);
            let g = nalgebra::Vector4::new(d.dot(&f), a.x, a.y, a.z);
            jtj += g * g.transpose();
            jtr += g * r;
        }
        for i in 1..4 {
            jtj[(i, i)] += opts.reg;
            jtr[i] -= opts.reg * f[i - 1];
        }
        let Some(step) = jtj.try_inverse().map(|inv| inv * jtr) else { break };
        let s_new = (s + step[0]).clamp(0.0, 1.0);
        let mut f_new = f + Vec3::new(step[1], step[2], step[3]);
        let norm = f_new.norm();
        if norm > opts.f_max {
            f_new *= opts.f_max / norm;
        }
        let c_new = objective(s_new, &f_new);
        // Also stops on NaN.
        if c_new.partial_cmp(&best.2) != Some(std::cmp::Ordering::Less) {
            break;
        }
        best = (s_new, f_new, c_new);
    }
    (best.0, best.1, direct_cost(ws, best.0, &best.1))
}

fn finish(
    model: &Model,
    data: &mut Data,
    ws: &FitWorkspace,
    link: usize,
    normal: &Normal,
    last_q: &[f64],
    opts: &FitOptions,
) -> ContactFit {
    let (s, f, _) = solve(normal, opts);
    let (s, f, cost) = polish(ws, s, f, opts);
    dynamics::forward_kinematics(model, data, last_q);
    let point = data.o_m_i[link].act_point(&model.contact[link].point(s));
    ContactFit { link, s, f, cost, point }
}

fn check_weights(model: &Model, opts: &FitOptions) -> Result<()> {
    if let Some(w) = &opts.weights {
        if w.len() != model.dof() {
            return Err(Error::Config(format!("weights need {} values, got {}", model.dof(), w.len())));
        }
        if w.iter().any(|x| !x.is_finite() || *x < 0.0) {
            return Err(Error::Config("weights must be finite and >= 0".into()));
        }
    }
    Ok(())
}

pub fn check_window(model: &Model, link: usize, q: &[f64], tau_ext: &[f64]) -> Result<()> {
    let n = model.dof();
    if link >= n {
        return Err(Error::LinkIndex { index: link as i64, n });
    }
    if q.is_empty() {
        return Err(Error::Input("empty window: need at least one sample".into()));
    }
    if !q.len().is_multiple_of(n) || q.len() != tau_ext.len() {
        return Err(Error::Input(format!(
            "window shapes differ: Q has {} values, TAU_EXT {} (each row needs {n})",
            q.len(),
            tau_ext.len()
        )));
    }
    check_finite("Q", q)?;
    check_finite("TAU_EXT", tau_ext)?;
    Ok(())
}

/// When a more distal candidate link replaces the current best in fit-based isolation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IsolationCriterion {
    /// Relative cost drop required, in [0, 1).
    pub margin: f64,
    /// Absolute cost drop required (cost units; noise units with whitening weights).
    pub min_gain: f64,
}

impl Default for IsolationCriterion {
    fn default() -> Self {
        Self { margin: 0.1, min_gain: 0.0 }
    }
}

impl IsolationCriterion {
    pub fn validate(&self) -> Result<()> {
        if !(0.0..1.0).contains(&self.margin) {
            return Err(Error::Config("isolation_margin must be in [0, 1)".into()));
        }
        if !(self.min_gain.is_finite() && self.min_gain >= 0.0) {
            return Err(Error::Config("isolation_min_gain must be >= 0".into()));
        }
        Ok(())
    }

    /// Distal links have more free Jacobian columns and fit noise and model error that a
    /// proximal contact leaves on the distal joints, so they must win by a clear amount.
    #[inline]
    pub fn prefers(&self, candidate: f64, best: f64) -> bool {
        candidate < best * (1.0 - self.margin) && best - candidate >= self.min_gain
    }
}

/// Fit-based link isolation: fits every link from `start` outward and keeps the lowest cost
/// under `criterion`. Returns the chosen fit; `costs` gets the cost per candidate (NaN for
/// links not tried).
#[allow(clippy::too_many_arguments)]
pub fn isolate_contact_rows(
    model: &Model,
    data: &mut Data,
    ws: &mut FitWorkspace,
    start: usize,
    q: &[f64],
    tau_ext: &[f64],
    opts: &FitOptions,
    criterion: &IsolationCriterion,
    costs: &mut [f64],
) -> Result<ContactFit> {
    check_window(model, start, q, tau_ext)?;
    check_weights(model, opts)?;
    criterion.validate()?;
    let n = model.dof();
    let last = &q[q.len() - n..];
    let mut best: Option<ContactFit> = None;
    for c in costs.iter_mut() {
        *c = f64::NAN;
    }
    for link in start..n {
        let rows = q.chunks_exact(n).zip(tau_ext.chunks_exact(n));
        let fit = fit_contact_iter(model, data, ws, link, rows, last, opts);
        costs[link] = fit.cost;
        best = match best {
            Some(b) if !criterion.prefers(fit.cost, b.cost) => Some(b),
            _ => Some(fit),
        };
    }
    best.ok_or_else(|| Error::Input("no candidate link".into()))
}
