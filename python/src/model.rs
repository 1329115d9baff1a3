//! `biped_model::Model` on numpy batches.
//!
//! Every function takes C-contiguous float32 arrays of shape (N, k) (the Python wrapper
//! turns (k,) into (1, k) and any dtype into float32, one conversion of the whole batch
//! at most), runs the model row by row in Rust on the arrays' memory with the GIL
//! released, and returns new arrays. The first row the model refuses raises
//! [`ModelError`] naming the function, the argument and the row.

use std::time::Instant;

use biped_model::batch::{FootForceBatch, StateBatch, TorqueBatch, LANES};
use biped_model::{
    idx, FootForces, InputKind, JointTorques, ModelError as RustModelError, Params, State, Vec2,
    DOF,
};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::ModelError;

/// Points of [`Model::kinematics`], in this order: torso, hip, left thigh, left knee, left
/// shank, left foot, right thigh, right knee, right shank, right foot, centre of mass.
pub const KINEMATIC_POINTS: usize = 11;

/// The RABBIT parameters as a dict, the defaults of `biped_sim.Params`.
#[pyfunction]
pub fn rabbit_params(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    let p = Params::RABBIT;
    for (k, v) in [
        ("m0", p.m0),
        ("m1", p.m1),
        ("m2", p.m2),
        ("r0", p.r0),
        ("r1", p.r1),
        ("r2", p.r2),
        ("l1", p.l1),
        ("l2", p.l2),
        ("g", p.g),
    ] {
        d.set_item(k, v)?;
    }
    Ok(d)
}

/// A batch argument: its rows.
struct Batch<'a> {
    data: &'a [f32],
    width: usize,
}

impl<'a> Batch<'a> {
    fn row(&self, i: usize) -> &'a [f32] {
        // In range: every batch was checked to hold n * width values.
        &self.data[i * self.width..(i + 1) * self.width]
    }
}

fn batch<'a>(
    name: &'static str,
    a: &'a PyReadonlyArray2<'_, f32>,
    width: usize,
    rows: Option<usize>,
) -> PyResult<Batch<'a>> {
    let shape = a.shape();
    if shape[1] != width {
        return Err(PyValueError::new_err(format!(
            "{name}: expected shape (N, {width}) or ({width},), got {shape:?}"
        )));
    }
    if let Some(n) = rows {
        if shape[0] != n {
            return Err(PyValueError::new_err(format!(
                "{name}: {} rows, but q has {n}",
                shape[0]
            )));
        }
    }
    let data = a
        .as_slice()
        .map_err(|_| PyValueError::new_err(format!("{name}: not C-contiguous")))?;
    Ok(Batch { data, width })
}

/// The state arguments q and qd, (N, 7) each: `(N, q, qd)`.
fn state_args<'a>(
    q: &'a PyReadonlyArray2<'_, f32>,
    qd: &'a PyReadonlyArray2<'_, f32>,
) -> PyResult<(usize, Batch<'a>, Batch<'a>)> {
    let q = batch("q", q, DOF, None)?;
    let n = q.data.len() / DOF;
    let qd = batch("qd", qd, DOF, Some(n))?;
    Ok((n, q, qd))
}

/// The four (N, .) arguments of the dynamics (q, qd, torques, forces), checked against
/// each other: `(N, q, qd, torques, forces)`.
type DynamicsArgs<'a> = (usize, Batch<'a>, Batch<'a>, Batch<'a>, Batch<'a>);

fn dynamics_args<'a>(
    q: &'a PyReadonlyArray2<'_, f32>,
    qd: &'a PyReadonlyArray2<'_, f32>,
    torques: &'a PyReadonlyArray2<'_, f32>,
    forces: &'a PyReadonlyArray2<'_, f32>,
) -> PyResult<DynamicsArgs<'a>> {
    let (n, q, qd) = state_args(q, qd)?;
    let m = batch("torques", torques, 4, Some(n))?;
    let f = batch("forces", forces, 4, Some(n))?;
    Ok((n, q, qd, m, f))
}

fn coords(r: &[f32]) -> [f32; DOF] {
    let mut c = [0.0; DOF];
    c.copy_from_slice(r);
    c
}

fn state(q: &[f32], qd: &[f32]) -> State {
    State {
        q: coords(q),
        qd: coords(qd),
    }
}

fn torques(r: &[f32]) -> JointTorques {
    JointTorques::from_array([r[0], r[1], r[2], r[3]])
}

