//! The 1 kHz contact estimator (paper Eq. 3-5): external-torque estimate, EWMA + persistence
//! detection, and link localization, with the force fit of Eq. 6-7 for fit-based isolation.
//!
//! Sign convention: the robot obeys M qdd + h = tau_meas + tau_ext with tau_ext = J_c^T f_c,
//! where f_c is the force applied to the robot (the human's push). The paper's Eq. 1 and 3
//! carry the opposite sign (Franka's convention: the torque the robot exerts on its
//! environment); tatic reports the push itself so that a fitted force points the way the
//! person pushed.

use crate::dynamics::{self, Data};
use crate::error::{check_finite, check_len, Error, Result};
use crate::fit::{self, ContactFit, FitOptions, FitWorkspace, IsolationCriterion};
use crate::model::{Friction, Model};
use crate::spatial::Vec3;
use crate::surface::{SurfaceEvidence, SurfaceOptions};

/// Samples between stored snapshots of the bias estimate.
const BIAS_STRIDE: usize = 10;
/// The smallest sample period accepted (100 kHz): with bias_delay <= 10 s the bias history
/// stays below 10^5 slots.
const MIN_DT: f64 = 1e-5;
/// The largest window or grid count accepted (100 s of samples at 1 kHz).
const MAX_COUNT: usize = 100_000;

/// How tau_ext is estimated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Observer {
    /// Eq. 3, (M qdd + h) - tau_meas, with qdd from a causal filter of differentiated qd.
    Residual,
    /// Generalized-momentum observer (De Luca; Haddadin et al. 2017): no qdd needed.
    Momentum,
}

/// How the contacted link is chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Isolation {
    /// Eq. 5: the most distal joint whose residual exceeds tau_th.
    Threshold,
    /// Fit every link from the Eq. 5 pick outward over the last window; lowest cost wins.
    Fit,
    /// The running posterior over links from the contact's accumulated surface evidence
    /// (friction-cone fit over the capsule surface, point fixed on the link; `surface.rs`).
    Posterior,
}

/// Where fit-based isolation starts its search.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IsolationStart {
    /// The Eq. 5 pick at the window's last sample (the original rule).
    Sample,
    /// The Eq. 5 rule applied to the window mean of tau_ext (less noisy than one sample).
    Window,
    /// Link 0: every link is a candidate.
    Base,
}

/// When a sample arrives: at the nominal period, after `dt` seconds, or at timestamp `t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SampleTime {
    Nominal,
    Dt(f64),
    At(f64),
}

/// Which fit a [`ContactEstimate`] is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FitKind {
    /// Paper Eq. 6-7: unweighted least squares on the link's centreline, one window.
    Centreline,
    /// Friction-cone fit on the capsule surface, point accumulated over the contact.
    Surface,
}

/// The latest contact estimate: point on the link and force, from the window that ended at
/// sample `sample` (the estimator's sample counter).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactEstimate {
    pub kind: FitKind,
    pub link: usize,
    /// Along the segment, 0 = a (base side), 1 = b (tip side); beyond on the end caps.
    pub s: f64,
    /// Angle around the segment (rad); NaN for a centreline fit.
    pub angle: f64,
    /// Contact point in link coordinates.
    pub point_link: Vec3,
    /// Contact point in the world at the window's last sample.
    pub point: Vec3,
    /// Force applied to the robot, world frame (N).
    pub force: Vec3,
    /// Centreline: 1/2 sum of squared residuals (Nm^2). Surface: the latest window's cost at
    /// the point, in W_tau noise units.
    pub cost: f64,
    /// Surface fit: whether the push (friction-cone) hypothesis won over the pull one.
    /// Always true for a centreline fit, which has no such hypothesis.
    pub push: bool,
    pub sample: u64,
}

#[derive(Clone, Debug, PartialEq)]
pub struct EstimatorConfig {
    pub observer: Observer,
    /// Sample period (s).
    pub dt: f64,
    /// Cut-off of the first-order low-pass applied to the differentiated velocity (Hz).
    pub qdd_cutoff_hz: f64,
    /// Diagonal observer gain K_O (1/s), one per joint.
    pub momentum_gain: Vec<f64>,
    /// Joint friction the model subtracts; `None` uses the robot's own.
    pub friction: Option<Friction>,
    /// Diagonal of W_tau in eta = ||W_tau tau_ext||.
    pub w_tau: Vec<f64>,
    /// EWMA weight of the newest sample: eta_bar += alpha (eta - eta_bar).
    pub ewma_alpha: f64,
    /// theta_tau, compared with eta_bar.
    pub threshold: f64,
    pub n_on: usize,
    pub n_off: usize,
    /// Per-joint activity threshold of Eq. 5 (Nm).
    pub tau_th: Vec<f64>,
    /// Samples per force-fit window (one semantic step).
    pub window: usize,
    pub fit: FitOptions,
    /// Compare candidate links with fits whose rows are weighted by W_tau (whitened least
    /// squares: costs in noise units, so `criterion.min_gain` has a meaning across robots).
    pub isolation_weighted: bool,
    pub isolation: Isolation,
    pub criterion: IsolationCriterion,
    pub isolation_start: IsolationStart,
    /// A sample later than this after the previous one (s) is a gap: the observer and the
    /// detector restart as after `reset` (the bias estimate is kept). Shorter late samples are
    /// integrated over their real dt.
    pub max_gap: f64,
    /// Surface evidence and posterior settings.
    pub surface: SurfaceOptions,
    /// `settled` needs this posterior on the pick...
    pub settle_prob: f64,
    /// ...and the same pick for this many consecutive windows.
    pub settle_windows: usize,
    /// Time constant (s) of the free-motion bias estimate subtracted from tau_ext; 0 = off.
    /// Tracks slowly varying model error (pose-dependent gravity and friction mismatch) while
    /// no contact is detected and no joint exceeds tau_th; frozen otherwise.
    pub bias_time: f64,
    /// The bias subtracted is the estimate from this long ago (s), so the slow start of a push
    /// (a person ramps up over 0.1-0.5 s) is not absorbed into the bias before detection.
    pub bias_delay: f64,
    /// Detect on the bias-compensated tau_ext (true) or on the uncompensated one (false: the
    /// bias then only serves isolation and the fit).
    pub bias_detect: bool,
    /// Run the fit rule alongside `Isolation::Posterior` (for `link_fit`; ~7 fits a window).
    pub fit_rule: bool,
    /// Row weights of the surface evidence (noise units of the posterior); None uses W_tau.
    /// In contact the residual also carries model error that free-motion W_tau may not.
    pub posterior_weights: Option<Vec<f64>>,
    /// The push's rise (`StepOutput::rise`) is measured back from the detection to the last
    /// sample whose whitened residual norm ||W_tau tau_ext|| was below this fraction of its
    /// value at the detection.
    pub rise_fraction: f64,
    /// How far back the rise is looked for (s); a longer rise reads as this.
    pub rise_horizon: f64,
}

