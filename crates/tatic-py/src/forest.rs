//! `tatic_core.Forest`: the trees intent engine's evaluator (tatic_core::forest) for Python.

use numpy::{PyArray2, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::Arc;

use tatic_core::forest::{Forest, ForestArrays, TreesStream};

use crate::convert::{err, into_out, mat, value_error, with_slice};

#[pyclass(module = "tatic_core", name = "Forest", frozen)]
pub struct PyForest {
    inner: Arc<Forest>,
}

#[pyclass(module = "tatic_core", name = "TreesStream")]
pub struct PyTreesStream {
    inner: TreesStream,
}

fn get<'py>(w: &Bound<'py, PyDict>, name: &str) -> PyResult<Bound<'py, PyAny>> {
    w.get_item(name)?.ok_or_else(|| value_error(format!("trees weights lack '{name}'")))
}

/// A 1-D array of `dtype` (numpy converts it when it is not one already).
fn column<'py, T: numpy::Element + Copy>(
    w: &Bound<'py, PyDict>,
    name: &str,
    dtype: &str,
) -> PyResult<Vec<T>> {
    let v = get(w, name)?;
    let np = v.py().import("numpy")?;
    let bad = || value_error(format!("weights['{name}']: expected a 1-D array of {dtype}"));
    let a = np.call_method1("ascontiguousarray", (&v, dtype)).map_err(|_| bad())?;
    let a: PyReadonlyArray1<'py, T> = a.extract().map_err(|_| bad())?;
    Ok(a.as_slice().map_err(|_| bad())?.to_vec())
}

#[pymethods]
impl PyForest {
    /// `weights`: the trees safetensors' tensors by name (`nodes.*`, `trees.offset`,
    /// `trees.output`, `baseline`: tatic.intent.trees); `n_features`: the row length.
    #[new]
    fn new(weights: &Bound<'_, PyDict>, n_features: i64) -> PyResult<Self> {
        let n_features = usize::try_from(n_features)
            .map_err(|_| value_error(format!("n_features must be >= 0, got {n_features}")))?;
        let feature = column::<i64>(weights, "nodes.feature", "int64")?;
        let threshold = column::<f64>(weights, "nodes.threshold", "float64")?;
        let left = column::<i64>(weights, "nodes.left", "int64")?;
        let right = column::<i64>(weights, "nodes.right", "int64")?;
        let value = column::<f64>(weights, "nodes.value", "float64")?;
        let missing_left = column::<bool>(weights, "nodes.missing_left", "bool")?;
        let is_leaf = column::<bool>(weights, "nodes.is_leaf", "bool")?;
        let offset = column::<i64>(weights, "trees.offset", "int64")?;
        let output = column::<i64>(weights, "trees.output", "int64")?;
        let baseline = column::<f64>(weights, "baseline", "float64")?;
        let arrays = ForestArrays {
            feature: &feature,
            threshold: &threshold,
            left: &left,
            right: &right,
            value: &value,
            missing_left: &missing_left,
            is_leaf: &is_leaf,
            offset: &offset,
            output: &output,
            baseline: &baseline,
        };
        Ok(Self { inner: Arc::new(Forest::new(&arrays, n_features).map_err(err)?) })
    }

    /// Raw scores (n_out,) of one row x (n_features,). With `out` (a writable contiguous
    /// float64 (n_out,) array) they are written there and `out` returned: no allocation.
    #[pyo3(signature = (x, out=None))]
    fn raw_one<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        out: Option<Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let f = &self.inner;
        into_out(py, out, f.n_out(), "float64", |buf| {
            with_slice(x, "x", |xs, _| f.raw_into(xs, buf).map_err(err))
        })
    }

    /// Raw scores (n, n_out) of the rows of X (n, n_features).
    fn raw<'py>(&self, py: Python<'py>, x: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let f = &self.inner;
        let (nf, no) = (f.n_features(), f.n_out());
        let (rows, out) = with_slice(x, "X", |xs, shape| {
            let rows = match shape {
                [r, c] if *c == nf => *r,
                s => return Err(value_error(format!("X: expected shape (n, {nf}), got {s:?}"))),
            };
            let mut out = vec![0.0; rows * no];
            for r in 0..rows {
                f.raw_into(&xs[r * nf..(r + 1) * nf], &mut out[r * no..(r + 1) * no]).map_err(err)?;
            }
            Ok((rows, out))
        })?;
        mat(py, out, rows, no)
    }

    /// A streaming state over this forest for `dim` features per step (the forest reads
    /// their running summary, 5 dim + 1 values): `tatic.intent.trees.TreesStream`'s step.
    fn stream(&self, dim: i64) -> PyResult<PyTreesStream> {
        let d = usize::try_from(dim).map_err(|_| value_error(format!("dim must be >= 1, got {dim}")))?;
        Ok(PyTreesStream { inner: TreesStream::new(Arc::clone(&self.inner), d).map_err(err)? })
    }

    #[getter]
    fn n_trees(&self) -> usize {
        self.inner.n_trees()
    }

    #[getter]
    fn n_nodes(&self) -> usize {
        self.inner.n_nodes()
    }

    #[getter]
    fn n_features(&self) -> usize {
        self.inner.n_features()
    }

    #[getter]
    fn n_out(&self) -> usize {
        self.inner.n_out()
    }

    /// Splits on the longest root-to-leaf path.
    #[getter]
    fn depth(&self) -> usize {
        self.inner.depth()
    }

    fn __repr__(&self) -> String {
        let f = &self.inner;
        format!(
            "Forest(trees={}, nodes={}, n_features={}, n_out={}, depth={})",
            f.n_trees(),
            f.n_nodes(),
            f.n_features(),
            f.n_out(),
            f.depth()
        )
    }
}

#[pymethods]
impl PyTreesStream {
    /// One semantic step: the running summary takes x (dim,), and the forest's raw scores
    /// (n_out,) of the summary so far come back (written to `out`, a writable contiguous
    /// float64 (n_out,) array, and `out` returned, when given).
    #[pyo3(signature = (x, out=None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        out: Option<Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let inner = &mut self.inner;
        let no = inner.forest().n_out();
        into_out(py, out, no, "float64", |buf| with_slice(x, "x", |xs, _| inner.step(xs, buf).map_err(err)))
    }

    /// Back to no steps (call it at every contact onset).
    fn reset(&mut self) {
        self.inner.reset();
    }

    /// Steps since construction or the last reset.
    #[getter]
    fn steps(&self) -> u64 {
        self.inner.steps()
    }

    /// Features per step.
    #[getter]
    fn dim(&self) -> usize {
        self.inner.dim()
    }

    fn __repr__(&self) -> String {
        format!(
            "TreesStream(dim={}, trees={}, steps={})",
            self.inner.dim(),
            self.inner.forest().n_trees(),
            self.inner.steps()
        )
    }
}
