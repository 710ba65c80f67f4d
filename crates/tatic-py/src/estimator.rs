//! `tatic_core.ContactEstimator` and its per-sample (or per-block) result.

use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use tatic_core::estimator::{
    BlockOutput, ContactEstimate, ContactEstimator, FitKind, SampleTime, StepOutput,
};

use crate::config;
use crate::convert::{self, err, value_error, with_slice};
use crate::robot::PyRobot;

/// Everything a consumer needs about one sample (or one block: then the last sample's state
/// with the block's events folded in). Immutable; arrays are built when read.
#[pyclass(module = "tatic_core", name = "StepResult", frozen)]
pub struct PyStepResult {
    tau_ext: Vec<f64>,
    posterior: Vec<f64>,
    estimate: Option<ContactEstimate>,
    #[pyo3(get)]
    eta: f64,
    #[pyo3(get)]
    eta_bar: f64,
    #[pyo3(get)]
    contact: bool,
    /// Chosen link index (per the `isolation` config), -1 without contact.
    #[pyo3(get)]
    link: i32,
    #[pyo3(get)]
    link_rule: i32,
    #[pyo3(get)]
    link_fit: i32,
    #[pyo3(get)]
    link_post: i32,
    #[pyo3(get)]
    gap: bool,
    #[pyo3(get)]
    fit_new: bool,
    #[pyo3(get)]
    settled: bool,
    #[pyo3(get)]
    dt: f64,
    /// The current contact's rise (s; 0 without contact): see `rise_fraction`.
    #[pyo3(get)]
    rise: f64,
    #[pyo3(get)]
    samples: usize,
    #[pyo3(get)]
    contact_samples: usize,
    #[pyo3(get)]
    onset: bool,
    #[pyo3(get)]
    release: bool,
    #[pyo3(get)]
    eta_bar_max: f64,
}

impl PyStepResult {
    fn new(est: &ContactEstimator, o: &StepOutput, block: Option<&BlockOutput>) -> Self {
        Self {
            tau_ext: est.tau_ext().to_vec(),
            posterior: est.posterior().to_vec(),
            estimate: est.estimate().copied(),
            eta: o.eta,
            eta_bar: o.eta_bar,
            contact: o.contact,
            link: o.link,
            link_rule: o.link_rule,
            link_fit: o.link_fit,
            link_post: o.link_post,
            gap: o.gap,
            fit_new: o.fit_new,
            settled: o.settled,
            dt: o.dt,
            rise: o.rise,
            samples: block.map_or(1, |b| b.samples),
            contact_samples: block.map_or(o.contact as usize, |b| b.contact_samples),
            onset: block.is_some_and(|b| b.onset),
            release: block.is_some_and(|b| b.release),
            eta_bar_max: block.map_or(o.eta_bar, |b| b.eta_bar_max),
        }
    }
}

pub fn estimate_dict<'py>(py: Python<'py>, e: &ContactEstimate, new: bool) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item(
        "kind",
        match e.kind {
            FitKind::Centreline => "centreline",
            FitKind::Surface => "surface",
        },
    )?;
    d.set_item("link", e.link)?;
    d.set_item("s", e.s)?;
    d.set_item("angle", e.angle)?;
    d.set_item("point_link", convert::vec1(py, e.point_link.as_slice()))?;
    d.set_item("point", convert::vec1(py, e.point.as_slice()))?;
    d.set_item("f", convert::vec1(py, e.force.as_slice()))?;
    d.set_item("cost", e.cost)?;
    d.set_item("push", e.push)?;
    d.set_item("sample", e.sample)?;
    d.set_item("new", new)?;
    Ok(d)
}

#[pymethods]
impl PyStepResult {
    #[getter]
    fn tau_ext<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        convert::vec1(py, &self.tau_ext)
    }

    /// Posterior over links (n,): sums to 1 in contact, zeros without.
    #[getter]
    fn posterior<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        convert::vec1(py, &self.posterior)
    }

    /// The current contact's latest estimate, or None (no contact, or before its first
    /// window). `fit["new"]` is `fit_new`.
    #[getter]
    fn fit<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        self.estimate.as_ref().map(|e| estimate_dict(py, e, self.fit_new)).transpose()
    }

    fn __repr__(&self) -> String {
        format!(
            "StepResult(contact={}, link={}, settled={}, fit_new={}, gap={}, eta_bar={:.4}, tau_ext={:?})",
            self.contact, self.link, self.settled, self.fit_new, self.gap, self.eta_bar, self.tau_ext
        )
    }
}