/// `[F_Lx, F_Ly, F_Rx, F_Ry]`.
fn forces(r: &[f32]) -> FootForces {
    FootForces {
        left: Vec2::new(r[0], r[1]),
        right: Vec2::new(r[2], r[3]),
    }
}

/// A refused row: which, and why.
struct RowError {
    row: usize,
    error: RustModelError,
}

/// The argument an error is about, among those of the call.
fn argument(e: &RustModelError, names: &[&'static str]) -> &'static str {
    let wanted = match e {
        RustModelError::NonFiniteInput(InputKind::Position) => "q",
        RustModelError::NonFiniteInput(InputKind::Velocity) => "qd",
        RustModelError::NonFiniteInput(InputKind::Acceleration) => "qdd",
        RustModelError::NonFiniteInput(InputKind::JointTorque) => "torques",
        RustModelError::NonFiniteInput(InputKind::FootForce) => "forces",
        // A singular mass matrix is a property of the positions.
        RustModelError::NotPositiveDefinite(_) => "q",
        _ => "",
    };
    names.iter().copied().find(|n| *n == wanted).unwrap_or("")
}

fn raise(function: &str, names: &[&'static str], e: RowError) -> PyErr {
    let arg = argument(&e.error, names);
    let what = if arg.is_empty() {
        format!("row {}", e.row)
    } else {
        format!("{arg}[{}]", e.row)
    };
    ModelError::new_err(format!("{function}: {what}: {}", e.error))
}

fn check_finite(b: &Batch<'_>, kind: InputKind, row: usize) -> Result<(), RowError> {
    if b.row(row).iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(RowError {
            row,
            error: RustModelError::NonFiniteInput(kind),
        })
    }
}

fn array2<'py>(py: Python<'py>, v: Vec<f32>, n: usize, k: usize) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyArray1::from_vec(py, v).reshape([n, k])?.into_any())
}

/// `biped_model::Model` with validated parameters; every method takes batches.
#[pyclass(frozen, module = "biped_sim._native")]
pub struct Model {
    model: biped_model::Model,
}

