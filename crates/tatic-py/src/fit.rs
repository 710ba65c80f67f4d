//! `tatic_core.fit_contact` and `tatic_core.isolate_contact` (paper Eq. 6-7).

use pyo3::prelude::*;
use pyo3::types::PyDict;
use tatic_core::fit::{self, ContactFit, FitOptions, FitWorkspace, IsolationCriterion};

use crate::convert::{self, err, value_error};
use crate::robot::{LinkRef, PyRobot};

pub fn fit_dict<'py>(py: Python<'py>, f: &ContactFit) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("link", f.link)?;
    d.set_item("s", f.s)?;
    d.set_item("f", convert::vec1(py, f.f.as_slice()))?;
    d.set_item("cost", f.cost)?;
    d.set_item("point", convert::vec1(py, f.point.as_slice()))?;
    Ok(d)
}

fn window(
    robot: &PyRobot,
    q: &Bound<'_, PyAny>,
    tau: &Bound<'_, PyAny>,
) -> PyResult<(convert::Array, convert::Array)> {
    let n = robot.model.dof();
    let q = convert::array(q, "Q")?;
    let t = convert::array(tau, "TAU_EXT")?;
    match q.shape.as_slice() {
        [r, m] if *m == n && *r > 0 => {}
        [0, _] => return Err(value_error("empty window: Q has no rows")),
        s => return Err(value_error(format!("Q: expected shape (N, {n}), got {s:?}"))),
    }
    if t.shape != q.shape {
        return Err(value_error(format!("TAU_EXT: expected shape {:?} like Q, got {:?}", q.shape, t.shape)));
    }
    Ok((q, t))
}

fn options(f_max: f64, reg: f64, grid: usize, weights: Option<Vec<f64>>) -> PyResult<FitOptions> {
    let opts = FitOptions { f_max, reg, grid, weights, ..FitOptions::default() };
    opts.validate().map_err(err)?;
    Ok(opts)
}

/// Fits the contact position s in [0, 1] on `link` and the force f (||f|| <= f_max) to a
/// window of external-torque estimates. `weights`: per-joint row weights (None: unweighted).
/// Returns {"link", "s", "f", "cost", "point"}.
#[pyfunction]
#[pyo3(signature = (robot, link, Q, TAU_EXT, f_max=150.0, reg=1e-6, grid=21, weights=None))]
#[allow(non_snake_case, clippy::too_many_arguments)]
pub fn fit_contact<'py>(
    py: Python<'py>,
    robot: PyRef<'_, PyRobot>,
    link: LinkRef,
    Q: &Bound<'_, PyAny>,
    TAU_EXT: &Bound<'_, PyAny>,
    f_max: f64,
    reg: f64,
    grid: usize,
    weights: Option<Vec<f64>>,
) -> PyResult<Bound<'py, PyDict>> {
    let body = robot.body(&link)?;
    let (q, t) = window(&robot, Q, TAU_EXT)?;
    let opts = options(f_max, reg, grid, weights)?;
    let model = &robot.model;
    let f = py
        .detach(|| {
            let mut data = tatic_core::Data::new(model);
            let mut ws = FitWorkspace::new(model);
            fit::fit_contact_rows(model, &mut data, &mut ws, body, &q.data, &t.data, &opts)
        })
        .map_err(err)?;
    fit_dict(py, &f)
}

/// Fit-based link isolation: fits each link from `start` outward, keeps the lowest cost (a
/// more distal link must lower it by the relative `margin` and by `min_gain`). Adds "costs"
/// per link (NaN: not tried) to the `fit_contact` result.
#[pyfunction]
#[pyo3(signature = (robot, Q, TAU_EXT, start=LinkRef::Index(0), f_max=150.0, reg=1e-6, grid=21, margin=0.1, min_gain=0.0, weights=None))]
#[allow(non_snake_case, clippy::too_many_arguments)]
pub fn isolate_contact<'py>(
    py: Python<'py>,
    robot: PyRef<'_, PyRobot>,
    Q: &Bound<'_, PyAny>,
    TAU_EXT: &Bound<'_, PyAny>,
    start: LinkRef,
    f_max: f64,
    reg: f64,
    grid: usize,
    margin: f64,
    min_gain: f64,
    weights: Option<Vec<f64>>,
) -> PyResult<Bound<'py, PyDict>> {
    let body = robot.body(&start)?;
    let (q, t) = window(&robot, Q, TAU_EXT)?;
    let opts = options(f_max, reg, grid, weights)?;
    let criterion = IsolationCriterion { margin, min_gain };
    criterion.validate().map_err(err)?;
    let model = &robot.model;
    let n = model.dof();
    let (f, costs) = py
        .detach(|| {
            let mut data = tatic_core::Data::new(model);
            let mut ws = FitWorkspace::new(model);
            let mut costs = vec![f64::NAN; n];
            fit::isolate_contact_rows(
                model, &mut data, &mut ws, body, &q.data, &t.data, &opts, &criterion, &mut costs,
            )
            .map(|f| (f, costs))
        })
        .map_err(err)?;
    let d = fit_dict(py, &f)?;
    d.set_item("costs", costs)?;
    Ok(d)
}