#[pyclass(module = "tatic_core", name = "ContactEstimator")]
pub struct PyContactEstimator {
    inner: ContactEstimator,
}

fn sample_time(dt: Option<f64>, t: Option<f64>) -> PyResult<SampleTime> {
    match (dt, t) {
        (None, None) => Ok(SampleTime::Nominal),
        (Some(d), None) => Ok(SampleTime::Dt(d)),
        (None, Some(t)) => Ok(SampleTime::At(t)),
        (Some(_), Some(_)) => Err(value_error("give dt or t, not both")),
    }
}

/// (N, n) inputs of a block or recording, with the shapes checked.
struct Rows {
    q: convert::Array,
    qd: convert::Array,
    tau: convert::Array,
    qdd: Option<convert::Array>,
    t: Option<convert::Array>,
    rows: usize,
}

#[allow(non_snake_case)]
fn rows_of(
    n: usize,
    Q: &Bound<'_, PyAny>,
    QD: &Bound<'_, PyAny>,
    TAU: &Bound<'_, PyAny>,
    QDD: Option<&Bound<'_, PyAny>>,
    T: Option<&Bound<'_, PyAny>>,
) -> PyResult<Rows> {
    let q = convert::array(Q, "Q")?;
    let qd = convert::array(QD, "QD")?;
    let tau = convert::array(TAU, "TAU")?;
    let qdd = QDD.map(|a| convert::array(a, "QDD")).transpose()?;
    let t = T.map(|a| convert::array(a, "T")).transpose()?;
    let rows = match q.shape.as_slice() {
        [r, m] if *m == n => *r,
        s => return Err(value_error(format!("Q: expected shape (N, {n}), got {s:?}"))),
    };
    for (name, a) in [("QD", Some(&qd)), ("TAU", Some(&tau)), ("QDD", qdd.as_ref())] {
        if let Some(a) = a {
            if a.shape != q.shape {
                return Err(value_error(format!(
                    "{name}: expected shape {:?} like Q, got {:?}",
                    q.shape, a.shape
                )));
            }
        }
    }
    if let Some(a) = &t {
        if a.shape != [rows] {
            return Err(value_error(format!("T: expected shape ({rows},), got {:?}", a.shape)));
        }
    }
    Ok(Rows { q, qd, tau, qdd, t, rows })
}

/// Per-sample copies of the posterior, evidence and latest estimate for `process`.
struct Extras {
    n: usize,
    posterior: Vec<f64>,
    evidence: Vec<f64>,
    fit_link: Vec<i32>,
    fit_s: Vec<f64>,
    fit_point: Vec<f64>,
    fit_point_link: Vec<f64>,
    fit_f: Vec<f64>,
    fit_cost: Vec<f64>,
}

impl Extras {
    fn new(rows: usize, n: usize) -> Self {
        Self {
            n,
            posterior: vec![0.0; rows * n],
            evidence: vec![f64::NAN; rows * n],
            fit_link: vec![-1; rows],
            fit_s: vec![f64::NAN; rows],
            fit_point: vec![f64::NAN; rows * 3],
            fit_point_link: vec![f64::NAN; rows * 3],
            fit_f: vec![f64::NAN; rows * 3],
            fit_cost: vec![f64::NAN; rows],
        }
    }

    fn record(&mut self, r: usize, est: &ContactEstimator) {
        let n = self.n;
        self.posterior[r * n..(r + 1) * n].copy_from_slice(est.posterior());
        if let Some(e) = est.estimate() {
            self.evidence[r * n..(r + 1) * n].copy_from_slice(est.evidence());
            self.fit_link[r] = e.link as i32;
            self.fit_s[r] = e.s;
            self.fit_point[r * 3..r * 3 + 3].copy_from_slice(e.point.as_slice());
            self.fit_point_link[r * 3..r * 3 + 3].copy_from_slice(e.point_link.as_slice());
            self.fit_f[r * 3..r * 3 + 3].copy_from_slice(e.force.as_slice());
            self.fit_cost[r] = e.cost;
        }
    }
}

#[pymethods]
impl PyContactEstimator {
    #[new]
    #[pyo3(signature = (robot, config=None))]
    fn new(robot: PyRef<'_, PyRobot>, config: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let cfg = config::parse(config, robot.model.dof())?;
        let inner = ContactEstimator::new(robot.model.clone(), cfg).map_err(err)?;
        Ok(Self { inner })
    }

