//! `ControllerCore`: the stiffness controller and the closed-loop simulation, GIL released.

use nalgebra::Vector3;
use numpy::ndarray::Array2;
use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::arm::ArmCore;
use super::batch::with_interrupts;
use super::errors::SolverError;
use super::model::PyModel;
use super::values::{count, optional_real, real};
use crate::control::{
    simulate_checked, ControlMethod, ControllerSettings, Outcome, Progress, RateLimit,
    SimulationSettings, StiffnessController, StiffnessTask,
};

#[pyclass(frozen, module = "stiffarm._core")]
pub struct ControllerCore {
    inner: StiffnessController,
}

/// A closed-loop simulation's settings, validated once when made (`simulate` takes them).
#[pyclass(frozen, module = "stiffarm._core")]
pub struct SimulationSettingsCore {
    inner: SimulationSettings,
}

#[pymethods]
impl SimulationSettingsCore {
    /// `dt` and `t_max` s, `tol` mm, `max_records` rows (>= 2), `stiffness_tol`
    /// (dimensionless), `measurement_noise` mm, `seed` (64 bits) of the noise.
    #[new]
    #[pyo3(signature = (*, dt, t_max, tol, max_records, stiffness_tol, measurement_noise, seed))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        dt: &Bound<'_, PyAny>,
        t_max: &Bound<'_, PyAny>,
        tol: &Bound<'_, PyAny>,
        max_records: &Bound<'_, PyAny>,
        stiffness_tol: &Bound<'_, PyAny>,
        measurement_noise: &Bound<'_, PyAny>,
        seed: &Bound<'_, PyAny>,
    ) -> PyResult<Self> {
        let inner = SimulationSettings {
            dt: real("dt", dt)?,
            t_max: real("t_max", t_max)?,
            tol: real("tol", tol)?,
            // More rows than an index can count is no cap at all.
            max_records: count("max_records", max_records, 2, u64::MAX)?.min(usize::MAX as u64)
                as usize,
            measurement_noise: real("measurement_noise", measurement_noise)?,
            seed: count("seed", seed, 0, u64::MAX)?,
            stiffness_tol: real("stiffness_tol", stiffness_tol)?,
        };
        Ok(SimulationSettingsCore { inner })
    }

    /// The time step, s.
    #[getter]
    fn dt(&self) -> f64 {
        self.inner.dt
    }

    /// The longest simulated time, s.
    #[getter]
    fn t_max(&self) -> f64 {
        self.inner.t_max
    }
}

fn vector(values: [f64; 3]) -> Vector3<f64> {
    Vector3::new(values[0], values[1], values[2])
}

