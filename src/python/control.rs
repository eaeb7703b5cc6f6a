//! `ControllerCore`: the stiffness controller and the closed-loop simulation, GIL released.

use nalgebra::Vector3;
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1};
use pyo3::prelude::*;
use pyo3::types::PyTuple;

use super::arm::ArmCore;
use super::batch::with_interrupts;
use super::errors::{to_py_err, SolverError};
use super::model::PyModel;
use crate::control::{
    simulate_checked, ControlMethod, ControllerSettings, Outcome, Progress, RateLimit,
    SimulationSettings, StiffnessController, StiffnessTask,
};

#[pyclass(frozen, module = "stiffarm._core")]
pub struct ControllerCore {
    inner: StiffnessController,
}

/// A stiffness task as Python passes it: (unit directions, N/mm, weights, (gain 1/s,
/// shaping_tolerance mm), hold).
type StiffnessTaskArgs = (Vec<[f64; 3]>, Vec<f64>, Vec<f64>, (f64, f64), String);

/// One step as Python receives it: (Kdot, tendon rate, error, bound_active, stiffness error).
type StepAnswer<'py> = (Bound<'py, PyArray1<f64>>, f64, f64, bool, Option<f64>);

fn vector(values: [f64; 3]) -> Vector3<f64> {
    Vector3::new(values[0], values[1], values[2])
}

#[pymethods]
impl ControllerCore {
    /// `rates` = (gain, rate_limit: "auto" | N/mm/s | None, uniformity, damping or None);
    /// `bounds` = (k_min, k_max) per spring, N/mm; `model` a `Model`;
    /// `stiffness_task` = (unit directions, N/mm, weights, (gain 1/s, shaping_tolerance mm),
    /// hold) or None.
    #[new]
    #[pyo3(signature = (arm, method, rates, bounds, tendon_limits, model, stiffness_task=None))]
    fn new(
        arm: PyRef<'_, ArmCore>,
        method: &str,
        rates: (f64, Bound<'_, PyAny>, f64, Option<f64>),
        bounds: (Vec<f64>, Vec<f64>),
        tendon_limits: Option<(f64, f64)>,
        model: &Bound<'_, PyAny>,
        stiffness_task: Option<StiffnessTaskArgs>,
    ) -> PyResult<Self> {
        let ((gain, rate_limit, uniformity, damping), (k_min, k_max)) = (rates, bounds);
        let method: ControlMethod = method.parse().map_err(|e| to_py_err(e, &[]))?;
        let rate_limit = if rate_limit.is_none() {
            RateLimit::Unlimited
        } else if let Ok(text) = rate_limit.extract::<String>() {
            text.parse().map_err(|e| to_py_err(e, &[]))?
        } else {
            RateLimit::PerSecond(rate_limit.extract()?)
        };
        let stiffness_task = match stiffness_task {
            Some((directions, values, weights, (gain, shaping_tolerance), hold)) => {
                Some(StiffnessTask {
                    directions: directions.into_iter().map(vector).collect(),
                    values,
                    weights,
                    gain,
                    hold: hold.parse().map_err(|e| to_py_err(e, &[]))?,
                    shaping_tolerance,
                })
            }
            None => None,
        };
        let settings = ControllerSettings {
            method,
            gain,
            rate_limit,
            damping,
            uniformity,
            k_min,
            k_max,
            tendon_limits,
            model: PyModel::extract(model)?,
            stiffness_task,
        };
        StiffnessController::new(arm.geometry.clone(), settings)
            .map(|inner| ControllerCore { inner })
            .map_err(|e| to_py_err(e, &[]))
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

    /// (Kdot flat, tendon rate, error, bound_active, stiffness error or None) of one step of
    /// `dt` seconds from
    /// `state` = (stiffness flat N/mm, target mm, tendon length mm), fed back from `measured`
    /// (a measured tip, mm) where given.
    #[pyo3(signature = (state, dt, measured=None))]
    fn rate<'py>(
        &self,
        py: Python<'py>,
        state: (Vec<f64>, [f64; 3], f64),
        dt: f64,
        measured: Option<[f64; 3]>,
    ) -> PyResult<StepAnswer<'py>> {
        let (stiffness, target, tendon_length) = state;
        let mut rate = vec![0.0; self.inner.arm().n_stiffness()];
        let mut scratch = self.inner.new_scratch();
        let info = self
            .inner
            .step_measured(
                &mut scratch,
                &stiffness,
                tendon_length,
                &vector(target),
                dt,
                measured.map(vector).as_ref(),
                &mut rate,
            )
            .map_err(|e| to_py_err(e, &[]))?;
        Ok((
            rate.into_pyarray(py),
            info.tendon_rate,
            info.error,
            info.bound_active,
            info.stiffness_error,
        ))
    }