impl EstimatorConfig {
    pub fn defaults(n: usize) -> Self {
        Self {
            observer: Observer::Residual,
            dt: 1e-3,
            qdd_cutoff_hz: 20.0,
            momentum_gain: vec![50.0; n],
            friction: None,
            w_tau: vec![1.0; n],
            ewma_alpha: 0.05,
            threshold: 1.5,
            n_on: 10,
            n_off: 50,
            tau_th: vec![1.0; n],
            window: 20,
            fit: FitOptions::default(),
            isolation_weighted: false,
            isolation: Isolation::Threshold,
            criterion: IsolationCriterion::default(),
            isolation_start: IsolationStart::Sample,
            max_gap: 0.02,
            surface: SurfaceOptions::default(),
            settle_prob: 0.9,
            settle_windows: 3,
            bias_time: 0.0,
            bias_delay: 0.5,
            bias_detect: true,
            fit_rule: true,
            posterior_weights: None,
            rise_fraction: 0.35,
            rise_horizon: 1.0,
        }
    }

    pub fn validate(&self, n: usize) -> Result<()> {
        let pos = |name: &str, x: f64| {
            if x.is_finite() && x > 0.0 {
                Ok(())
            } else {
                Err(Error::Config(format!("{name} must be a finite number > 0, got {x}")))
            }
        };
        pos("dt", self.dt)?;
        // Buffers are sized by durations over dt (bias_delay / dt) and by window and grid
        // counts: bounded here, so no config can overflow an allocation (found by fuzzing:
        // dt = 5e-324 panicked with "capacity overflow").
        if !(MIN_DT..=1.0).contains(&self.dt) {
            return Err(Error::Config(format!("dt must be in [{MIN_DT:e}, 1] s, got {:e}", self.dt)));
        }
        pos("qdd_cutoff_hz", self.qdd_cutoff_hz)?;
        pos("threshold", self.threshold)?;
        if !(self.ewma_alpha > 0.0 && self.ewma_alpha <= 1.0) {
            return Err(Error::Config(format!("ewma_alpha must be in (0, 1], got {}", self.ewma_alpha)));
        }
        for (name, v) in
            [("momentum_gain", &self.momentum_gain), ("W_tau", &self.w_tau), ("tau_th", &self.tau_th)]
        {
            if v.len() != n {
                return Err(Error::Config(format!("{name} needs {n} values, got {}", v.len())));
            }
            if v.iter().any(|x| !x.is_finite() || *x < 0.0) {
                return Err(Error::Config(format!("{name} values must be finite and >= 0")));
            }
        }
        if self.n_on == 0 || self.n_off == 0 {
            return Err(Error::Config("N_on and N_off must be >= 1".into()));
        }
        if self.window == 0 || self.window > MAX_COUNT {
            return Err(Error::Config(format!("window must be in [1, {MAX_COUNT}], got {}", self.window)));
        }
        self.criterion.validate()?;
        if !(self.max_gap.is_finite() && self.max_gap >= self.dt) {
            return Err(Error::Config(format!("max_gap must be >= dt, got {}", self.max_gap)));
        }
        if !(self.bias_time.is_finite() && self.bias_time >= 0.0) {
            return Err(Error::Config(format!("bias_time must be >= 0, got {}", self.bias_time)));
        }
        if !(self.bias_delay.is_finite() && (0.0..=10.0).contains(&self.bias_delay)) {
            return Err(Error::Config(format!("bias_delay must be in [0, 10] s, got {}", self.bias_delay)));
        }
        if !(0.0..=1.0).contains(&self.settle_prob) {
            return Err(Error::Config(format!("settle_prob must be in [0, 1], got {}", self.settle_prob)));
        }
        if let Some(w) = &self.posterior_weights {
            if w.len() != n || w.iter().any(|x| !x.is_finite() || *x < 0.0) {
                return Err(Error::Config(format!("posterior_weights needs {n} finite values >= 0")));
            }
        }
        if !(self.rise_fraction > 0.0 && self.rise_fraction < 1.0) {
            return Err(Error::Config(format!(
                "rise_fraction must be in (0, 1), got {}",
                self.rise_fraction
            )));
        }
        if !(self.rise_horizon.is_finite() && self.rise_horizon >= self.dt && self.rise_horizon <= 10.0) {
            return Err(Error::Config(format!(
                "rise_horizon must be in [dt, 10] s, got {}",
                self.rise_horizon
            )));
        }
        if self.settle_windows == 0 {
            return Err(Error::Config("settle_windows must be >= 1".into()));
        }
        let so = &self.surface;
        if !(so.cone_angle.is_finite() && so.cone_angle > 0.0 && so.cone_angle < std::f64::consts::FRAC_PI_2)
        {
            return Err(Error::Config(format!(
                "cone_angle_deg must be in (0, 90), got {}",
                so.cone_angle.to_degrees()
            )));
        }
        if !(so.forget > 0.0 && so.forget <= 1.0) {
            return Err(Error::Config(format!("posterior_forget must be in (0, 1], got {}", so.forget)));
        }
        for (name, x) in [
            ("pull_penalty", so.pull_penalty),
            ("link_penalty", so.link_penalty),
            ("posterior_temperature", so.temperature),
        ] {
            if !(x.is_finite() && x >= 0.0) {
                return Err(Error::Config(format!("{name} must be a finite number >= 0, got {x}")));
            }
        }
        if so.temperature <= 0.0 {
            return Err(Error::Config("posterior_temperature must be > 0".into()));
        }
        if so.n_s < 2 || so.n_phi < 3 || so.n_s > 1000 || so.n_phi > 1000 {
            return Err(Error::Config(format!(
                "surface_grid needs 2..=1000 points along and 3..=1000 around, got [{}, {}]",
                so.n_s, so.n_phi
            )));
        }
        if self.fit.weights.is_some() {
            return Err(Error::Config("set isolation_weighted instead of fit weights".into()));
        }
        if let Some(f) = &self.friction {
            f.validate(n)?;
        }
        self.fit.validate()
    }
}