#[pymethods]
impl Model {
    /// A model from the nine parameters (SI units).
    #[new]
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (m0, m1, m2, r0, r1, r2, l1, l2, g))]
    fn new(
        m0: f32,
        m1: f32,
        m2: f32,
        r0: f32,
        r1: f32,
        r2: f32,
        l1: f32,
        l2: f32,
        g: f32,
    ) -> PyResult<Self> {
        let params = Params {
            m0,
            m1,
            m2,
            r0,
            r1,
            r2,
            l1,
            l2,
            g,
        };
        let model = biped_model::Model::new(params)
            .map_err(|e| ModelError::new_err(format!("Params: {e}")))?;
        Ok(Model { model })
    }

    /// `q''` (N, 7) from q, qd (N, 7), torques (N, 4), forces (N, 4).
    fn forward_dynamics<'py>(
        &self,
        py: Python<'py>,
        q: PyReadonlyArray2<'py, f32>,
        qd: PyReadonlyArray2<'py, f32>,
        torques_: PyReadonlyArray2<'py, f32>,
        forces_: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (n, q, qd, m, f) = dynamics_args(&q, &qd, &torques_, &forces_)?;
        let model = self.model;
        let out = py.detach(|| forward_dynamics_rows(&model, &q, &qd, &m, &f));
        match out {
            Ok(v) => array2(py, v, n, DOF),
            Err(e) => Err(raise(
                "forward_dynamics",
                &["q", "qd", "torques", "forces"],
                e,
            )),
        }
    }

    /// `(torques (N, 4), base_residual (N, 3))`: the joint moments that give the wanted
    /// accelerations qdd at the joints, and what the base rows (x0, y0, alpha) miss.
    fn inverse_dynamics<'py>(
        &self,
        py: Python<'py>,
        q: PyReadonlyArray2<'py, f32>,
        qd: PyReadonlyArray2<'py, f32>,
        qdd: PyReadonlyArray2<'py, f32>,
        forces_: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let (n, q, qd) = state_args(&q, &qd)?;
        let qdd = batch("qdd", &qdd, DOF, Some(n))?;
        let f = batch("forces", &forces_, 4, Some(n))?;
        let model = self.model;
        let out = py.detach(|| {
            let mut m = Vec::with_capacity(n * 4);
            let mut r = Vec::with_capacity(n * 3);
            for i in 0..n {
                let s = state(q.row(i), qd.row(i));
                let inv = model
                    .inverse_dynamics(&s, &coords(qdd.row(i)), &forces(f.row(i)))
                    .map_err(|error| RowError { row: i, error })?;
                m.extend_from_slice(&inv.torques.to_array());
                r.extend_from_slice(&inv.base_residual);
            }
            Ok((m, r))
        });
        match out {
            Ok((m, r)) => Ok((array2(py, m, n, 4)?, array2(py, r, n, 3)?)),
            Err(e) => Err(raise("inverse_dynamics", &["q", "qd", "qdd", "forces"], e)),
        }
    }

    /// The mass matrix `A(q)`, (N, 7, 7).
    fn mass_matrix<'py>(
        &self,
        py: Python<'py>,
        q: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let q = batch("q", &q, DOF, None)?;
        let n = q.data.len() / DOF;
        let model = self.model;
        let out = py.detach(|| {
            let mut v = Vec::with_capacity(n * DOF * DOF);
            for i in 0..n {
                check_finite(&q, InputKind::Position, i)?;
                let a = model.mass_matrix(&model.trig_terms(&coords(q.row(i))));
                v.extend_from_slice(a.to_dense().as_flattened());
            }
            Ok(v)
        });
        match out {
            Ok(v) => Ok(PyArray1::from_vec(py, v).reshape([n, DOF, DOF])?.into_any()),
            Err(e) => Err(raise("mass_matrix", &["q"], e)),
        }
    }

    /// The right-hand side `b(q, q', M, F)`, (N, 7).
    fn rhs<'py>(
        &self,
        py: Python<'py>,
        q: PyReadonlyArray2<'py, f32>,
        qd: PyReadonlyArray2<'py, f32>,
        torques_: PyReadonlyArray2<'py, f32>,
        forces_: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (n, q, qd, m, f) = dynamics_args(&q, &qd, &torques_, &forces_)?;
        let model = self.model;
        let out = py.detach(|| {
            let mut v = Vec::with_capacity(n * DOF);
            for i in 0..n {
                check_finite(&q, InputKind::Position, i)?;
                check_finite(&qd, InputKind::Velocity, i)?;
                check_finite(&m, InputKind::JointTorque, i)?;
                check_finite(&f, InputKind::FootForce, i)?;
                let t = model.trig_terms(&coords(q.row(i)));
                let b = model.rhs(
                    &t,
                    &coords(qd.row(i)),
                    &torques(m.row(i)),
                    &forces(f.row(i)),
                );
                if !b.iter().all(|x| x.is_finite()) {
                    return Err(RowError {
                        row: i,
                        error: RustModelError::NonFiniteResult,
                    });
                }
                v.extend_from_slice(&b);
            }
            Ok(v)
        });
        match out {
            Ok(v) => array2(py, v, n, DOF),
            Err(e) => Err(raise("rhs", &["q", "qd", "torques", "forces"], e)),
        }
    }

    /// Every point of the robot, (N, 11, 4): `[x, y, vx, vy]` (m, m/s) of the torso, the
    /// hip, the left thigh, knee, shank and foot, the right ones, and the centre of mass.
    fn kinematics<'py>(
        &self,
        py: Python<'py>,
        q: PyReadonlyArray2<'py, f32>,
        qd: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (n, q, qd) = state_args(&q, &qd)?;
        let model = self.model;
        let out = py.detach(|| {
            let mut v = Vec::with_capacity(n * KINEMATIC_POINTS * 4);
            for i in 0..n {
                let k = model
                    .kinematics(&state(q.row(i), qd.row(i)))
                    .map_err(|error| RowError { row: i, error })?;
                for p in [
                    k.torso,
                    k.hip,
                    k.left.thigh,
                    k.left.knee,
                    k.left.shank,
                    k.left.foot,
                    k.right.thigh,
                    k.right.knee,
                    k.right.shank,
                    k.right.foot,
                    k.com,
                ] {
                    v.extend_from_slice(&[p.pos.x, p.pos.y, p.vel.x, p.vel.y]);
                }
            }
            Ok(v)
        });
        match out {
            Ok(v) => Ok(PyArray1::from_vec(py, v)
                .reshape([n, KINEMATIC_POINTS, 4])?
                .into_any()),
            Err(e) => Err(raise("kinematics", &["q", "qd"], e)),
        }
    }

    /// `[kinetic, potential]` (J), (N, 2); potential relative to y = 0.
    fn energy<'py>(
        &self,
        py: Python<'py>,
        q: PyReadonlyArray2<'py, f32>,
        qd: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (n, q, qd) = state_args(&q, &qd)?;
        let model = self.model;
        let out = py.detach(|| {
            let mut v = Vec::with_capacity(n * 2);
            for i in 0..n {
                let e = model
                    .energy(&state(q.row(i), qd.row(i)))
                    .map_err(|error| RowError { row: i, error })?;
                v.extend_from_slice(&[e.kinetic, e.potential]);
            }
            Ok(v)
        });
        match out {
            Ok(v) => array2(py, v, n, 2),
            Err(e) => Err(raise("energy", &["q", "qd"], e)),
        }
    }
}

