//! `tatic_core.Robot`: the model plus a pool of workspaces, with single and batched forms.
//!
//! Read-only methods take `&self` and borrow a workspace from the pool for the duration of the
//! call, so any number of Python threads may call them at once (batched calls release the
//! GIL): no "Already borrowed". Only the setters take `&mut self`.

use std::path::PathBuf;
use std::sync::Mutex;

use nalgebra::DMatrix;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use tatic_core::dynamics::{self, Data};
use tatic_core::model::{ContactSegment, Friction};
use tatic_core::spatial::Vec3;
use tatic_core::{robot_file, urdf, Model};

use crate::convert::{self, batch_rows, err, value_error, with_slice};

#[pyclass(module = "tatic_core", name = "Robot")]
pub struct PyRobot {
    pub model: Model,
    pool: Mutex<Vec<Data>>,
    pub source: Option<String>,
}

/// A link argument: a name (any URDF link) or a body index (0 .. dof-1).
pub enum LinkRef {
    Name(String),
    Index(i64),
}

impl<'a, 'py> FromPyObject<'a, 'py> for LinkRef {
    type Error = PyErr;
    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        if let Ok(s) = obj.extract::<String>() {
            return Ok(LinkRef::Name(s));
        }
        if let Ok(i) = obj.extract::<i64>() {
            return Ok(LinkRef::Index(i));
        }
        Err(value_error("link: expected a link name (str) or a link index (int)"))
    }
}

impl PyRobot {
    pub fn new(model: Model, source: Option<String>) -> Self {
        let data = Data::new(&model);
        Self { model, pool: Mutex::new(vec![data]), source }
    }

    /// A workspace for one call: from the pool, or a new one when every pooled one is in use.
    fn take(&self) -> Data {
        let mut pool = self.pool.lock().unwrap_or_else(|e| e.into_inner());
        pool.pop().unwrap_or_else(|| Data::new(&self.model))
    }

    fn give(&self, data: Data) {
        let mut pool = self.pool.lock().unwrap_or_else(|e| e.into_inner());
        // A few spares cover the threads that overlap; more would only hold memory.
        if pool.len() < 8 {
            pool.push(data);
        }
    }

    fn with_data<R>(&self, f: impl FnOnce(&Model, &mut Data) -> R) -> R {
        let mut data = self.take();
        let r = f(&self.model, &mut data);
        self.give(data);
        r
    }

    /// Body index of a link that carries a joint (one of `link_names`).
    pub fn body(&self, link: &LinkRef) -> PyResult<usize> {
        match link {
            LinkRef::Name(s) => self.model.body_index(s).map_err(err),
            LinkRef::Index(i) => self.model.check_body_index(*i).map_err(err),
        }
    }

    fn n(&self) -> usize {
        self.model.dof()
    }
}

