//! Python bindings of tatic-core. Conversion and error mapping only: every algorithm lives in
//! the `tatic-core` crate.

use pyo3::prelude::*;

mod config;
mod convert;
mod estimator;
mod fit;
mod forest;
mod robot;
mod signal;
mod tcn;

#[pymodule]
fn tatic_core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<robot::PyRobot>()?;
    m.add_class::<estimator::PyContactEstimator>()?;
    m.add_class::<estimator::PyStepResult>()?;
    m.add_class::<tcn::PyTcnStream>()?;
    m.add_class::<forest::PyForest>()?;
    m.add_class::<forest::PyTreesStream>()?;
    m.add_function(wrap_pyfunction!(fit::fit_contact, m)?)?;
    m.add_function(wrap_pyfunction!(fit::isolate_contact, m)?)?;
    m.add_function(wrap_pyfunction!(signal::lowpass_first_order, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("CONFIG_KEYS", config::KEYS.to_vec())?;
    Ok(())
}
