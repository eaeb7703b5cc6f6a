//! Shaping the tip stiffness in the freedom the position task leaves: the
//! controller's secondary task.
//!
//! The goal is a stiffness `s_j` (N/mm) along unit directions `u_j`, met when the residuals
//! `r_j = ln(u_j^T K_tip u_j / s_j)` vanish (relative errors, so every direction weighs the
//! same whatever its size). Each step asks for the stiffness rate that would close the
//! weighted residuals at the rate `gain` among the rates the position task does not see (the
//! null space of its Jacobian): a damped Gauss-Newton step,
//! `kdot = -gain A^T (A A^T + lambda^2)^-1 W r` with `A = W R P`, `R = dr/dk` (from
//! `LoadedProblem::tip_stiffness_jacobian`) and `P` the null-space projector. The
//! controller's rate fit then takes the rates closest to it (Euclidean, in N/mm/s) that keep
//! the tracking, within the bounds (`super::rates::solve_rates`). The drift is built in the
//! same metric as that projection: built in the springs' logarithms instead, its projection
//! stalled on the Table I arm where a feasible rate still raised the stiffness (a point that
//! is no optimum), because the two metrics disagree about which rates are closest.

use crate::model::Configuration;
use nalgebra::{DMatrix, DVector, Vector3};

use super::rates::DEFAULT_DAMPING;
use crate::error::{Error, Result};
use crate::kinematics::{forward_loaded, ArmPose};
use crate::loaded::{LoadedProblem, Loads, TendonHold};
use crate::model::validate::{check_finite_non_negative, check_finite_positive};
use crate::model::{ArmGeometry, Model, Quantity};

/// A tip-stiffness goal for the controller.
#[derive(Debug, Clone, PartialEq)]
pub struct StiffnessTask {
    /// Unit directions `u_j`, base frame.
    pub directions: Vec<Vector3<f64>>,
    /// The stiffness wanted along each, N/mm.
    pub values: Vec<f64>,
    /// Weights `w_j >= 0`, not all zero.
    pub weights: Vec<f64>,
    /// 1/s: the rate at which the residuals are closed where the freedom allows.
    pub gain: f64,
    /// The tendon's response in `K_tip`.
    pub hold: TendonHold,
    /// mm: how far the task may push the tip from the position task's path (`drift`).
    pub shaping_tolerance: f64,
}

/// One controller step as the stiffness task sees it.
pub struct DriftStep<'a> {
    /// N/mm, `n_stiffness`.
    pub stiffness: &'a [f64],
    /// mm.
    pub tendon: f64,
    /// The position task's Jacobian in the springs (rows: the tip's coordinates).
    pub tracking: &'a DMatrix<f64>,
    /// s.
    pub dt: f64,
}

/// The residuals of one configuration.
pub struct StiffnessResiduals {
    /// `ln(u_j^T K_tip u_j / s_j)`.
    pub residuals: DVector<f64>,
    /// `d r_j / d k_w`, `directions x n_stiffness`, per N/mm.
    pub by_stiffness: DMatrix<f64>,
}

impl StiffnessTask {
    /// Check the goal against the controller's model (`model`): the tip stiffness is the
    /// exact model's, so the position task must use it too.
    pub fn validate(&self, model: Model, n_segments: usize) -> Result<()> {
        if n_segments == 1 {
            return Err(Error::InvalidOption {
                argument: "stiffness_goal",
                message: "the controller shapes the tip stiffness on arms of several segments: \
                          one segment runs at the tendon |target| (Sec. IV), rigid along its \
                          axis with the length held; solve_stiffness(stiffness_goal=...) shapes \
                          one segment's"
                    .into(),
            });
        }
        check_finite_positive("shaping_tol", self.shaping_tolerance, "finite and > 0 mm")?;
        let count = self.directions.len();
        if count == 0 || self.values.len() != count || self.weights.len() != count {
            return Err(Error::InvalidArgument {
                argument: "stiffness_goal",
                message: format!(
                    "expected as many directions, values and weights (>= 1), got {count}, {} \
                     and {}",
                    self.values.len(),
                    self.weights.len()
                ),
            });
        }
        for (j, u) in self.directions.iter().enumerate() {
            if !(u.iter().all(|v| v.is_finite()) && (u.norm() - 1.0).abs() < 1e-9) {
                return Err(Error::invalid(
                    "stiffness_goal",
                    format!("direction {j}"),
                    u.norm(),
                    "a finite unit vector (length 1)",
                ));
            }
        }
        for (j, &value) in self.values.iter().enumerate() {
            if !(value.is_finite() && value > 0.0) {
                return Err(Error::invalid(
                    "stiffness_goal",
                    format!("stiffness {j}"),
                    value,
                    "finite and > 0 N/mm",
                ));
            }
        }
        if !self.weights.iter().all(|w| w.is_finite() && *w >= 0.0)
            || !self.weights.iter().any(|&w| w > 0.0)
        {
            return Err(Error::InvalidArgument {
                argument: "stiffness_weights",
                message: format!(
                    "expected finite weights >= 0, at least one > 0, got {:?}",
                    self.weights
                ),
            });
        }
        check_finite_non_negative("stiffness_gain", "", self.gain, "finite and >= 0 (1/s)")?;
        // The tip stiffness is the exact model's, and the position task must be of the same
        // equilibrium.
        model.supports(Quantity::TipStiffness, true, false)?;
        Ok(())
    }