fn three(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec3> {
    let v = convert::vector(obj, name, 3)?;
    Ok(Vec3::new(v[0], v[1], v[2]))
}

#[pymethods]
impl PyRobot {
    /// Loads a serial-chain URDF. `joints`: joint names to model, base to tip (others locked at
    /// 0); None models the arm chain. `robot_file`: tatic.robot/1 JSON with contact segments
    /// and friction; None uses `<urdf stem>.tatic.json` next to the URDF when it exists.
    #[staticmethod]
    #[pyo3(signature = (path, joints=None, robot_file=None))]
    fn from_urdf(path: PathBuf, joints: Option<Vec<String>>, robot_file: Option<PathBuf>) -> PyResult<Self> {
        let mut model = urdf::model_from_urdf_file(&path, joints.as_deref()).map_err(err)?;
        let file = robot_file.or_else(|| robot_file::sibling_of(&path));
        if let Some(f) = &file {
            robot_file::apply_file(&mut model, f).map_err(err)?;
        }
        Ok(Self::new(model, Some(path.display().to_string())))
    }

    /// Same as `from_urdf`, from the URDF text.
    #[staticmethod]
    #[pyo3(signature = (text, joints=None, robot_file_text=None))]
    fn from_urdf_string(
        text: &str,
        joints: Option<Vec<String>>,
        robot_file_text: Option<&str>,
    ) -> PyResult<Self> {
        let mut model = urdf::model_from_urdf_str(text, joints.as_deref()).map_err(err)?;
        if let Some(t) = robot_file_text {
            robot_file::apply_str(&mut model, t).map_err(err)?;
        }
        Ok(Self::new(model, None))
    }

    #[getter]
    fn name(&self) -> String {
        self.model.name.clone()
    }

    #[getter]
    fn dof(&self) -> usize {
        self.n()
    }

    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.model.joint_names()
    }

    /// link_names[j] is the child link of joint j.
    #[getter]
    fn link_names(&self) -> Vec<String> {
        self.model.link_names()
    }

    /// Every URDF link, including those merged into a body.
    #[getter]
    fn frame_names(&self) -> Vec<String> {
        self.model.frames.iter().map(|f| f.name.clone()).collect()
    }

    #[getter]
    fn gravity<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        convert::vec1(py, self.model.gravity.as_slice())
    }

    #[setter]
    fn set_gravity(&mut self, g: &Bound<'_, PyAny>) -> PyResult<()> {
        self.model.gravity = three(g, "gravity")?;
        Ok(())
    }

    /// {"viscous": [...], "coulomb": [...], "coulomb_velocity": v}
    #[getter]
    fn friction<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("viscous", self.model.friction.viscous.clone())?;
        d.set_item("coulomb", self.model.friction.coulomb.clone())?;
        d.set_item("coulomb_velocity", self.model.friction.coulomb_velocity)?;
        Ok(d)
    }

    #[pyo3(signature = (viscous, coulomb, coulomb_velocity=0.02))]
    fn set_friction(&mut self, viscous: Vec<f64>, coulomb: Vec<f64>, coulomb_velocity: f64) -> PyResult<()> {
        self.model.set_friction(Friction { viscous, coulomb, coulomb_velocity }).map_err(err)
    }

    /// tau_f = viscous * qd + coulomb * tanh(qd / coulomb_velocity), the model the estimator uses.
    fn friction_torque<'py>(
        &self,
        py: Python<'py>,
        qd: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
        let qd = convert::vector(qd, "qd", self.n())?;
        let mut out = vec![0.0; self.n()];
        self.model.friction.torque_into(&qd, &mut out);
        Ok(convert::vec1(py, &out))
    }

    /// (a, b, radius) of a link's contact segment, in link coordinates.
    fn contact_segment<'py>(
        &self,
        py: Python<'py>,
        link: LinkRef,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>, f64)> {
        let b = self.body(&link)?;
        let s = self.model.contact[b];
        Ok((
            convert::vec1(py, s.a.as_slice()).into_any(),
            convert::vec1(py, s.b.as_slice()).into_any(),
            s.radius,
        ))
    }

    fn set_contact_segment(
        &mut self,
        link: LinkRef,
        a: &Bound<'_, PyAny>,
        b: &Bound<'_, PyAny>,
        radius: f64,
    ) -> PyResult<()> {
        let body = self.body(&link)?;
        let seg = ContactSegment { a: three(a, "a")?, b: three(b, "b")?, radius };
        self.model.set_contact(body, seg).map_err(err)
    }

    /// M(q) qdd + C(q, qd) qd + g(q), without friction. (n,) or batched (N, n).
    fn rnea<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'_, PyAny>,
        qd: &Bound<'_, PyAny>,
        qdd: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let n = self.n();
        with_slice(q, "q", |q, qs| {
            with_slice(qd, "qd", |qd, qds| {
                with_slice(qdd, "qdd", |qdd, qdds| {
                    let rows = batch_rows("q", qs, n)?;
                    if qds != qs || qdds != qs {
                        return Err(value_error(format!(
                            "q, qd, qdd must have the same shape, got {qs:?}, {qds:?}, {qdds:?}"
                        )));
                    }
                    convert::check_finite("q", q)?;
                    convert::check_finite("qd", qd)?;
                    convert::check_finite("qdd", qdd)?;
                    match rows {
                        None => {
                            let mut v = vec![0.0; n];
                            self.with_data(|m, d| dynamics::rnea(m, d, q, qd, qdd, &mut v));
                            Ok(convert::vec1(py, &v).into_any())
                        }
                        Some(r) => {
                            let mut ws = self.take();
                            let (model, data) = (&self.model, &mut ws);
                            let out = py.detach(|| {
                                let mut out = vec![0.0; r * n];
                                for i in 0..r {
                                    let s = i * n..(i + 1) * n;
                                    dynamics::rnea(
                                        model,
                                        data,
                                        &q[s.clone()],
                                        &qd[s.clone()],
                                        &qdd[s.clone()],
                                        &mut out[s],
                                    );
                                }
                                out
                            });
                            self.give(ws);
                            Ok(convert::mat(py, out, r, n)?.into_any())
                        }
                    }
                })
            })
        })
    }

    /// C(q, qd) qd + g(q). (n,) or (N, n).
    fn nonlinear_effects<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'_, PyAny>,
        qd: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        self.vec_fn2(py, q, qd, dynamics::nonlinear_effects)
    }

    /// g(q). (n,) or (N, n).
    fn gravity_torque<'py>(&self, py: Python<'py>, q: &Bound<'_, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        self.vec_fn2(py, q, q, |m, d, q, _, out| dynamics::gravity_torque(m, d, q, out))
    }

    /// M(q) by the composite rigid-body algorithm. (n, n) or (N, n, n).
    fn mass_matrix<'py>(&self, py: Python<'py>, q: &Bound<'_, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        self.mat_fn(py, q, q, |m, d, q, _, out| {
            dynamics::crba(m, d, q);
            out.copy_from_slice(d.mass_matrix.as_slice()); // symmetric: layout does not matter
        })
    }

    /// The Christoffel-consistent C(q, qd) (Mdot = C + C^T). (n, n) or (N, n, n).
    fn coriolis_matrix<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'_, PyAny>,
        qd: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let n = self.n();
        let mut c = DMatrix::zeros(n, n);
        self.mat_fn(py, q, qd, move |m, d, q, qd, out| {
            dynamics::coriolis_matrix(m, d, q, qd, &mut c);
            // DMatrix is column-major, numpy wants row-major.
            for i in 0..n {
                for j in 0..n {
                    out[i * n + j] = c[(i, j)];
                }
            }
        })
    }

    /// (R (3, 3), p (3,)): the link frame in the world. Any URDF link name, or a body index.
    fn link_pose<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'_, PyAny>,
        link: LinkRef,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let qv = convert::vector(q, "q", self.n())?;
        let x = self.with_data(|model, data| -> PyResult<_> {
            dynamics::forward_kinematics(model, data, &qv);
            Ok(match &link {
                LinkRef::Name(s) => {
                    let frame = model.frame(s).map_err(err)?;
                    dynamics::frame_placement(data, frame)
                }
                LinkRef::Index(i) => data.o_m_i[model.check_body_index(*i).map_err(err)?],
            })
        })?;
        let mut r = vec![0.0; 9];
        for i in 0..3 {
            for j in 0..3 {
                r[i * 3 + j] = x.rot[(i, j)];
            }
        }
        Ok((convert::mat(py, r, 3, 3)?.into_any(), convert::vec1(py, x.pos.as_slice()).into_any()))
    }

    /// Translational Jacobian (3, n), world frame, of `point` given in `link` coordinates.
    fn point_jacobian<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'_, PyAny>,
        link: LinkRef,
        point: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let n = self.n();
        let qv = convert::vector(q, "q", n)?;
        let p = three(point, "point")?;
        let (body, p_body) = match &link {
            LinkRef::Name(s) => {
                let frame = self.model.frame(s).map_err(err)?;
                match frame.body {
                    Some(b) => (b, frame.placement.act_point(&p)),
                    None => return Ok(convert::mat(py, vec![0.0; 3 * n], 3, n)?.into_any()),
                }
            }
            LinkRef::Index(i) => (self.model.check_body_index(*i).map_err(err)?, p),
        };
        let mut out = vec![0.0; 3 * n];
        self.with_data(|model, data| {
            dynamics::forward_kinematics(model, data, &qv);
            dynamics::point_jacobian_into(model, data, body, &p_body, &mut out);
        });
        Ok(convert::mat(py, out, 3, n)?.into_any())
    }

    fn __repr__(&self) -> String {
        format!("Robot(name={:?}, dof={}, links={:?})", self.model.name, self.n(), self.model.link_names())
    }
}

