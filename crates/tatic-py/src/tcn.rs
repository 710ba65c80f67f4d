//! `tatic_core.TcnStream`: the intent TCN's streaming step (tatic_core::tcn) for Python.

use std::collections::BTreeMap;
use std::sync::Arc;

use numpy::{PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use tatic_core::tcn::{TcnStream, TcnWeights, Tensor, OUT_LEN};

use crate::convert::{self, err, into_out, value_error, with_slice};

#[pyclass(module = "tatic_core", name = "TcnStream")]
pub struct PyTcnStream {
    inner: TcnStream,
}

/// A weight as a contiguous float32 array: borrowed as is when it already is one (what the
/// safetensors loader gives), converted by numpy otherwise.
fn tensor<'py>(name: &str, v: &Bound<'py, PyAny>) -> PyResult<PyReadonlyArrayDyn<'py, f32>> {
    let bad = || value_error(format!("weights['{name}']: expected an array of float32 numbers"));
    if let Ok(a) = v.extract::<PyReadonlyArrayDyn<'py, f32>>() {
        if a.is_contiguous() {
            return Ok(a);
        }
    }
    let np = v.py().import("numpy")?;
    let a = np.call_method1("ascontiguousarray", (v, "float32")).map_err(|_| bad())?;
    a.extract::<PyReadonlyArrayDyn<'py, f32>>().map_err(|_| bad())
}

fn positive(what: &str, v: i64) -> PyResult<usize> {
    usize::try_from(v)
        .ok()
        .filter(|&u| u >= 1)
        .ok_or_else(|| value_error(format!("{what} must be >= 1, got {v}")))
}

fn vector_1d(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<f64>> {
    let a = convert::array(obj, name)?;
    match a.shape.as_slice() {
        [_] => Ok(a.data),
        s => Err(value_error(format!("{name}: expected a 1-D array, got shape {s:?}"))),
    }
}

#[pymethods]
impl PyTcnStream {
    /// `weights`: the BN-folded tensors of `net.export_inference` by name; `kernel`: the conv
    /// kernel size; `dilations`: one per block. With `mean` and `std` (D,), `step` takes raw
    /// features and standardises them as `(x - mean) * (1 / std)` in float64 first. With
    /// `half`, the convolution weights are rounded to float16 (nearest even, as numpy's
    /// `astype(float16)`) and, on a CPU with F16C, kept as halves: half the bytes per step,
    /// the same outputs as float32 weights of those rounded values.
    #[new]
    #[pyo3(signature = (weights, kernel, dilations, mean=None, std=None, half=false))]
    fn new(
        weights: &Bound<'_, PyDict>,
        kernel: i64,
        dilations: Vec<i64>,
        mean: Option<&Bound<'_, PyAny>>,
        std: Option<&Bound<'_, PyAny>>,
        half: bool,
    ) -> PyResult<Self> {
        let kernel = positive("kernel", kernel)?;
        let dilations =
            dilations.into_iter().map(|d| positive("dilations", d)).collect::<PyResult<Vec<_>>>()?;
        let mut arrays = Vec::with_capacity(weights.len());
        for (k, v) in weights.iter() {
            let name: String =
                k.extract().map_err(|_| value_error("weights: keys must be tensor names (str)"))?;
            let a = tensor(&name, &v)?;
            arrays.push((name, a));
        }
        let mut map = BTreeMap::new();
        for (name, a) in &arrays {
            let data = a.as_slice().map_err(|_| value_error(format!("weights['{name}']: not contiguous")))?;
            map.insert(name.clone(), Tensor { data, shape: a.shape() });
        }
        let mut w = TcnWeights::new(&map, kernel, &dilations).map_err(err)?;
        match (mean, std) {
            (None, None) => {}
            (Some(m), Some(s)) => {
                let (m, s) = (vector_1d(m, "mean")?, vector_1d(s, "std")?);
                w = w.with_standardization(&m, &s).map_err(err)?;
            }
            _ => return Err(value_error("give both mean and std, or neither")),
        }
        if half {
            w = w.with_half_convs().map_err(err)?;
        }
        Ok(Self { inner: TcnStream::new(Arc::new(w)) })
    }

    /// One semantic step: x (D,) -> float32 (13,): op logits [0:5], target logits [5:7],
    /// unit direction [7:10], magnitude [10], speed scale [11], safety margin [12]. With `out`
    /// (a writable contiguous float32 (13,) array) the result is written there and `out`
    /// returned, so a caller can step without any allocation.
    #[pyo3(signature = (x, out=None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        out: Option<Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        // The GIL is kept: the step takes tens of microseconds, and giving the GIL up could
        // wait a whole switch interval (5 ms) to get it back from a busy thread.
        let dim = self.inner.weights().dim();
        let inner = &mut self.inner;
        into_out(py, out, OUT_LEN, "float32", |buf| {
            with_slice(x, "x", |xs, shape| {
                check_x(shape, dim)?;
                inner.step_f64(xs, buf).map_err(err)
            })
        })
    }

    /// Back to the state before the first step (call it at every contact onset).
    fn reset(&mut self) {
        self.inner.reset();
    }

    /// Steps since construction or the last reset.
    #[getter]
    fn steps(&self) -> u64 {
        self.inner.steps()
    }

    /// Input features D.
    #[getter]
    fn dim(&self) -> usize {
        self.inner.weights().dim()
    }

    /// Steps of input one output depends on: 1 + 2 (k - 1) sum(dilations).
    #[getter]
    fn receptive_field(&self) -> usize {
        self.inner.weights().receptive_field()
    }

    /// Whether the convolution weights are rounded to float16.
    #[getter]
    fn half(&self) -> bool {
        self.inner.weights().half_convs()
    }

    /// Bytes of weight matrices one step reads.
    #[getter]
    fn weight_bytes(&self) -> usize {
        self.inner.weights().weight_bytes()
    }

    fn __repr__(&self) -> String {
        let w = self.inner.weights();
        format!(
            "TcnStream(dim={}, channels={}, kernel={}, dilations={:?}, standardize={}, half={}, \
             steps={})",
            w.dim(),
            w.channels(),
            w.kernel(),
            w.dilations(),
            w.has_standardization(),
            w.half_convs(),
            self.inner.steps()
        )
    }
}

fn check_x(shape: &[usize], dim: usize) -> PyResult<()> {
    if shape == [dim] {
        Ok(())
    } else {
        Err(value_error(format!("x: expected shape ({dim},), got {shape:?}")))
    }
}