    /// The effective configuration, defaults filled in.
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        config::to_dict(py, self.inner.config(), &self.inner.model().friction)
    }

    /// Forgets filter, observer, detector and bias state (start of a new recording).
    fn reset(&mut self) {
        self.inner.reset();
    }

    /// The free-motion bias estimate subtracted from tau_ext (zeros unless `bias_time` > 0).
    #[getter]
    fn bias<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        convert::vec1(py, self.inner.bias())
    }

    /// Accumulated surface evidence per link in the current contact (noise units).
    #[getter]
    fn evidence<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        convert::vec1(py, self.inner.evidence())
    }

    /// One sample. `dt`: seconds since the previous sample, or `t`: its timestamp (s); neither
    /// means the nominal period. A period above `max_gap` restarts the estimator (`gap`).
    #[pyo3(signature = (q, qd, tau_meas, qdd=None, *, dt=None, t=None))]
    fn step(
        &mut self,
        q: &Bound<'_, PyAny>,
        qd: &Bound<'_, PyAny>,
        tau_meas: &Bound<'_, PyAny>,
        qdd: Option<&Bound<'_, PyAny>>,
        dt: Option<f64>,
        t: Option<f64>,
    ) -> PyResult<PyStepResult> {
        let time = sample_time(dt, t)?;
        let inner = &mut self.inner;
        let out = with_slice(q, "q", |q, _| {
            with_slice(qd, "qd", |qd, _| {
                with_slice(tau_meas, "tau_meas", |tau, _| match qdd {
                    None => inner.step_at(q, qd, tau, None, time).map_err(err),
                    Some(a) => {
                        with_slice(a, "qdd", |a, _| inner.step_at(q, qd, tau, Some(a), time).map_err(err))
                    }
                })
            })
        })?;
        Ok(PyStepResult::new(&self.inner, &out, None))
    }

    /// A block of samples (N, n), e.g. one 20-sample semantic step, in one call. Identical to
    /// N `step` calls; returns the last sample's StepResult with `fit_new` and `gap` true when
    /// any sample of the block had them, and `samples`, `contact_samples`, `onset`, `release`,
    /// `eta_bar_max` over the block. `T`: (N,) timestamps (s).
    #[pyo3(signature = (Q, QD, TAU, QDD=None, T=None))]
    #[allow(non_snake_case)]
    fn step_block(
        &mut self,
        Q: &Bound<'_, PyAny>,
        QD: &Bound<'_, PyAny>,
        TAU: &Bound<'_, PyAny>,
        QDD: Option<&Bound<'_, PyAny>>,
        T: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyStepResult> {
        let n = self.inner.model().dof();
        let inner = &mut self.inner;
        // Borrow contiguous float64 arrays directly: no copy on the daemon's hot path.
        let b = with_slice(Q, "Q", |q, qs| {
            with_slice(QD, "QD", |qd, qds| {
                with_slice(TAU, "TAU", |tau, ts| {
                    if qs.len() != 2 || qs[1] != n {
                        return Err(value_error(format!("Q: expected shape (N, {n}), got {qs:?}")));
                    }
                    if qds != qs || ts != qs {
                        return Err(value_error(format!(
                            "Q, QD, TAU must have the same shape, got {qs:?}, {qds:?}, {ts:?}"
                        )));
                    }
                    let mut run = |qdd: Option<&[f64]>, t: Option<&[f64]>| {
                        inner.step_block(q, qd, tau, qdd, t).map_err(err)
                    };
                    match (QDD, T) {
                        (None, None) => run(None, None),
                        (Some(a), None) => with_slice(a, "QDD", |a, s| {
                            if s != qs {
                                return Err(value_error(format!(
                                    "QDD: expected shape {qs:?} like Q, got {s:?}"
                                )));
                            }
                            run(Some(a), None)
                        }),
                        (None, Some(t)) => with_slice(t, "T", |t, s| {
                            if s != [qs[0]] {
                                return Err(value_error(format!(
                                    "T: expected shape ({},), got {s:?}",
                                    qs[0]
                                )));
                            }
                            run(None, Some(t))
                        }),
                        (Some(a), Some(t)) => with_slice(a, "QDD", |a, s| {
                            if s != qs {
                                return Err(value_error(format!(
                                    "QDD: expected shape {qs:?} like Q, got {s:?}"
                                )));
                            }
                            with_slice(t, "T", |t, s2| {
                                if s2 != [qs[0]] {
                                    return Err(value_error(format!(
                                        "T: expected shape ({},), got {s2:?}",
                                        qs[0]
                                    )));
                                }
                                run(Some(a), Some(t))
                            })
                        }),
                    }
                })
            })
        })?;
        Ok(PyStepResult::new(&self.inner, &b.last, Some(&b)))
    }

    /// A whole recording (N, n) at once; identical to calling `step` N times, and continues
    /// from the current state. Returns a dict of arrays. `T`: (N,) timestamps (s).
    #[pyo3(signature = (Q, QD, TAU, QDD=None, T=None))]
    #[allow(non_snake_case)]
    fn process<'py>(
        &mut self,
        py: Python<'py>,
        Q: &Bound<'_, PyAny>,
        QD: &Bound<'_, PyAny>,
        TAU: &Bound<'_, PyAny>,
        QDD: Option<&Bound<'_, PyAny>>,
        T: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let n = self.inner.model().dof();
        let r = rows_of(n, Q, QD, TAU, QDD, T)?;
        let rows = r.rows;
        let inner = &mut self.inner;
        let (tau_ext, x, outs) = py
            .detach(|| {
                let mut tau_ext = vec![0.0; rows * n];
                let mut x = Extras::new(rows, n);
                let mut outs = vec![StepOutput::EMPTY; rows];
                inner
                    .process_timed(
                        &r.q.data,
                        &r.qd.data,
                        &r.tau.data,
                        r.qdd.as_ref().map(|a| a.data.as_slice()),
                        r.t.as_ref().map(|a| a.data.as_slice()),
                        &mut tau_ext,
                        &mut outs,
                        |row, est| x.record(row, est),
                    )
                    .map(|_| (tau_ext, x, outs))
            })
            .map_err(err)?;
        let d = PyDict::new(py);
        d.set_item("tau_ext", convert::mat(py, tau_ext, rows, n)?)?;
        d.set_item("posterior", convert::mat(py, x.posterior, rows, n)?)?;
        d.set_item("evidence", convert::mat(py, x.evidence, rows, n)?)?;
        d.set_item("fit_link", PyArray1::from_vec(py, x.fit_link))?;
        d.set_item("fit_s", PyArray1::from_vec(py, x.fit_s))?;
        d.set_item("fit_point", convert::mat(py, x.fit_point, rows, 3)?)?;
        d.set_item("fit_point_link", convert::mat(py, x.fit_point_link, rows, 3)?)?;
        d.set_item("fit_f", convert::mat(py, x.fit_f, rows, 3)?)?;
        d.set_item("fit_cost", PyArray1::from_vec(py, x.fit_cost))?;
        d.set_item("eta", PyArray1::from_iter(py, outs.iter().map(|o| o.eta)))?;
        d.set_item("eta_bar", PyArray1::from_iter(py, outs.iter().map(|o| o.eta_bar)))?;
        d.set_item("contact", PyArray1::from_iter(py, outs.iter().map(|o| o.contact)))?;
        d.set_item("link", PyArray1::from_iter(py, outs.iter().map(|o| o.link)))?;
        d.set_item("link_rule", PyArray1::from_iter(py, outs.iter().map(|o| o.link_rule)))?;
        d.set_item("link_fit", PyArray1::from_iter(py, outs.iter().map(|o| o.link_fit)))?;
        d.set_item("link_post", PyArray1::from_iter(py, outs.iter().map(|o| o.link_post)))?;
        d.set_item("gap", PyArray1::from_iter(py, outs.iter().map(|o| o.gap)))?;
        d.set_item("fit_new", PyArray1::from_iter(py, outs.iter().map(|o| o.fit_new)))?;
        d.set_item("settled", PyArray1::from_iter(py, outs.iter().map(|o| o.settled)))?;
        d.set_item("dt", PyArray1::from_iter(py, outs.iter().map(|o| o.dt)))?;
        d.set_item("rise", PyArray1::from_iter(py, outs.iter().map(|o| o.rise)))?;
        Ok(d)
    }

    /// The paper's Eq. 6-7 fit (unweighted least squares on the centreline) on the chosen link
    /// over the current contact's last window, as `fit_contact` returns it, plus "costs" (the
    /// fit rule's per-candidate costs; W_tau-weighted when `isolation_weighted`) and
    /// "weighted": False. None outside a contact.
    fn last_fit<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        match self.inner.last_fit() {
            None => Ok(None),
            Some(f) => {
                let d = crate::fit::fit_dict(py, &f)?;
                d.set_item("costs", self.inner.last_costs().to_vec())?;
                d.set_item("weighted", false)?;
                d.set_item("costs_weighted", self.inner.config().isolation_weighted)?;
                Ok(Some(d))
            }
        }
    }

    /// The current contact's latest estimate (the `fit` of the last StepResult), or None.
    fn estimate<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let k = self.inner.samples();
        self.inner.estimate().map(|e| estimate_dict(py, e, e.sample == k)).transpose()
    }
}