type Kernel<'k> = dyn FnMut(&Model, &mut Data, &[f64], &[f64], &mut [f64]) + Send + 'k;

impl PyRobot {
    fn run<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'_, PyAny>,
        qd: &Bound<'_, PyAny>,
        width: usize,
        kernel: &mut Kernel<'_>,
    ) -> PyResult<(Vec<f64>, Option<usize>)> {
        let n = self.n();
        with_slice(q, "q", |q, qs| {
            with_slice(qd, "qd", |qd, qds| {
                let rows = batch_rows("q", qs, n)?;
                if qds != qs {
                    return Err(value_error(format!(
                        "q and qd must have the same shape, got {qs:?} and {qds:?}"
                    )));
                }
                convert::check_finite("q", q)?;
                convert::check_finite("qd", qd)?;
                let r = rows.unwrap_or(1);
                let mut ws = self.take();
                let (model, data) = (&self.model, &mut ws);
                let mut run = || {
                    let mut out = vec![0.0; r * width];
                    for i in 0..r {
                        kernel(
                            model,
                            data,
                            &q[i * n..(i + 1) * n],
                            &qd[i * n..(i + 1) * n],
                            &mut out[i * width..(i + 1) * width],
                        );
                    }
                    out
                };
                let out = if rows.is_some() { py.detach(run) } else { run() };
                self.give(ws);
                Ok((out, rows))
            })
        })
    }

    fn vec_fn2<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'_, PyAny>,
        qd: &Bound<'_, PyAny>,
        mut f: impl FnMut(&Model, &mut Data, &[f64], &[f64], &mut [f64]) + Send,
    ) -> PyResult<Bound<'py, PyAny>> {
        let n = self.n();
        let (out, rows) = self.run(py, q, qd, n, &mut f)?;
        match rows {
            None => Ok(convert::vec1(py, &out).into_any()),
            Some(r) => Ok(convert::mat(py, out, r, n)?.into_any()),
        }
    }

    fn mat_fn<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'_, PyAny>,
        qd: &Bound<'_, PyAny>,
        mut f: impl FnMut(&Model, &mut Data, &[f64], &[f64], &mut [f64]) + Send,
    ) -> PyResult<Bound<'py, PyAny>> {
        let n = self.n();
        let (out, rows) = self.run(py, q, qd, n * n, &mut f)?;
        match rows {
            None => Ok(convert::mat(py, out, n, n)?.into_any()),
            Some(r) => convert::tensor3(py, out, r, n, n),
        }
    }
}