    /// The residuals and their derivatives at `stiffness` (N/mm) and `tendon` (mm), the
    /// equilibrium into `pose`.
    pub fn residuals(
        &self,
        arm: &ArmGeometry,
        stiffness: &[f64],
        tendon: f64,
        model: Model,
        pose: &mut ArmPose,
    ) -> Result<StiffnessResiduals> {
        let equilibrium = forward_loaded(
            &Configuration::new(arm, stiffness, tendon, model),
            Loads::none(),
            pose,
        )?;
        let n = arm.n_stiffness();
        let mut derivative = vec![0.0; 9 * n];
        let tip = LoadedProblem::new(arm, stiffness, tendon, Loads::none(), model.collisions())
            .tip_stiffness_jacobian(&equilibrium, self.hold, &mut derivative, None)?;
        let count = self.directions.len();
        let mut residuals = DVector::zeros(count);
        let mut by_stiffness = DMatrix::zeros(count, n);
        for (j, u) in self.directions.iter().enumerate() {
            let along = u.dot(&(tip * u));
            residuals[j] = (along / self.values[j]).ln();
            for w in 0..n {
                let slope: f64 = (0..9)
                    .map(|entry| u[entry / 3] * derivative[entry * n + w] * u[entry % 3])
                    .sum();
                by_stiffness[(j, w)] = slope / along;
            }
        }
        Ok(StiffnessResiduals {
            residuals,
            by_stiffness,
        })
    }

    /// The most a step of `dt` seconds may move the tip beyond its linear prediction (mm),
    /// with the position task closing errors at `rate` (1/s): `shaping_tolerance * rate *
    /// dt`, so that the position task keeps the tip within about `shaping_tolerance` of its
    /// path. The drift leaves the tip still only to first order, and near a soft pose the
    /// position is very sensitive to the springs (hundreds of mm per N/mm on the Table I arm
    /// at 0.05 N/mm): an unguarded drift moved the tip 6.6 mm in one step.
    pub fn step_budget(&self, rate: f64, dt: f64) -> f64 {
        self.shaping_tolerance * rate * dt
    }

    /// The largest `|r_j|` over the directions with a weight.
    pub fn error(&self, residuals: &DVector<f64>) -> f64 {
        residuals
            .iter()
            .zip(&self.weights)
            .filter(|(_, &w)| w > 0.0)
            .fold(0.0, |most, (r, _)| most.max(r.abs()))
    }

