//! `tatic_core.lowpass_first_order` (tatic_core::signal).

use numpy::{PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::convert::{err, value_error};

/// First-order low-pass along the rows of X (N, n) float64: per column y <- y + alpha (x_k -
/// y) for every row k from y = x_0. The same bits as that recurrence in numpy.
#[pyfunction]
#[allow(non_snake_case)]
pub fn lowpass_first_order<'py>(
    py: Python<'py>,
    X: PyReadonlyArray2<'py, f64>,
    alpha: f64,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let shape = X.shape().to_vec();
    let (rows, cols) = (shape[0], shape[1]);
    let data: Vec<f64> = match X.as_slice() {
        Ok(s) => s.to_vec(),
        Err(_) => X.as_array().iter().copied().collect(),
    };
    if cols == 0 {
        return Err(value_error("X: expected shape (N, n) with n >= 1"));
    }
    let mut out = vec![0.0; data.len()];
    tatic_core::signal::lowpass_first_order(&data, cols, alpha, &mut out).map_err(err)?;
    numpy::PyArray1::from_vec(py, out).reshape([rows, cols])
}
