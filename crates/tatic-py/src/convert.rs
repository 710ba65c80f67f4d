//! numpy <-> Rust conversion and error mapping; nothing here knows any robotics.

use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArrayDyn, PyReadwriteArray1, PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

pub fn err(e: tatic_core::Error) -> PyErr {
    PyValueError::new_err(e.to_string())
}

pub fn value_error(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}

/// A float64 array as a contiguous buffer plus its shape. Fast path for contiguous float64
/// numpy arrays; anything else array-like goes through `numpy.asarray`.
pub struct Array {
    pub data: Vec<f64>,
    pub shape: Vec<usize>,
}

pub fn array(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Array> {
    if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'_, f64>>() {
        let shape = a.shape().to_vec();
        let data = match a.as_slice() {
            Ok(s) => s.to_vec(),
            Err(_) => a.as_array().iter().copied().collect(),
        };
        return Ok(Array { data, shape });
    }
    let np = obj.py().import("numpy")?;
    let conv = np
        .call_method1("asarray", (obj, "float64"))
        .map_err(|_| value_error(format!("{name}: expected an array of numbers")))?;
    let a: PyReadonlyArrayDyn<'_, f64> =
        conv.extract().map_err(|_| value_error(format!("{name}: expected an array of numbers")))?;
    let shape = a.shape().to_vec();
    let data = a.as_array().iter().copied().collect();
    Ok(Array { data, shape })
}

/// Calls `f` with a borrowed contiguous slice, avoiding the copy in the common case.
pub fn with_slice<R>(
    obj: &Bound<'_, PyAny>,
    name: &str,
    f: impl FnOnce(&[f64], &[usize]) -> PyResult<R>,
) -> PyResult<R> {
    if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'_, f64>>() {
        if let Ok(s) = a.as_slice() {
            return f(s, a.shape());
        }
    }
    let a = array(obj, name)?;
    f(&a.data, &a.shape)
}

pub fn vector(obj: &Bound<'_, PyAny>, name: &str, n: usize) -> PyResult<Vec<f64>> {
    let a = array(obj, name)?;
    if a.shape != [n] {
        return Err(value_error(format!("{name}: expected shape ({n},), got {:?}", a.shape)));
    }
    check_finite(name, &a.data)?;
    Ok(a.data)
}

pub fn check_finite(name: &str, xs: &[f64]) -> PyResult<()> {
    tatic_core::error::check_finite(name, xs).map_err(err)
}

/// Whether an input of shape `shape` is one sample (n,) or a batch (N, n); returns N.
pub fn batch_rows(name: &str, shape: &[usize], n: usize) -> PyResult<Option<usize>> {
    match shape {
        [m] if *m == n => Ok(None),
        [rows, m] if *m == n => Ok(Some(*rows)),
        _ => Err(value_error(format!("{name}: expected shape ({n},) or (N, {n}), got {shape:?}"))),
    }
}

pub fn vec1<'py>(py: Python<'py>, xs: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, xs)
}

pub fn mat<'py>(
    py: Python<'py>,
    data: Vec<f64>,
    rows: usize,
    cols: usize,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    PyArray1::from_vec(py, data).reshape([rows, cols])
}

pub fn tensor3<'py>(
    py: Python<'py>,
    data: Vec<f64>,
    a: usize,
    b: usize,
    c: usize,
) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyArray1::from_vec(py, data).reshape([a, b, c])?.into_any())
}

/// A result of `n` numbers that `fill` writes: into `out` (a writable contiguous 1-D array of
/// `T`, `dtype` by name, of length n), which is then returned, so a caller that passes one
/// steps without allocating; or into a new array.
pub fn into_out<'py, T: numpy::Element + Copy + Default>(
    py: Python<'py>,
    out: Option<Bound<'py, PyAny>>,
    n: usize,
    dtype: &str,
    fill: impl FnOnce(&mut [T]) -> PyResult<()>,
) -> PyResult<Bound<'py, PyAny>> {
    let Some(o) = out else {
        let mut buf = vec![T::default(); n];
        fill(&mut buf)?;
        return Ok(PyArray1::from_vec(py, buf).into_any());
    };
    {
        let bad =
            || value_error(format!("out: expected a writable contiguous {dtype} array of shape ({n},)"));
        let mut rw = o.extract::<PyReadwriteArray1<'py, T>>().map_err(|_| bad())?;
        let buf = rw.as_slice_mut().map_err(|_| bad())?;
        if buf.len() != n {
            return Err(bad());
        }
        fill(buf)?;
    }
    Ok(o)
}