/// Result of one sample. `tau_ext`, the link posterior and the latest fit are read with
/// [`ContactEstimator::tau_ext`], [`ContactEstimator::posterior`] and
/// [`ContactEstimator::estimate`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepOutput {
    pub eta: f64,
    pub eta_bar: f64,
    pub contact: bool,
    /// Chosen link (per `isolation`), -1 when there is no contact.
    pub link: i32,
    /// Eq. 5 pick, -1 when there is no contact.
    pub link_rule: i32,
    /// Fit-rule pick (with `Isolation::Fit` or `Posterior`), held between windows; -1 otherwise.
    pub link_fit: i32,
    /// Posterior pick, held between windows; -1 before the contact's first window.
    pub link_post: i32,
    /// This sample came after a gap longer than `max_gap`: the estimator restarted.
    pub gap: bool,
    /// A window ended at this sample and `estimate()` is new.
    pub fit_new: bool,
    /// The pick has been stable (see `settle_prob`, `settle_windows`).
    pub settled: bool,
    /// The period this sample was integrated over (s).
    pub dt: f64,
    /// The current contact's rise (s): from the detection back to the last sample whose
    /// whitened residual norm was below `rise_fraction` of its value at the detection (at most
    /// `rise_horizon`); 0 without contact. A person's abrupt push (a Stop) rises in tens of ms,
    /// a gradual one (a Slow) in a hundred or more: the detector's latency hides this from the
    /// force the estimator fits after the detection.
    pub rise: f64,
}

impl StepOutput {
    pub const EMPTY: StepOutput = StepOutput {
        eta: 0.0,
        eta_bar: 0.0,
        contact: false,
        link: -1,
        link_rule: -1,
        link_fit: -1,
        link_post: -1,
        gap: false,
        fit_new: false,
        settled: false,
        dt: 0.0,
        rise: 0.0,
    };
}

/// Result of a block of samples (one semantic step): the last sample's output, with the
/// per-sample events of the block folded in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BlockOutput {
    /// The last sample's output, except `gap` and `fit_new`, which say whether any sample of
    /// the block had them.
    pub last: StepOutput,
    pub samples: usize,
    /// Samples of the block in contact.
    pub contact_samples: usize,
    /// A contact started within the block.
    pub onset: bool,
    /// A contact ended within the block.
    pub release: bool,
    pub eta_bar_max: f64,
}

#[derive(Clone, Debug)]
pub struct ContactEstimator {
    model: Model,
    config: EstimatorConfig,
    friction: Friction,
    data: Data,
    fit_ws: FitWorkspace,
    /// `config.fit` with the row weights `isolation_weighted` asks for.
    fit_opts: FitOptions,
    /// `config.fit` without weights: the paper's fit, which `last_fit` reports.
    paper_opts: FitOptions,
    n: usize,
    k: u64,
    /// Samples since the last restart (start, reset or gap): the observer's own clock.
    k_obs: u64,
    t_prev: Option<f64>,
    tau_ext: Vec<f64>,
    tau_raw: Vec<f64>,
    /// The running bias estimate and, in `bias_hist`, snapshots of it every BIAS_STRIDE samples
    /// (a ring); `bias` is the delayed one that is subtracted.
    bias_now: Vec<f64>,
    bias: Vec<f64>,
    bias_hist: Vec<f64>,
    bias_slots: usize,
    bias_head: usize,
    bias_filled: usize,
    bias_count: u64,
    /// Updates behind each snapshot in `bias_hist`: a snapshot is used only once mature.
    bias_hist_count: Vec<u64>,
    scratch: Vec<f64>,
    scratch2: Vec<f64>,
    tau_friction: Vec<f64>,
    qd_prev: Vec<f64>,
    qdd_filt: Vec<f64>,
    p0: Vec<f64>,
    integral: Vec<f64>,
    eta_bar: f64,
    contact: bool,
    above: usize,
    below: usize,
    in_contact_samples: usize,
    link_fit: i32,
    link_post: i32,
    last_pick: i32,
    same_pick: usize,
    settled: bool,
    ring_q: Vec<f64>,
    ring_tau: Vec<f64>,
    ring_len: usize,
    ring_head: usize,
    window_mean: Vec<f64>,
    costs: Vec<f64>,
    last_fit: Option<ContactFit>,
    estimate: Option<ContactEstimate>,
    surface: SurfaceEvidence,
    posterior: Vec<f64>,
    /// ||W_tau tau_ext|| of the last `rise_ring.len()` samples (a ring), for the rise.
    rise_ring: Vec<f64>,
    rise_head: usize,
    rise_len: usize,
    rise: f64,
}

