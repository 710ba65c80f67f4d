//! `tatic_core.ContactEstimator` and its per-sample result.

use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use tatic_core::estimator::{ContactEstimator, StepOutput};

use crate::config;
use crate::convert::{self, err, value_error, with_slice};
use crate::robot::PyRobot;

#[pyclass(module = "tatic_core", name = "StepResult", frozen)]
pub struct PyStepResult {
    tau_ext: Vec<f64>,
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
}

#[pymethods]
impl PyStepResult {
    #[getter]
    fn tau_ext<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        convert::vec1(py, &self.tau_ext)
    }

    fn __repr__(&self) -> String {
        format!(
            "StepResult(contact={}, link={}, eta_bar={:.4}, tau_ext={:?})",
            self.contact, self.link, self.eta_bar, self.tau_ext
        )
    }
}

#[pyclass(module = "tatic_core", name = "ContactEstimator")]
pub struct PyContactEstimator {
    inner: ContactEstimator,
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

    /// Forgets filter, observer and detector state (start of a new recording).
    fn reset(&mut self) {
        self.inner.reset();
    }

    /// One 1 kHz sample.
    #[pyo3(signature = (q, qd, tau_meas, qdd=None))]
    fn step(
        &mut self,
        q: &Bound<'_, PyAny>,
        qd: &Bound<'_, PyAny>,
        tau_meas: &Bound<'_, PyAny>,
        qdd: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyStepResult> {
        let out = with_slice(q, "q", |q, _| {
            with_slice(qd, "qd", |qd, _| {
                with_slice(tau_meas, "tau_meas", |tau, _| match qdd {
                    None => self.inner.step(q, qd, tau, None).map_err(err),
                    Some(a) => with_slice(a, "qdd", |a, _| self.inner.step(q, qd, tau, Some(a)).map_err(err)),
                })
            })
        })?;
        Ok(PyStepResult {
            tau_ext: self.inner.tau_ext().to_vec(),
            eta: out.eta,
            eta_bar: out.eta_bar,
            contact: out.contact,
            link: out.link,
            link_rule: out.link_rule,
            link_fit: out.link_fit,
        })
    }

    /// A whole recording (N, n) at once; identical to calling `step` N times, and continues
    /// from the current state. Returns a dict of arrays.
    #[pyo3(signature = (Q, QD, TAU, QDD=None))]
    #[allow(non_snake_case)]
    fn process<'py>(
        &mut self,
        py: Python<'py>,
        Q: &Bound<'_, PyAny>,
        QD: &Bound<'_, PyAny>,
        TAU: &Bound<'_, PyAny>,
        QDD: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let n = self.inner.model().dof();
        let q = convert::array(Q, "Q")?;
        let qd = convert::array(QD, "QD")?;
        let tau = convert::array(TAU, "TAU")?;
        let qdd = QDD.map(|a| convert::array(a, "QDD")).transpose()?;
        let rows = match q.shape.as_slice() {
            [r, m] if *m == n => *r,
            s => return Err(value_error(format!("Q: expected shape (N, {n}), got {s:?}"))),
        };
        for (name, a) in [("QD", &qd), ("TAU", &tau)] {
            if a.shape != q.shape {
                return Err(value_error(format!(
                    "{name}: expected shape {:?} like Q, got {:?}",
                    q.shape, a.shape
                )));
            }
        }
        if let Some(a) = &qdd {
            if a.shape != q.shape {
                return Err(value_error(format!(
                    "QDD: expected shape {:?} like Q, got {:?}",
                    q.shape, a.shape
                )));
            }
        }
        let inner = &mut self.inner;
        let (tau_ext, outs) = py
            .detach(|| {
                let mut tau_ext = vec![0.0; rows * n];
                let mut outs = vec![
                    StepOutput {
                        eta: 0.0,
                        eta_bar: 0.0,
                        contact: false,
                        link: -1,
                        link_rule: -1,
                        link_fit: -1
                    };
                    rows
                ];
                inner
                    .process(
                        &q.data,
                        &qd.data,
                        &tau.data,
                        qdd.as_ref().map(|a| a.data.as_slice()),
                        &mut tau_ext,
                        &mut outs,
                    )
                    .map(|_| (tau_ext, outs))
            })
            .map_err(err)?;
        let d = PyDict::new(py);
        d.set_item("tau_ext", convert::mat(py, tau_ext, rows, n)?)?;
        d.set_item("eta", PyArray1::from_iter(py, outs.iter().map(|o| o.eta)))?;
        d.set_item("eta_bar", PyArray1::from_iter(py, outs.iter().map(|o| o.eta_bar)))?;
        d.set_item("contact", PyArray1::from_iter(py, outs.iter().map(|o| o.contact)))?;
        d.set_item("link", PyArray1::from_iter(py, outs.iter().map(|o| o.link)))?;
        d.set_item("link_rule", PyArray1::from_iter(py, outs.iter().map(|o| o.link_rule)))?;
        d.set_item("link_fit", PyArray1::from_iter(py, outs.iter().map(|o| o.link_fit)))?;
        Ok(d)
    }

    /// The last fit-based isolation result (dict like `fit_contact`'s, plus "costs"), or None.
    fn last_fit<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        match self.inner.last_fit() {
            None => Ok(None),
            Some(f) => {
                let d = crate::fit::fit_dict(py, &f)?;
                d.set_item("costs", self.inner.last_costs().to_vec())?;
                Ok(Some(d))
            }
        }
    }
}