fn forward_dynamics_rows(
    model: &biped_model::Model,
    q: &Batch<'_>,
    qd: &Batch<'_>,
    m: &Batch<'_>,
    f: &Batch<'_>,
) -> Result<Vec<f32>, RowError> {
    let n = q.data.len() / DOF;
    let mut v = vec![0.0f32; n * DOF];
    // `LANES` rows per call of the model's batch routine (each lane bit for bit the scalar
    // `forward_dynamics`, vectorised across the lanes); a short last chunk repeats its
    // last row in the unused lanes, whose results are dropped.
    for start in (0..n).step_by(LANES) {
        let rows = (n - start).min(LANES);
        let row = |lane: usize| start + lane.min(rows - 1);
        let s = StateBatch::<LANES> {
            q: core::array::from_fn(|k| core::array::from_fn(|i| q.row(row(i))[k])),
            qd: core::array::from_fn(|k| core::array::from_fn(|i| qd.row(row(i))[k])),
        };
        let mt = TorqueBatch::<LANES> {
            hip_left: core::array::from_fn(|i| m.row(row(i))[0]),
            hip_right: core::array::from_fn(|i| m.row(row(i))[1]),
            knee_left: core::array::from_fn(|i| m.row(row(i))[2]),
            knee_right: core::array::from_fn(|i| m.row(row(i))[3]),
        };
        let ft = FootForceBatch::<LANES> {
            left_x: core::array::from_fn(|i| f.row(row(i))[0]),
            left_y: core::array::from_fn(|i| f.row(row(i))[1]),
            right_x: core::array::from_fn(|i| f.row(row(i))[2]),
            right_y: core::array::from_fn(|i| f.row(row(i))[3]),
        };
        let out = model.forward_dynamics_batch(&s, &mt, &ft);
        for lane in 0..rows {
            if let Err(error) = out.status[lane] {
                return Err(RowError {
                    row: start + lane,
                    error,
                });
            }
            let dst = &mut v[(start + lane) * DOF..(start + lane + 1) * DOF];
            for (k, d) in dst.iter_mut().enumerate() {
                *d = out.qdd[k][lane];
            }
        }
    }
    Ok(v)
}

/// The reference for the binding's overhead: seconds that `repeats` runs of the plain
/// Rust loop `for each state: Model::forward_dynamics` take on these states (RABBIT),
/// with the states already in Rust arrays of `State` and the results in a reused buffer,
/// best of the runs. No Python and no numpy inside the timed part.
#[pyfunction]
pub fn rust_forward_dynamics_seconds(
    py: Python<'_>,
    q: PyReadonlyArray2<'_, f32>,
    qd: PyReadonlyArray2<'_, f32>,
    repeats: usize,
) -> PyResult<f64> {
    let (n, q, qd) = state_args(&q, &qd)?;
    let states: Vec<State> = (0..n).map(|i| state(q.row(i), qd.row(i))).collect();
    let model = biped_model::Model::new(Params::RABBIT)
        .map_err(|e| ModelError::new_err(format!("Params: {e}")))?;
    Ok(py.detach(|| {
        let mut out = vec![[0.0f32; DOF]; n];
        let mut best = f64::INFINITY;
        for _ in 0..repeats.max(1) {
            let t0 = Instant::now();
            for (s, o) in states.iter().zip(out.iter_mut()) {
                *o = model
                    .forward_dynamics(
                        std::hint::black_box(s),
                        &JointTorques::ZERO,
                        &FootForces::ZERO,
                    )
                    .unwrap_or([f32::NAN; DOF]);
            }
            std::hint::black_box(&out);
            best = best.min(t0.elapsed().as_secs_f64());
        }
        // Touch the output so the loop is not optimised away.
        let _ = out.first().map(|o| o[idx::X0]);
        best
    }))
}