impl ContactEstimator {
    pub fn new(model: Model, config: EstimatorConfig) -> Result<Self> {
        let n = model.dof();
        config.validate(n)?;
        let friction = config.friction.clone().unwrap_or_else(|| model.friction.clone());
        let data = Data::new(&model);
        let fit_ws = FitWorkspace::new(&model);
        let w = config.window;
        let fit_opts = FitOptions {
            weights: config.isolation_weighted.then(|| config.w_tau.clone()),
            ..config.fit.clone()
        };
        let paper_opts = FitOptions { weights: None, ..config.fit.clone() };
        let bias_slots = ((config.bias_delay / config.dt) as usize / BIAS_STRIDE).max(1);
        let rise_slots = ((config.rise_horizon / config.dt).round() as usize).max(1) + 1;
        let surface = SurfaceEvidence::new(
            &model,
            SurfaceOptions { f_max: config.fit.f_max, ..config.surface.clone() },
        );
        Ok(Self {
            model,
            fit_opts,
            paper_opts,
            friction,
            data,
            fit_ws,
            n,
            k: 0,
            k_obs: 0,
            t_prev: None,
            tau_ext: vec![0.0; n],
            tau_raw: vec![0.0; n],
            bias_now: vec![0.0; n],
            bias: vec![0.0; n],
            bias_hist: vec![0.0; bias_slots * n],
            bias_slots,
            bias_head: 0,
            bias_filled: 0,
            bias_count: 0,
            bias_hist_count: vec![0; bias_slots],
            scratch: vec![0.0; n],
            scratch2: vec![0.0; n],
            tau_friction: vec![0.0; n],
            qd_prev: vec![0.0; n],
            qdd_filt: vec![0.0; n],
            p0: vec![0.0; n],
            integral: vec![0.0; n],
            eta_bar: 0.0,
            contact: false,
            above: 0,
            below: 0,
            in_contact_samples: 0,
            link_fit: -1,
            link_post: -1,
            last_pick: -1,
            same_pick: 0,
            settled: false,
            ring_q: vec![0.0; w * n],
            ring_tau: vec![0.0; w * n],
            ring_len: 0,
            ring_head: 0,
            window_mean: vec![0.0; n],
            costs: vec![f64::NAN; n],
            last_fit: None,
            estimate: None,
            surface,
            posterior: vec![0.0; n],
            rise_ring: vec![0.0; rise_slots],
            rise_head: 0,
            rise_len: 0,
            rise: 0.0,
            config,
        })
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    pub fn config(&self) -> &EstimatorConfig {
        &self.config
    }

    pub fn tau_ext(&self) -> &[f64] {
        &self.tau_ext
    }

    /// Samples processed since the start or the last `reset`.
    pub fn samples(&self) -> u64 {
        self.k
    }

    /// The free-motion bias estimate subtracted from tau_ext (zeros with `bias_time` = 0): the
    /// running estimate as it was `bias_delay` ago, frozen during a contact.
    pub fn bias(&self) -> &[f64] {
        &self.bias
    }

    /// The paper's Eq. 6-7 fit (unweighted, centreline) on the chosen link over the last
    /// window of the current contact; None outside a contact. With `isolation_weighted` the
    /// candidates were compared with weighted fits, but this one is refitted unweighted.
    pub fn last_fit(&self) -> Option<ContactFit> {
        self.last_fit
    }

    /// Per-candidate costs of the last fit-rule isolation (NaN: not tried; weighted when
    /// `isolation_weighted`).
    pub fn last_costs(&self) -> &[f64] {
        &self.costs
    }

    /// The latest contact estimate of the current contact (None before its first window and
    /// after a release: never stale). Surface fit on the posterior pick with
    /// `Isolation::Posterior`, the paper's centreline fit on the chosen link otherwise.
    pub fn estimate(&self) -> Option<&ContactEstimate> {
        self.estimate.as_ref()
    }

    /// Posterior over links during a contact (sums to 1; uniform until its first window);
    /// zeros without contact. Only `Isolation::Posterior` computes one; the other rules
    /// report their pick as a one-hot.
    pub fn posterior(&self) -> &[f64] {
        &self.posterior
    }

    /// Accumulated surface evidence per link (noise units; lower is better).
    pub fn evidence(&self) -> &[f64] {
        self.surface.evidence()
    }

    /// Forgets all filter, observer, detector and bias state.
    pub fn reset(&mut self) {
        self.restart();
        self.k = 0;
        self.t_prev = None;
        self.bias.iter_mut().for_each(|x| *x = 0.0);
        self.bias_now.iter_mut().for_each(|x| *x = 0.0);
        self.bias_hist.iter_mut().for_each(|x| *x = 0.0);
        self.bias_head = 0;
        self.bias_filled = 0;
        self.bias_count = 0;
    }

    /// Restart after a gap: observer and detector from scratch, the bias estimate kept.
    fn restart(&mut self) {
        self.k_obs = 0;
        self.eta_bar = 0.0;
        self.above = 0;
        self.below = 0;
        self.ring_len = 0;
        self.ring_head = 0;
        self.rise_len = 0;
        self.rise_head = 0;
        self.end_contact();
        for v in [
            &mut self.tau_ext,
            &mut self.tau_raw,
            &mut self.qd_prev,
            &mut self.qdd_filt,
            &mut self.p0,
            &mut self.integral,
            &mut self.tau_friction,
        ] {
            v.iter_mut().for_each(|x| *x = 0.0);
        }
    }

    fn end_contact(&mut self) {
        self.contact = false;
        self.in_contact_samples = 0;
        self.link_fit = -1;
        self.link_post = -1;
        self.last_pick = -1;
        self.same_pick = 0;
        self.settled = false;
        self.last_fit = None;
        self.estimate = None;
        self.rise = 0.0;
        self.surface.reset();
        self.posterior.iter_mut().for_each(|x| *x = 0.0);
    }

    fn check(&self, q: &[f64], qd: &[f64], tau: &[f64], qdd: Option<&[f64]>) -> Result<()> {
        check_len("q", q, self.n)?;
        check_len("qd", qd, self.n)?;
        check_len("tau_meas", tau, self.n)?;
        check_finite("q", q)?;
        check_finite("qd", qd)?;
        check_finite("tau_meas", tau)?;
        if let Some(a) = qdd {
            check_len("qdd", a, self.n)?;
            check_finite("qdd", a)?;
        }
        Ok(())
    }

    /// The period of the next sample, or an error for a timestamp that does not advance.
    fn period(&self, time: SampleTime) -> Result<(f64, Option<f64>)> {
        match time {
            SampleTime::Nominal => Ok((self.config.dt, None)),
            SampleTime::Dt(dt) => {
                if dt.is_finite() && dt > 0.0 {
                    Ok((dt, None))
                } else {
                    Err(Error::Input(format!("dt must be a finite number > 0, got {dt}")))
                }
            }
            SampleTime::At(t) => {
                if !t.is_finite() {
                    return Err(Error::Input(format!("timestamp must be finite, got {t}")));
                }
                match self.t_prev {
                    None => Ok((self.config.dt, Some(t))),
                    Some(p) if t > p => Ok((t - p, Some(t))),
                    Some(p) => Err(Error::Input(format!(
                        "timestamps must increase: got {t} after {p} (a repeated or out-of-order sample)"
                    ))),
                }
            }
        }
    }

    /// One sample at the nominal period. Validates input, then runs the allocation-free update.
    pub fn step(
        &mut self,
        q: &[f64],
        qd: &[f64],
        tau_meas: &[f64],
        qdd: Option<&[f64]>,
    ) -> Result<StepOutput> {
        self.step_at(q, qd, tau_meas, qdd, SampleTime::Nominal)
    }

    /// One sample with its time: integrated over the real dt, or a restart after a gap.
    pub fn step_at(
        &mut self,
        q: &[f64],
        qd: &[f64],
        tau_meas: &[f64],
        qdd: Option<&[f64]>,
        time: SampleTime,
    ) -> Result<StepOutput> {
        self.check(q, qd, tau_meas, qdd)?;
        let (dt, t) = self.period(time)?;
        if t.is_some() {
            self.t_prev = t;
        }
        Ok(self.step_unchecked(q, qd, tau_meas, qdd, dt))
    }

    /// A recording, row-major (N, n). Every output slice has N rows; `tau_ext` is (N, n).
    /// Uses the same code path as [`step`](Self::step), sample by sample.
    #[allow(clippy::too_many_arguments)]
    pub fn process(
        &mut self,
        q: &[f64],
        qd: &[f64],
        tau_meas: &[f64],
        qdd: Option<&[f64]>,
        out_tau_ext: &mut [f64],
        out: &mut [StepOutput],
    ) -> Result<()> {
        self.process_timed(q, qd, tau_meas, qdd, None, out_tau_ext, out, |_, _| {})
    }

    /// [`process`](Self::process) with optional timestamps `t` (N,), calling
    /// `on_sample(row, self)` after each sample (to read the posterior or the estimate).
    /// Validates everything before the first sample, so an error leaves the state untouched.
    #[allow(clippy::too_many_arguments)]
    pub fn process_timed(
        &mut self,
        q: &[f64],
        qd: &[f64],
        tau_meas: &[f64],
        qdd: Option<&[f64]>,
        t: Option<&[f64]>,
        out_tau_ext: &mut [f64],
        out: &mut [StepOutput],
        mut on_sample: impl FnMut(usize, &Self),
    ) -> Result<()> {
        let rows = self.check_block(q, qd, tau_meas, qdd, t)?;
        let n = self.n;
        if out_tau_ext.len() != q.len() || out.len() != rows {
            return Err(Error::Input("output buffers have the wrong size".into()));
        }
        for r in 0..rows {
            let sl = r * n..(r + 1) * n;
            let acc = qdd.map(|a| &a[sl.clone()]);
            let dt = self.block_dt(t, r);
            out[r] = self.step_unchecked(&q[sl.clone()], &qd[sl.clone()], &tau_meas[sl.clone()], acc, dt);
            out_tau_ext[sl.clone()].copy_from_slice(&self.tau_ext);
            on_sample(r, self);
        }
        Ok(())
    }

    /// A block of samples (N, n), e.g. one semantic step, in one call: the same code path as
    /// `step`, sample by sample, with only the folded result returned. Validated before the
    /// first sample, so an error leaves the state untouched. Allocates nothing.
    pub fn step_block(
        &mut self,
        q: &[f64],
        qd: &[f64],
        tau_meas: &[f64],
        qdd: Option<&[f64]>,
        t: Option<&[f64]>,
    ) -> Result<BlockOutput> {
        let rows = self.check_block(q, qd, tau_meas, qdd, t)?;
        if rows == 0 {
            return Err(Error::Input("empty block: need at least one sample".into()));
        }
        let n = self.n;
        let mut res = BlockOutput {
            last: StepOutput::EMPTY,
            samples: rows,
            contact_samples: 0,
            onset: false,
            release: false,
            eta_bar_max: f64::NEG_INFINITY,
        };
        let (mut gap, mut fit_new) = (false, false);
        for r in 0..rows {
            let sl = r * n..(r + 1) * n;
            let acc = qdd.map(|a| &a[sl.clone()]);
            let dt = self.block_dt(t, r);
            let was = self.contact;
            let o = self.step_unchecked(&q[sl.clone()], &qd[sl.clone()], &tau_meas[sl], acc, dt);
            res.onset |= o.contact && !was;
            res.release |= was && !o.contact;
            res.contact_samples += o.contact as usize;
            res.eta_bar_max = res.eta_bar_max.max(o.eta_bar);
            gap |= o.gap;
            fit_new |= o.fit_new;
            res.last = o;
        }
        res.last.gap = gap;
        res.last.fit_new = fit_new && self.estimate.is_some();
        Ok(res)
    }

    fn block_dt(&mut self, t: Option<&[f64]>, r: usize) -> f64 {
        match t {
            None => self.config.dt,
            Some(ts) => {
                let dt = self.t_prev.map_or(self.config.dt, |p| ts[r] - p);
                self.t_prev = Some(ts[r]);
                dt
            }
        }
    }

    /// Shapes, finiteness and timestamp order of a block; returns its number of rows.
    fn check_block(
        &self,
        q: &[f64],
        qd: &[f64],
        tau_meas: &[f64],
        qdd: Option<&[f64]>,
        t: Option<&[f64]>,
    ) -> Result<usize> {
        let n = self.n;
        let rows = q.len() / n;
        if !q.len().is_multiple_of(n) || qd.len() != q.len() || tau_meas.len() != q.len() {
            return Err(Error::Input(format!("Q, QD and TAU must all be (N, {n})")));
        }
        if let Some(a) = qdd {
            if a.len() != q.len() {
                return Err(Error::Input(format!("QDD must be (N, {n}) like Q")));
            }
            check_finite("QDD", a)?;
        }
        if let Some(ts) = t {
            if ts.len() != rows {
                return Err(Error::Input(format!(
                    "T must have one timestamp per row ({rows}), got {}",
                    ts.len()
                )));
            }
            check_finite("T", ts)?;
            let mut prev = self.t_prev;
            for &x in ts {
                if let Some(p) = prev {
                    if x <= p {
                        return Err(Error::Input(format!("timestamps must increase: got {x} after {p}")));
                    }
                }
                prev = Some(x);
            }
        }
        check_finite("Q", q)?;
        check_finite("QD", qd)?;
        check_finite("TAU", tau_meas)?;
        Ok(rows)
    }

    fn estimate_tau_ext(&mut self, q: &[f64], qd: &[f64], tau: &[f64], qdd: Option<&[f64]>, dt: f64) {
        let n = self.n;
        let first = self.k_obs == 0;
        match self.config.observer {
            Observer::Residual => {
                if qdd.is_none() {
                    // Backward difference then a first-order low-pass: causal, and the lag it
                    // adds is the price of keeping differentiation noise bounded.
                    let rc = 1.0 / (2.0 * std::f64::consts::PI * self.config.qdd_cutoff_hz);
                    let alpha = dt / (dt + rc);
                    for j in 0..n {
                        let raw = if first { 0.0 } else { (qd[j] - self.qd_prev[j]) / dt };
                        self.qdd_filt[j] += alpha * (raw - self.qdd_filt[j]);
                    }
                }
                let acc: &[f64] = qdd.unwrap_or(&self.qdd_filt);
                dynamics::rnea(&self.model, &mut self.data, q, qd, acc, &mut self.scratch);
                self.friction.torque_into(qd, &mut self.tau_friction);
                // Sign: tau_ext = J^T f with f the force applied TO the robot (see the module
                // doc); the paper's Eq. 3 writes the negation (the torque the robot exerts).
                for j in 0..n {
                    self.tau_raw[j] = self.scratch[j] + self.tau_friction[j] - tau[j];
                }
            }
            Observer::Momentum => {
                // p = M qd; p_dot = tau_meas - tau_f - beta + tau_ext with beta = g - C^T qd.
                dynamics::momentum_terms(
                    &self.model,
                    &mut self.data,
                    q,
                    qd,
                    &mut self.scratch,
                    &mut self.scratch2,
                );
                if first {
                    self.p0.copy_from_slice(&self.scratch);
                    self.integral.iter_mut().for_each(|x| *x = 0.0);
                    self.tau_raw.iter_mut().for_each(|x| *x = 0.0);
                }
                self.friction.torque_into(qd, &mut self.tau_friction);
                for j in 0..n {
                    if !first {
                        // Integrated over the real period, so a late sample stays consistent.
                        self.integral[j] +=
                            (tau[j] - self.tau_friction[j] - self.scratch2[j] + self.tau_raw[j]) * dt;
                    }
                    self.tau_raw[j] =
                        self.config.momentum_gain[j] * (self.scratch[j] - self.p0[j] - self.integral[j]);
                }
            }
        }
        self.qd_prev.copy_from_slice(qd);
        // The bias follows the residual only while nobody touches the arm (no contact, and no
        // joint above its Eq. 5 activity threshold tau_th); what is subtracted is its value
        // bias_delay ago, from before a push that is still ramping up.
        let quiet = (0..n).all(|j| (self.tau_raw[j] - self.bias_now[j]).abs() <= self.config.tau_th[j]);
        if self.config.bias_time > 0.0 && !self.contact && (quiet || self.bias_count == 0) {
            // A plain mean until bias_time has passed, so the estimate starts up quickly.
            self.bias_count += 1;
            let a = (dt / self.config.bias_time).max(1.0 / self.bias_count as f64).min(1.0);
            let first = self.bias_filled == 0;
            for j in 0..n {
                self.bias_now[j] += a * (self.tau_raw[j] - self.bias_now[j]);
            }
            // A snapshot is mature once it averages half a time constant of samples; before
            // that (after a start or a release) the running estimate is used undelayed.
            let mature = ((0.5 * self.config.bias_time / self.config.dt) as u64).max(1);
            let mut delayed = false;
            if self.k.is_multiple_of(BIAS_STRIDE as u64) || first {
                let h = self.bias_head;
                if self.bias_filled == self.bias_slots && self.bias_hist_count[h] >= mature {
                    self.bias.copy_from_slice(&self.bias_hist[h * n..(h + 1) * n]);
                    delayed = true;
                }
                self.bias_hist[h * n..(h + 1) * n].copy_from_slice(&self.bias_now);
                self.bias_hist_count[h] = self.bias_count;
                self.bias_head = (h + 1) % self.bias_slots;
                self.bias_filled = (self.bias_filled + 1).min(self.bias_slots);
            } else {
                let oldest = self.bias_head;
                delayed = self.bias_filled == self.bias_slots && self.bias_hist_count[oldest] >= mature;
            }
            if !delayed {
                self.bias.copy_from_slice(&self.bias_now);
            }
        }
        for j in 0..n {
            self.tau_ext[j] = self.tau_raw[j] - self.bias[j];
        }
    }

    fn step_unchecked(
        &mut self,
        q: &[f64],
        qd: &[f64],
        tau: &[f64],
        qdd: Option<&[f64]>,
        dt: f64,
    ) -> StepOutput {
        let n = self.n;
        let gap = self.k > 0 && dt > self.config.max_gap;
        if gap {
            self.restart();
        }
        self.estimate_tau_ext(q, qd, tau, qdd, dt);
        let mut sq = 0.0;
        let detect = if self.config.bias_detect { &self.tau_ext } else { &self.tau_raw };
        for j in 0..n {
            let w = self.config.w_tau[j] * detect[j];
            sq += w * w;
        }
        let eta = sq.sqrt();
        // With bias_detect the detection's norm is the rise's (the same sum over tau_ext).
        self.push_rise_norm(if self.config.bias_detect { Some(eta) } else { None });
        self.eta_bar =
            if self.k_obs == 0 { eta } else { self.eta_bar + self.config.ewma_alpha * (eta - self.eta_bar) };
        self.k += 1;
        self.k_obs += 1;

        // Eq. 4 persistence.
        if self.eta_bar > self.config.threshold {
            self.above += 1;
            self.below = 0;
        } else {
            self.below += 1;
            self.above = 0;
        }
        if !self.contact && self.above >= self.config.n_on {
            self.end_contact();
            self.contact = true;
            self.rise = self.rise_back();
            let u = 1.0 / n as f64;
            self.posterior.iter_mut().for_each(|x| *x = u);
        } else if self.contact && self.below >= self.config.n_off {
            self.end_contact();
            // The arm has moved under the push: the pre-contact bias belongs to another pose.
            self.bias_count = 0;
            self.bias_filled = 0;
            self.bias_head = 0;
        }

        // Window of the most recent samples for the fit.
        let w = self.config.window;
        let h = self.ring_head;
        self.ring_q[h * n..(h + 1) * n].copy_from_slice(q);
        self.ring_tau[h * n..(h + 1) * n].copy_from_slice(&self.tau_ext);
        self.ring_head = (h + 1) % w;
        self.ring_len = (self.ring_len + 1).min(w);

        let link_rule = if self.contact { self.rule_link(&self.tau_ext) } else { -1 };
        let mut fit_new = false;
        if self.contact {
            self.in_contact_samples += 1;
            if self.ring_len == w && self.in_contact_samples.is_multiple_of(w) {
                self.window_update(link_rule, q);
                fit_new = true;
            }
        }
        let link = self.chosen(link_rule);
        StepOutput {
            eta,
            eta_bar: self.eta_bar,
            contact: self.contact,
            link,
            link_rule,
            link_fit: self.link_fit,
            link_post: self.link_post,
            gap,
            fit_new,
            settled: self.settled,
            dt,
            rise: if self.contact { self.rise } else { 0.0 },
        }
    }

    /// Appends ||W_tau tau_ext|| (bias-compensated, whatever `bias_detect` says: the rise is
    /// the push's, not the model error's) to the rise ring; `known`: that norm, when the
    /// caller has it already.
    fn push_rise_norm(&mut self, known: Option<f64>) {
        let norm = known.unwrap_or_else(|| {
            let mut sq = 0.0;
            for j in 0..self.n {
                let w = self.config.w_tau[j] * self.tau_ext[j];
                sq += w * w;
            }
            sq.sqrt()
        });
        let m = self.rise_ring.len();
        self.rise_ring[self.rise_head] = norm;
        self.rise_head = (self.rise_head + 1) % m;
        self.rise_len = (self.rise_len + 1).min(m);
    }

    /// At a detection: samples back from the newest to the last one below `rise_fraction` of
    /// the newest, times dt (the horizon when none is in the ring).
    fn rise_back(&self) -> f64 {
        let m = self.rise_ring.len();
        let newest = (self.rise_head + m - 1) % m;
        let level = self.config.rise_fraction * self.rise_ring[newest];
        for back in 1..self.rise_len {
            if self.rise_ring[(newest + m - back) % m] < level {
                return back as f64 * self.config.dt;
            }
        }
        (self.rise_len.saturating_sub(1) as f64 * self.config.dt).min(self.config.rise_horizon)
    }

    fn chosen(&self, link_rule: i32) -> i32 {
        if !self.contact {
            return -1;
        }
        let held = match self.config.isolation {
            Isolation::Threshold => -1,
            Isolation::Fit => self.link_fit,
            Isolation::Posterior => self.link_post,
        };
        if held >= 0 {
            held
        } else {
            link_rule
        }
    }

    /// Everything that runs once per window in contact: both fit-based picks, the paper's fit
    /// on the chosen link, and the surface estimate.
    fn window_update(&mut self, link_rule: i32, q: &[f64]) {
        let n = self.n;
        let w = self.config.window;
        if self.config.isolation == Isolation::Posterior {
            let (ring_q, ring_tau, head) = (&self.ring_q, &self.ring_tau, self.ring_head);
            let rows = (0..w).map(|r| {
                let i = (head + r) % w;
                (&ring_q[i * n..(i + 1) * n], &ring_tau[i * n..(i + 1) * n])
            });
            let w_post = self.config.posterior_weights.as_deref().unwrap_or(&self.config.w_tau);
            self.surface.add_window(&self.model, &mut self.data, rows, w_post);
            self.posterior.copy_from_slice(self.surface.posterior());
            self.link_post = self.surface.pick().map_or(-1, |l| l as i32);
        }
        let start = match self.config.isolation_start {
            IsolationStart::Sample => link_rule.max(0) as usize,
            IsolationStart::Window => {
                self.window_mean.iter_mut().for_each(|x| *x = 0.0);
                for r in 0..w {
                    for j in 0..n {
                        self.window_mean[j] += self.ring_tau[r * n + j] / w as f64;
                    }
                }
                let mean = std::mem::take(&mut self.window_mean);
                let l = self.rule_link(&mean).max(0) as usize;
                self.window_mean = mean;
                l
            }
            IsolationStart::Base => 0,
        };
        let fit_rule = match self.config.isolation {
            Isolation::Threshold => false,
            Isolation::Fit => true,
            Isolation::Posterior => self.config.fit_rule,
        };
        if fit_rule {
            let fit = self.isolate(start, q);
            self.link_fit = fit.link as i32;
            self.last_fit = Some(fit);
        }
        let link = self.chosen(link_rule);
        if link < 0 {
            return;
        }
        let link = link as usize;
        if self.config.isolation != Isolation::Posterior {
            // Without the surface evidence the only belief is the pick itself.
            self.posterior.iter_mut().enumerate().for_each(|(l, p)| *p = f64::from(u8::from(l == link)));
        }
        // The paper's fit: reuse the isolation's when it is that fit already.
        let reuse =
            fit_rule && matches!(self.last_fit, Some(f) if f.link == link && self.fit_opts.weights.is_none());
        if !reuse {
            let rows = (0..w).map(|r| {
                let i = (self.ring_head + r) % w;
                (&self.ring_q[i * n..(i + 1) * n], &self.ring_tau[i * n..(i + 1) * n])
            });
            self.last_fit = Some(fit::fit_contact_iter(
                &self.model,
                &mut self.data,
                &mut self.fit_ws,
                link,
                rows,
                q,
                &self.paper_opts,
            ));
        }
        // Settled: the same pick for settle_windows windows (and, for the posterior, enough
        // posterior mass on it).
        if link as i32 == self.last_pick {
            self.same_pick += 1;
        } else {
            self.last_pick = link as i32;
            self.same_pick = 1;
        }
        let mass_ok =
            self.config.isolation != Isolation::Posterior || self.posterior[link] >= self.config.settle_prob;
        self.settled = self.same_pick >= self.config.settle_windows && mass_ok;

        dynamics::forward_kinematics(&self.model, &mut self.data, q);
        let x = self.data.o_m_i[link];
        self.estimate = if self.config.isolation == Isolation::Posterior {
            self.surface.estimate(&self.model, link).map(|e| ContactEstimate {
                kind: FitKind::Surface,
                link,
                s: e.s,
                angle: e.angle,
                point_link: e.point_link,
                point: x.act_point(&e.point_link),
                force: x.rot * e.f_link,
                cost: e.cost,
                push: e.push,
                sample: self.k,
            })
        } else {
            self.last_fit.map(|f| ContactEstimate {
                kind: FitKind::Centreline,
                link,
                s: f.s,
                angle: f64::NAN,
                point_link: self.model.contact[link].point(f.s),
                point: f.point,
                force: f.f,
                cost: f.cost,
                push: true,
                sample: self.k,
            })
        };
    }

    /// Eq. 5: the largest j with |tau_j| > tau_th_j (then j+1 is inactive or j is last).
    fn rule_link(&self, tau: &[f64]) -> i32 {
        (0..self.n).rev().find(|&j| tau[j].abs() > self.config.tau_th[j]).map_or(-1, |j| j as i32)
    }

    fn isolate(&mut self, start: usize, last_q: &[f64]) -> ContactFit {
        let n = self.n;
        let w = self.config.window;
        let mut best: Option<ContactFit> = None;
        self.costs.iter_mut().for_each(|c| *c = f64::NAN);
        for link in start..n {
            let rows = (0..w).map(|r| {
                let i = (self.ring_head + r) % w;
                (&self.ring_q[i * n..(i + 1) * n], &self.ring_tau[i * n..(i + 1) * n])
            });
            let f = fit::fit_contact_iter(
                &self.model,
                &mut self.data,
                &mut self.fit_ws,
                link,
                rows,
                last_q,
                &self.fit_opts,
            );
            self.costs[link] = f.cost;
            best = match best {
                Some(b) if !self.config.criterion.prefers(f.cost, b.cost) => Some(b),
                _ => Some(f),
            };
        }
        // `start < n` always (it comes from a link index), so there is at least one candidate.
        best.unwrap_or(ContactFit {
            link: start,
            s: 0.0,
            f: Vec3::zeros(),
            cost: f64::INFINITY,
            point: Vec3::zeros(),
        })
    }
}