    /// The stiffness drift (N/mm/s, `n_stiffness`) of one step, within the null space of
    /// `step.tracking`, and the step's stiffness error ([`StiffnessTask::error`]). Its gain
    /// is capped at `0.1 / dt` (the uniformity drift's guard); the controller slows its part
    /// of the step further where that would move the tip too far
    /// ([`StiffnessTask::step_budget`]).
    pub fn drift(
        &self,
        arm: &ArmGeometry,
        model: Model,
        pose: &mut ArmPose,
        step: &DriftStep<'_>,
    ) -> Result<(DVector<f64>, f64)> {
        let DriftStep {
            stiffness,
            tendon,
            tracking,
            dt,
        } = *step;
        let n = arm.n_stiffness();
        let StiffnessResiduals {
            residuals,
            by_stiffness,
        } = self.residuals(arm, stiffness, tendon, model, pose)?;
        let error = self.error(&residuals);
        let gain = self.gain.min(0.1 / dt);
        let still = DVector::zeros(n);
        if gain == 0.0 {
            return Ok((still, error));
        }
        // The tracking's null-space projector.
        let svd = tracking.clone().svd(false, true);
        let largest = svd.singular_values.max();
        let mut projector = DMatrix::identity(n, n);
        if let Some(v_t) = &svd.v_t {
            for (i, &sigma) in svd.singular_values.iter().enumerate() {
                if sigma > 1e-12 * largest {
                    let row = v_t.row(i).transpose();
                    projector -= &row * row.transpose();
                }
            }
        }
        let weights =
            DVector::from_iterator(self.weights.len(), self.weights.iter().map(|w| w.sqrt()));
        let reduced = DMatrix::from_fn(residuals.len(), n, |j, w| {
            weights[j] * by_stiffness.row(j).dot(&projector.column(w).transpose())
        });
        let gram = &reduced * reduced.transpose();
        let scale = gram.diagonal().max();
        if scale.is_nan() || scale <= 0.0 {
            return Ok((still, error)); // no freedom moves the stiffness
        }
        // lambda = 0.02 of the largest row's norm, as the position task's damping.
        let damping = DEFAULT_DAMPING * DEFAULT_DAMPING * scale;
        let wanted = residuals.component_mul(&weights) * -gain;
        let Some(factor) =
            (gram + DMatrix::identity(residuals.len(), residuals.len()) * damping).cholesky()
        else {
            return Ok((still, error));
        };
        Ok((reduced.transpose() * factor.solve(&wanted), error))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::derivatives::{position_jacobian, PositionJacobian};
    use crate::test_support::{hardware_arm, Rng};

    /// The drift leaves the tip still to first order (`J kdot = 0`) and, to first order,
    /// closes every residual it can at `gain` where the freedom suffices (one direction, far
    /// from the bounds): `R kdot = -gain r` up to the damping.
    #[test]
    fn the_drift_is_silent_to_the_tip_and_closes_the_residual() {
        let arm = hardware_arm(3);
        let model = Model::exact();
        let mut rng = Rng(61);
        for trial in 0..10 {
            let stiffness: Vec<f64> = (0..18).map(|_| rng.uniform(0.5, 1.5)).collect();
            let tendon = rng.uniform(55.0, 80.0);
            let hold = if trial % 2 == 0 {
                TendonHold::Length
            } else {
                TendonHold::Force
            };
            let task = StiffnessTask {
                directions: vec![Vector3::new(0.6, 0.0, 0.8)],
                values: vec![rng.uniform(0.2, 5.0)],
                weights: vec![1.0],
                gain: 2.0,
                hold,
                shaping_tolerance: 0.01,
            };
            task.validate(model, 3).unwrap();
            let mut pose = ArmPose::new(&arm);
            let mut work = PositionJacobian::new(&arm);
            let tracking = position_jacobian(
                &Configuration::new(&arm, &stiffness, tendon, model),
                &mut pose,
                &mut work,
                false,
            )
            .unwrap();
            let step = DriftStep {
                stiffness: &stiffness,
                tendon,
                tracking: &tracking,
                dt: 0.001,
            };
            let (drift, error) = task.drift(&arm, model, &mut pose, &step).unwrap();
            let residuals = task
                .residuals(&arm, &stiffness, tendon, model, &mut pose)
                .unwrap();
            assert!((error - residuals.residuals[0].abs()).abs() < 1e-15);
            let moved = &tracking * &drift;
            assert!(
                moved.norm() < 1e-9 * tracking.norm() * drift.norm(),
                "{trial}: J kdot = {moved}"
            );
            let closing = (&residuals.by_stiffness * &drift)[0];
            let wanted = -task.gain * residuals.residuals[0];
            // Damping 0.02^2 of the squared row norm: within 0.05% of the wish.
            assert!(
                (closing - wanted).abs() <= 5e-4 * wanted.abs(),
                "{trial}: {closing} vs {wanted}"
            );
        }
    }

    #[test]
    fn goals_are_checked() {
        let model = Model::exact();
        let good = StiffnessTask {
            directions: vec![Vector3::x()],
            values: vec![1.0],
            weights: vec![1.0],
            gain: 1.0,
            hold: TendonHold::Length,
            shaping_tolerance: 0.01,
        };
        assert!(good.validate(model, 2).is_ok());
        let argument = |task: StiffnessTask, model: Model, n: usize| match task
            .validate(model, n)
            .unwrap_err()
        {
            Error::InvalidArgument { argument, .. }
            | Error::InvalidOption { argument, .. }
            | Error::InvalidValue { argument, .. } => argument,
            other => panic!("{other:?}"),
        };
        assert_eq!(argument(good.clone(), model, 1), "stiffness_goal");
        // The paper's lengths have no tip stiffness: the model is what to change.
        assert_eq!(argument(good.clone(), Model::paper(), 2), "model");
        let mut bad = good.clone();
        bad.values = vec![0.0];
        assert_eq!(argument(bad, model, 2), "stiffness_goal");
        let mut bad = good.clone();
        bad.directions = vec![Vector3::new(1.0, 1.0, 0.0)];
        assert_eq!(argument(bad, model, 2), "stiffness_goal");
        let mut bad = good.clone();
        bad.weights = vec![0.0];
        assert_eq!(argument(bad, model, 2), "stiffness_weights");
        let mut bad = good.clone();
        bad.gain = f64::NAN;
        assert_eq!(argument(bad, model, 2), "stiffness_gain");
        let mut bad = good;
        bad.shaping_tolerance = 0.0;
        assert_eq!(argument(bad, model, 2), "shaping_tol");
    }
}
