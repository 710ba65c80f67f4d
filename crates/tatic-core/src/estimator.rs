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
        if self.window == 0 {
            return Err(Error::Config("window must be >= 1".into()));
        }
        self.criterion.validate()?;
        if self.fit.weights.is_some() {
            return Err(Error::Config("set isolation_weighted instead of fit weights".into()));
        }
        if let Some(f) = &self.friction {
            f.validate(n)?;
        }
        self.fit.validate()
    }
}

/// Result of one sample; `tau_ext` is read with [`ContactEstimator::tau_ext`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepOutput {
    pub eta: f64,
    pub eta_bar: f64,
    pub contact: bool,
    /// Chosen link (per `isolation`), -1 when there is no contact.
    pub link: i32,
    /// Eq. 5 pick, -1 when there is no contact.
    pub link_rule: i32,
    /// Fit-based pick (only with `Isolation::Fit`), held between windows; -1 otherwise.
    pub link_fit: i32,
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
    n: usize,
    k: u64,
    tau_ext: Vec<f64>,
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
    ring_q: Vec<f64>,
    ring_tau: Vec<f64>,
    ring_len: usize,
    ring_head: usize,
    costs: Vec<f64>,
    last_fit: Option<ContactFit>,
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
        Ok(Self {
            model,
            fit_opts,
            friction,
            data,
            fit_ws,
            n,
            k: 0,
            tau_ext: vec![0.0; n],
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
            ring_q: vec![0.0; w * n],
            ring_tau: vec![0.0; w * n],
            ring_len: 0,
            ring_head: 0,
            costs: vec![f64::NAN; n],
            last_fit: None,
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

    /// The fit of the last window processed with fit-based isolation.
    pub fn last_fit(&self) -> Option<ContactFit> {
        self.last_fit
    }

    /// Per-candidate costs of the last fit-based isolation (NaN: not tried).
    pub fn last_costs(&self) -> &[f64] {
        &self.costs
    }

    /// Forgets all filter, observer and detector state.
    pub fn reset(&mut self) {
        self.k = 0;
        self.eta_bar = 0.0;
        self.contact = false;
        self.above = 0;
        self.below = 0;
        self.in_contact_samples = 0;
        self.link_fit = -1;
        self.ring_len = 0;
        self.ring_head = 0;
        self.last_fit = None;
        for v in [
            &mut self.tau_ext,
            &mut self.qd_prev,
            &mut self.qdd_filt,
            &mut self.p0,
            &mut self.integral,
            &mut self.tau_friction,
        ] {
            v.iter_mut().for_each(|x| *x = 0.0);
        }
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

    /// One sample. Validates input, then runs the allocation-free update.
    pub fn step(
        &mut self,
        q: &[f64],
        qd: &[f64],
        tau_meas: &[f64],
        qdd: Option<&[f64]>,
    ) -> Result<StepOutput> {
        self.check(q, qd, tau_meas, qdd)?;
        Ok(self.step_unchecked(q, qd, tau_meas, qdd))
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
        if out_tau_ext.len() != q.len() || out.len() != rows {
            return Err(Error::Input("output buffers have the wrong size".into()));
        }
        check_finite("Q", q)?;
        check_finite("QD", qd)?;
        check_finite("TAU", tau_meas)?;
        for r in 0..rows {
            let sl = r * n..(r + 1) * n;
            let acc = qdd.map(|a| &a[sl.clone()]);
            out[r] = self.step_unchecked(&q[sl.clone()], &qd[sl.clone()], &tau_meas[sl.clone()], acc);
            out_tau_ext[sl].copy_from_slice(&self.tau_ext);
        }
        Ok(())
    }

    fn estimate_tau_ext(&mut self, q: &[f64], qd: &[f64], tau: &[f64], qdd: Option<&[f64]>) {
        let n = self.n;
        let dt = self.config.dt;
        match self.config.observer {
            Observer::Residual => {
                if qdd.is_none() {
                    // Backward difference then a first-order low-pass: causal, and the lag it
                    // adds is the price of keeping differentiation noise bounded.
                    let rc = 1.0 / (2.0 * std::f64::consts::PI * self.config.qdd_cutoff_hz);
                    let alpha = dt / (dt + rc);
                    for j in 0..n {
                        let raw = if self.k == 0 { 0.0 } else { (qd[j] - self.qd_prev[j]) / dt };
                        self.qdd_filt[j] += alpha * (raw - self.qdd_filt[j]);
                    }
                }
                let acc: &[f64] = qdd.unwrap_or(&self.qdd_filt);
                dynamics::rnea(&self.model, &mut self.data, q, qd, acc, &mut self.scratch);
                self.friction.torque_into(qd, &mut self.tau_friction);
                // Sign: tau_ext = J^T f with f the force applied TO the robot (see the module
                // doc); the paper's Eq. 3 writes the negation (the torque the robot exerts).
                for j in 0..n {
                    self.tau_ext[j] = self.scratch[j] + self.tau_friction[j] - tau[j];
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
                if self.k == 0 {
                    self.p0.copy_from_slice(&self.scratch);
                    self.integral.iter_mut().for_each(|x| *x = 0.0);
                    self.tau_ext.iter_mut().for_each(|x| *x = 0.0);
                }
                self.friction.torque_into(qd, &mut self.tau_friction);
                for j in 0..n {
                    if self.k > 0 {
                        self.integral[j] +=
                            (tau[j] - self.tau_friction[j] - self.scratch2[j] + self.tau_ext[j]) * dt;
                    }
                    self.tau_ext[j] =
                        self.config.momentum_gain[j] * (self.scratch[j] - self.p0[j] - self.integral[j]);
                }
            }
        }
        self.qd_prev.copy_from_slice(qd);
    }

    fn step_unchecked(&mut self, q: &[f64], qd: &[f64], tau: &[f64], qdd: Option<&[f64]>) -> StepOutput {
        let n = self.n;
        self.estimate_tau_ext(q, qd, tau, qdd);
        let mut sq = 0.0;
        for j in 0..n {
            let w = self.config.w_tau[j] * self.tau_ext[j];
            sq += w * w;
        }
        let eta = sq.sqrt();
        self.eta_bar =
            if self.k == 0 { eta } else { self.eta_bar + self.config.ewma_alpha * (eta - self.eta_bar) };
        self.k += 1;

        // Eq. 4 persistence.
        if self.eta_bar > self.config.threshold {
            self.above += 1;
            self.below = 0;
        } else {
            self.below += 1;
            self.above = 0;
        }
        if !self.contact && self.above >= self.config.n_on {
            self.contact = true;
            self.in_contact_samples = 0;
            self.link_fit = -1;
        } else if self.contact && self.below >= self.config.n_off {
            self.contact = false;
            self.link_fit = -1;
        }

        // Window of the most recent samples for the fit.
        let w = self.config.window;
        let h = self.ring_head;
        self.ring_q[h * n..(h + 1) * n].copy_from_slice(q);
        self.ring_tau[h * n..(h + 1) * n].copy_from_slice(&self.tau_ext);
        self.ring_head = (h + 1) % w;
        self.ring_len = (self.ring_len + 1).min(w);

        let link_rule = if self.contact { self.rule_link() } else { -1 };
        if self.contact {
            self.in_contact_samples += 1;
            if self.config.isolation == Isolation::Fit
                && self.ring_len == w
                && self.in_contact_samples.is_multiple_of(w)
            {
                let start = link_rule.max(0) as usize;
                self.link_fit = self.isolate(start, q) as i32;
            }
        }
        let link = match self.config.isolation {
            Isolation::Threshold => link_rule,
            Isolation::Fit if self.contact => {
                if self.link_fit >= 0 {
                    self.link_fit
                } else {
                    link_rule
                }
            }
            Isolation::Fit => -1,
        };
        StepOutput {
            eta,
            eta_bar: self.eta_bar,
            contact: self.contact,
            link,
            link_rule,
            link_fit: self.link_fit,
        }
    }

    /// Eq. 5: the largest j with |tau_ext_j| > tau_th_j (then j+1 is inactive or j is last).
    fn rule_link(&self) -> i32 {
        (0..self.n).rev().find(|&j| self.tau_ext[j].abs() > self.config.tau_th[j]).map_or(-1, |j| j as i32)
    }

    fn isolate(&mut self, start: usize, last_q: &[f64]) -> usize {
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
        self.last_fit = best;
        best.map_or(start, |b| b.link)
    }
}