    /// (status, reason, t, stiffness (steps, n_stiffness), position (steps, 3), error,
    /// tendon, bound_active, stiffness_error (empty without a stiffness task)) of a run from
    /// `state` = (initial stiffness flat N/mm, target mm, tendon length mm) with `run` =
    /// (dt s, t_max s, tol mm, max_records, stiffness_tol). `callback`, if
    /// given, is called as `callback(t, stiffness, position, error, tendon_length)` at most
    /// every 50 ms of computation; a true result stops the run, an exception is raised here.
    /// `feedback` = (plant arm or None, measurement noise mm, seed).
    #[pyo3(signature = (state, run, callback=None, feedback=(None, 0.0, 0)))]
    fn simulate<'py>(
        &self,
        py: Python<'py>,
        state: (Vec<f64>, [f64; 3], f64),
        run: (f64, f64, f64, usize, f64),
        callback: Option<Py<PyAny>>,
        feedback: (Option<PyRef<'py, ArmCore>>, f64, u64),
    ) -> PyResult<Bound<'py, PyTuple>> {
        let (initial_stiffness, target, tendon_length) = state;
        let (dt, t_max, tol, max_records, stiffness_tol) = run;
        let (plant, measurement_noise, seed) = feedback;
        let plant = plant.map(|core| core.geometry.clone());
        let settings = SimulationSettings {
            dt,
            t_max,
            tol,
            max_records,
            measurement_noise,
            seed,
            stiffness_tol,
        };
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
                &initial_stiffness,
                &target,
                tendon_length,
                settings,
                plant.as_ref(),
                keep_going,
                callback.is_some().then_some(&mut observe),
            )
        })?
        .map_err(|e| to_py_err(e, &[]))?;
        if let Some(error) = raised {
            return Err(error);
        }
        let (status, reason) = match &run.outcome {
            Outcome::Converged => ("converged", String::new()),
            Outcome::Unreachable(why) => ("unreachable", why.clone()),
            Outcome::Stalled(why) => ("stalled", why.clone()),
            Outcome::SolverFailed(why) => ("solver_failed", why.clone()),
            Outcome::LeftModel(why) => ("no_pose", why.clone()),
            Outcome::Stopped(why) => ("stopped", why.clone()),
            Outcome::TimeLimit => {
                let within = run.error.last().is_some_and(|&e| e < tol);
                let reason = if within && !run.stiffness_error.is_empty() {
                    "t_max reached with the tip within tol before the stiffness error fell \
                     below stiffness_tol"
                } else {
                    "t_max reached before the error fell below tol"
                };
                ("time_limit", reason.to_string())
            }
        };
        let steps = run.time.len();
        let n = self.inner.arm().n_stiffness();
        // The trajectory records n stiffnesses and 3 coordinates per step.
        let shaped =
            |e: numpy::ndarray::ShapeError| SolverError::new_err(format!("trajectory: {e}"));
        let stiffness = Array2::from_shape_vec((steps, n), run.stiffness).map_err(shaped)?;
        let position = Array2::from_shape_vec((steps, 3), run.position).map_err(shaped)?;
        PyTuple::new(
            py,
            [
                status.into_pyobject(py)?.into_any(),
                reason.into_pyobject(py)?.into_any(),
                run.time.into_pyarray(py).into_any(),
                stiffness.into_pyarray(py).into_any(),
                position.into_pyarray(py).into_any(),
                run.error.into_pyarray(py).into_any(),
                run.tendon.into_pyarray(py).into_any(),
                run.bound_active.into_pyarray(py).into_any(),
                run.stiffness_error.into_pyarray(py).into_any(),
            ],
        )
    }
}