#[pymethods]
impl ControllerCore {
    /// The controller of `arm` with its settings, validated once, by name: `method`, `gain`,
    /// `rate_limit` (`"auto"`, N/mm/s or `None`), `uniformity` 1/s, `damping` (or `None`),
    /// `k_min`/`k_max` per spring N/mm, `tendon_limits` `[low, high]` mm or `None`, `model`
    /// a `Model`; a stiffness goal as `goal_directions` (unit, base frame), `goal_values`
    /// N/mm and `goal_weights`, with `stiffness_gain` 1/s, `shaping_tol` mm and `hold`.
    #[new]
    #[pyo3(signature = (arm, *, method, gain, rate_limit, uniformity, damping, k_min, k_max, tendon_limits, model, goal_directions=None, goal_values=None, goal_weights=None, stiffness_gain=None, shaping_tol=None, hold="length"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        arm: PyRef<'_, ArmCore>,
        method: &str,
        gain: &Bound<'_, PyAny>,
        rate_limit: &Bound<'_, PyAny>,
        uniformity: &Bound<'_, PyAny>,
        damping: Option<&Bound<'_, PyAny>>,
        k_min: Vec<f64>,
        k_max: Vec<f64>,
        tendon_limits: Option<[f64; 2]>,
        model: &Bound<'_, PyAny>,
        goal_directions: Option<Vec<[f64; 3]>>,
        goal_values: Option<Vec<f64>>,
        goal_weights: Option<Vec<f64>>,
        stiffness_gain: Option<&Bound<'_, PyAny>>,
        shaping_tol: Option<&Bound<'_, PyAny>>,
        hold: &str,
    ) -> PyResult<Self> {
        let method: ControlMethod = method.parse()?;
        let rate_limit = if rate_limit.is_none() {
            RateLimit::Unlimited
        } else if let Ok(text) = rate_limit.extract::<String>() {
            text.parse()?
        } else {
            RateLimit::PerSecond(real("rate_limit", rate_limit)?)
        };
        let hold = hold.parse()?;
        let stiffness_task = match (goal_directions, goal_values, goal_weights) {
            (Some(directions), Some(values), Some(weights)) => Some(StiffnessTask {
                directions: directions.into_iter().map(vector).collect(),
                values,
                weights,
                gain: optional_real("stiffness_gain", stiffness_gain)?.unwrap_or(1.0),
                hold,
                shaping_tolerance: optional_real("shaping_tol", shaping_tol)?.unwrap_or(0.01),
            }),
            _ => None,
        };
        let settings = ControllerSettings {
            method,
            gain: real("gain", gain)?,
            rate_limit,
            damping: optional_real("damping", damping)?,
            uniformity: real("uniformity", uniformity)?,
            k_min,
            k_max,
            tendon_limits: tendon_limits.map(|[low, high]| (low, high)),
            model: PyModel::extract(model)?,
            stiffness_task,
        };
        Ok(ControllerCore {
            inner: StiffnessController::new(arm.geometry.clone(), settings)?,
        })
    }

    /// The rate limit in force, N/mm/s (None: unlimited).
    #[getter]
    fn rate_limit(&self) -> Option<f64> {
        self.inner.rate_limit()
    }

    /// The tendon's rate limit in force, mm/s (None: unlimited or a fixed tendon).
    #[getter]
    fn tendon_rate_limit(&self) -> Option<f64> {
        self.inner.tendon_rate_limit()
    }

    /// The damping in force.
    #[getter]
    fn damping(&self) -> f64 {
        self.inner.damping()
    }

    /// One step of `dt` seconds from `stiffness` (flat, N/mm), towards `target` (mm) at
    /// `tendon_length` (mm), fed back from `measured` (a measured tip, mm) where given: a dict
    /// of `stiffness_rate` (flat, N/mm/s), `tendon_rate` (mm/s), `error` (mm),
    /// `bound_active` and `stiffness_error` (or None).
    #[pyo3(signature = (stiffness, target, tendon_length, *, dt, measured=None))]
    fn rate<'py>(
        &self,
        stiffness: Vec<f64>,
        target: [f64; 3],
        tendon_length: f64,
        dt: &Bound<'py, PyAny>,
        measured: Option<[f64; 3]>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let py = dt.py();
        let mut rate = vec![0.0; self.inner.arm().n_stiffness()];
        let mut scratch = self.inner.new_scratch();
        let info = self.inner.step(
            &mut scratch,
            &stiffness,
            tendon_length,
            &vector(target),
            real("dt", dt)?,
            measured.map(vector).as_ref(),
            &mut rate,
        )?;
        let answer = PyDict::new(py);
        answer.set_item("stiffness_rate", rate.into_pyarray(py))?;
        answer.set_item("tendon_rate", info.tendon_rate)?;
        answer.set_item("error", info.error)?;
        answer.set_item("bound_active", info.bound_active)?;
        answer.set_item("stiffness_error", info.stiffness_error)?;
        Ok(answer)
    }

    /// A run from `stiffness` (flat, N/mm) towards `target` (mm) from `tendon_length` (mm)
    /// with `settings`, on `plant` (another arm) where given. `callback`, if given, is called
    /// as `callback(t, stiffness, position, error, tendon_length)` at most every 50 ms of
    /// computation; a true result stops the run, an exception is raised here. A dict of
    /// `status`, `message`, `t`, `stiffness` (steps, n_stiffness), `position` (steps, 3),
    /// `error`, `tendon_length`, `bound_active` and `stiffness_error` (empty without a
    /// stiffness task).
    #[pyo3(signature = (stiffness, target, tendon_length, *, settings, callback=None, plant=None))]
    #[allow(clippy::too_many_arguments)]
    fn simulate<'py>(
        &self,
        py: Python<'py>,
        stiffness: Vec<f64>,
        target: [f64; 3],
        tendon_length: f64,
        settings: PyRef<'py, SimulationSettingsCore>,
        callback: Option<Py<PyAny>>,
        plant: Option<PyRef<'py, ArmCore>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let plant = plant.map(|core| core.geometry.clone());
        let settings = settings.inner;
        let tol = settings.tol;
        let target = vector(target);
        let mut raised: Option<PyErr> = None;
        let run = with_interrupts(py, |keep_going| {
            let mut observe = |progress: &Progress| {
                let Some(callback) = &callback else {
                    return false;
                };
                Python::attach(|py| {
                    let answer = callback
                        .call1(
                            py,
                            (
                                progress.time,
                                progress.stiffness.to_vec().into_pyarray(py),
                                progress.position.as_slice().to_vec().into_pyarray(py),
                                progress.error,
                                progress.tendon,
                            ),
                        )
                        .and_then(|answer| answer.is_truthy(py));
                    answer.unwrap_or_else(|error| {
                        raised = Some(error);
                        true
                    })
                })
            };
            simulate_checked(
                &self.inner,
                &stiffness,
                &target,
                tendon_length,
                settings,
                plant.as_ref(),
                keep_going,
                callback.is_some().then_some(&mut observe),
            )
        })??;
        if let Some(error) = raised {
            return Err(error);
        }
        let (status, message) = match &run.outcome {
            Outcome::Converged => ("converged", String::new()),
            Outcome::Unreachable(why) => ("unreachable", why.clone()),
            Outcome::Stalled(why) => ("stalled", why.clone()),
            Outcome::SolverFailed(why) => ("solver_failed", why.clone()),
            Outcome::LeftModel(why) => ("no_pose", why.clone()),
            Outcome::Stopped(why) => ("stopped", why.clone()),
            Outcome::TimeLimit => {
                let within = run.error.last().is_some_and(|&e| e < tol);
                let message = if within && !run.stiffness_error.is_empty() {
                    "t_max reached with the tip within tol before the stiffness error fell \
                     below stiffness_tol"
                } else {
                    "t_max reached before the error fell below tol"
                };
                ("time_limit", message.to_string())
            }
        };
        let steps = run.time.len();
        let n = self.inner.arm().n_stiffness();
        // The trajectory records n stiffnesses and 3 coordinates per step.
        let shaped =
            |e: numpy::ndarray::ShapeError| SolverError::new_err(format!("trajectory: {e}"));
        let stiffness = Array2::from_shape_vec((steps, n), run.stiffness).map_err(shaped)?;
        let position = Array2::from_shape_vec((steps, 3), run.position).map_err(shaped)?;
        let answer = PyDict::new(py);
        answer.set_item("status", status)?;
        answer.set_item("message", message)?;
        answer.set_item("t", run.time.into_pyarray(py))?;
        answer.set_item("stiffness", stiffness.into_pyarray(py))?;
        answer.set_item("position", position.into_pyarray(py))?;
        answer.set_item("error", run.error.into_pyarray(py))?;
        answer.set_item("tendon_length", run.tendon.into_pyarray(py))?;
        answer.set_item("bound_active", run.bound_active.into_pyarray(py))?;
        answer.set_item("stiffness_error", run.stiffness_error.into_pyarray(py))?;
        Ok(answer)
    }
}
