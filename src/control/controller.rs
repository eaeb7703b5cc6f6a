//! The stiffness controller (paper Sec. IV, Eq. 20-21) and its multi-segment extension.
//!
//! One segment (the paper's case): the tendon is set to `|p_des|`, so the segment length is
//! fixed, and `Kdot` is chosen so that `M Kdot` matches `gain (xi - xi_des)` (Eq. 27). Then the
//! tip moves as `dxi/dt = -A^-1 M Kdot = -gain A^-1 (xi - xi_des)` (Eq. 26), and
//! `V = |xi - xi_des|^2` (Eq. 22) decreases because `A` is positive definite (Eq. 29-30).
//!
//! Several segments (beyond the paper): `Kdot` (and optionally the tendon rate) is chosen so
//! that the whole-arm Jacobian's predicted tip velocity matches `-gain (P - P_des)`. The
//! convergence there is local, not guaranteed like Lemma 4.1.

use nalgebra::{DMatrix, DVector, Matrix2, Vector2, Vector3};

use super::rates::{
    solve_rates, ControlMethod, RateBox, RateFit, RateGoal, BOUND_HORIZON, DEFAULT_DAMPING,
};
use super::shaping::{DriftStep, StiffnessTask};
use crate::derivatives::{
    control_matrix, plate_limit_margins, position_jacobian, PositionJacobian,
};
use crate::error::{Error, Result};
use crate::kinematics::{forward, ArmPose};
use crate::model::validate::{
    check_bounds, check_finite_non_negative, check_finite_positive, spring_label,
};
use crate::model::{length_of, ArmGeometry, Model, Quantity};

/// How fast a step may change a spring's stiffness.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RateLimit {
    /// [`auto_rate_limit`]: the widest spring range `max(k_max - k_min)` per second (and, with
    /// `tendon_limits`, the tendon its range per second).
    Auto,
    /// No limit beyond reaching the bounds within one step (Eq. 20-21 as the paper states
    /// them; the tendon, when it moves, is unlimited too).
    Unlimited,
    /// `|dk_v/dt| <= value`, N/mm/s (the tendon, when it moves, its range per second).
    PerSecond(f64),
}

impl std::str::FromStr for RateLimit {
    type Err = Error;
    fn from_str(text: &str) -> Result<Self> {
        match text {
            "auto" => Ok(RateLimit::Auto),
            other => Err(Error::InvalidOption {
                argument: "rate_limit",
                message: format!("got '{other}', allowed: 'auto', a rate in N/mm/s, or None"),
            }),
        }
    }
}

/// The default rate limit (N/mm/s) of springs with bounds `k_min..k_max`: any spring can
/// cross the widest range in one second. Finite and continuous in time, so a step's change is
/// at most `rate * dt` and runs at different `dt` follow the same law; a spring whose
/// stiffness jumps across its range in one 10 ms step is no physical spring.
pub fn auto_rate_limit(k_min: &[f64], k_max: &[f64]) -> f64 {
    k_min
        .iter()
        .zip(k_max)
        .map(|(lo, hi)| hi - lo)
        .fold(0.0, f64::max)
}

/// Controller parameters, validated by [`StiffnessController::new`].
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerSettings {
    /// How `Kdot` is chosen.
    pub method: ControlMethod,
    /// One segment: N/(mm s), `M Kdot = gain (xi - xi_des)`. Several: 1/s, the target tip
    /// velocity is `-gain (P - P_des)`.
    pub gain: f64,
    /// Largest `|dk_v/dt|`.
    pub rate_limit: RateLimit,
    /// Damped least squares: `lambda = damping * sigma_max` of the rate-scaled Jacobian (or
    /// `M`) is added as `lambda^2 |x|^2` to each step's fit (dimensionless, >= 0). `None`:
    /// 0 for one segment (Eq. 27 exactly), [`DEFAULT_DAMPING`] for several.
    pub damping: Option<f64>,
    /// Rate (1/s) at which each ring's spread around its mean is pulled out, within what the
    /// tracking leaves free (the null space of `M`); 0 for the plain controller.
    pub uniformity: f64,
    /// Per-spring bounds, `n_segments * n_springs` values each, N/mm.
    pub k_min: Vec<f64>,
    /// Upper bounds, as `k_min`.
    pub k_max: Vec<f64>,
    /// Several segments: the tendon moves within these bounds (mm) when given.
    pub tendon_limits: Option<(f64, f64)>,
    /// The model the position task (and a simulation's plant) uses: the paper's
    /// (`Model::paper()`) or the exact one.
    pub model: Model,
    /// A tip-stiffness goal pursued in the position task's freedom, if any; it
    /// needs the exact lengths.
    pub stiffness_task: Option<StiffnessTask>,
}

/// The chosen rates of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInfo {
    /// Tendon rate, mm/s (0 unless the tendon moves).
    pub tendon_rate: f64,
    /// End-effector position at this step, mm.
    pub position: Vector3<f64>,
    /// `|P - P_des|`, mm.
    pub error: f64,
    /// Whether any spring sits on a stiffness or rate bound of this step.
    pub bound_active: bool,
    /// With a stiffness task, the largest `|ln(u^T K_tip u / s)|` over its weighted directions
    /// at this step's stiffness.
    pub stiffness_error: Option<f64>,
}

/// Working memory of the controller, reused across steps.
pub struct ControlScratch {
    /// The pose of the last step.
    pub pose: ArmPose,
    jacobian: PositionJacobian,
    /// The exact equilibrium a stiffness task evaluates the tip stiffness at.
    shaping: ArmPose,
}

/// A moving tendon stays below this fraction of the rest lengths' sum: at the sum every
/// segment is slack at its rest length and stiffness has no authority over the tip.
const SLACK_FRACTION: f64 = 0.999;

/// The tendon is kept this fraction above Eq. 18's shortest tendon for the stiffness.
const ADMISSIBLE_MARGIN: f64 = 0.01;

/// The state a step starts from.
struct StepState<'a> {
    stiffness: &'a [f64],
    tendon: f64,
    target: &'a Vector3<f64>,
    dt: f64,
    /// A measured tip position (mm) to feed back in place of the model's.
    measured: Option<&'a Vector3<f64>>,
}

/// Which segments of `pose` a plate limit holds.
fn limited(pose: &ArmPose) -> Vec<bool> {
    pose.segments.iter().map(|s| s.at_limit).collect()
}

/// The stiffness controller of one arm.
#[derive(Debug, Clone)]
pub struct StiffnessController {
    arm: ArmGeometry,
    settings: ControllerSettings,
    /// The resolved rate limit, N/mm/s (`None`: unlimited).
    rate_limit: Option<f64>,
    /// The resolved tendon rate limit, mm/s (`None`: unlimited or a fixed tendon).
    tendon_rate_limit: Option<f64>,
    /// The resolved damping.
    damping: f64,
}

impl StiffnessController {
    /// A controller of `arm` with validated `settings`.
    pub fn new(arm: ArmGeometry, settings: ControllerSettings) -> Result<Self> {
        settings
            .model
            .supports(Quantity::Controller, arm.is_linear(), false)?;
        let n = arm.n_stiffness();
        for (argument, bounds) in [("k_min", &settings.k_min), ("k_max", &settings.k_max)] {
            if bounds.len() != n {
                return Err(Error::InvalidArgument {
                    argument,
                    message: format!("got {} values, expected {n} (one per spring)", bounds.len()),
                });
            }
        }
        check_bounds(arm.n_springs(), &settings.k_min, &settings.k_max)?;
        check_finite_positive("gain", settings.gain, "finite and > 0")?;
        let rate_limit = match settings.rate_limit {
            RateLimit::Auto => Some(auto_rate_limit(&settings.k_min, &settings.k_max)),
            RateLimit::Unlimited => None,
            RateLimit::PerSecond(rate) => {
                check_finite_positive("rate_limit", rate, "finite and > 0 N/mm/s, 'auto' or None")?;
                Some(rate)
            }
        }
        // k_min == k_max everywhere: nothing moves, and a zero limit would only divide by 0.
        .filter(|&rate| rate > 0.0);
        let damping = match settings.damping {
            Some(value) => {
                // Beyond 1e6 the step is ~0 in every direction (lambda^2 overflows near 1e154).
                if !(0.0..=1e6).contains(&value) {
                    return Err(Error::invalid(
                        "damping",
                        "",
                        value,
                        "0 <= damping <= 1e6, or None",
                    ));
                }
                value
            }
            None if arm.n_segments() == 1 => 0.0,
            None => DEFAULT_DAMPING,
        };
        check_finite_non_negative(
            "uniformity",
            "",
            settings.uniformity,
            "finite and >= 0 (1/s)",
        )?;
        if let Some((lo, hi)) = settings.tendon_limits {
            check_finite_positive("tendon_limits", lo, "0 < low <= high mm")?;
            if !(hi.is_finite() && hi >= lo) {
                return Err(Error::invalid(
                    "tendon_limits",
                    "high",
                    hi,
                    format!(">= low ({lo} mm)"),
                ));
            }
        }
        if settings.method == ControlMethod::Lyapunov && arm.n_segments() > 1 {
            // Its guarantee (Eq. 31) rests on one segment's V = |xi - xi_des|^2 (Eq. 22); on
            // several it would silently be the plain QP.
            return Err(Error::InvalidOption {
                argument: "method",
                message: format!(
                    "'lyapunov' needs one segment (its descent function is Eq. 22's, of one \
                     segment's xi); this arm has {}: use 'qp' or 'pinv'",
                    arm.n_segments()
                ),
            });
        }
        if let Some(task) = &settings.stiffness_task {
            task.validate(settings.model, arm.n_segments())?;
        }
        let tendon_rate_limit = match (settings.tendon_limits, rate_limit) {
            (Some((lo, hi)), Some(_)) if arm.n_segments() > 1 && hi > lo => Some(hi - lo),
            _ => None,
        };
        Ok(StiffnessController {
            arm,
            settings,
            rate_limit,
            tendon_rate_limit,
            damping,
        })
    }

    /// The rate limit in force, N/mm/s (`None`: unlimited).
    pub fn rate_limit(&self) -> Option<f64> {
        self.rate_limit
    }

    /// The tendon's rate limit in force, mm/s (`None`: unlimited, or the tendon is fixed).
    pub fn tendon_rate_limit(&self) -> Option<f64> {
        self.tendon_rate_limit
    }

    /// The damping in force (see [`ControllerSettings::damping`]).
    pub fn damping(&self) -> f64 {
        self.damping
    }

    fn rate_fit(&self) -> RateFit {
        RateFit {
            method: self.settings.method,
            damping: self.damping,
            springs: self.arm.n_stiffness(),
        }
    }

    /// The arm it controls.
    pub fn arm(&self) -> &ArmGeometry {
        &self.arm
    }

    /// Its settings.
    pub fn settings(&self) -> &ControllerSettings {
        &self.settings
    }

    /// Working memory for [`StiffnessController::step`].
    pub fn new_scratch(&self) -> ControlScratch {
        ControlScratch {
            pose: ArmPose::new(&self.arm),
            jacobian: PositionJacobian::new(&self.arm),
            shaping: ArmPose::new(&self.arm),
        }
    }

    /// Whether the tendon is a control variable (several segments with `tendon_limits`).
    pub fn moves_tendon(&self) -> bool {
        self.arm.n_segments() > 1 && self.settings.tendon_limits.is_some()
    }

    /// The tendon length a step runs at: for one segment the length of the chord that puts the
    /// top plate's face at the target (`|p_des|` for a thin plate, Sec. IV), else `tendon`.
    pub fn tendon_for(&self, target: &Vector3<f64>, tendon: f64) -> f64 {
        if self.arm.n_segments() == 1 {
            length_of(&self.chord_target(target))
        } else {
            tendon
        }
    }

    /// One segment: the chord tip (bottom-plate centre to the top plate's spring face) whose
    /// plate face is at `target`; the target itself for a thin plate. Validated targets always
    /// have one.
    pub fn chord_target(&self, target: &Vector3<f64>) -> Vector3<f64> {
        self.arm.segments()[0]
            .chord_for_face(*target)
            .unwrap_or(*target)
    }

    /// Check a target (mm): finite, and for one segment above the base with a pose that reaches it.
    pub fn validate_target(&self, target: &Vector3<f64>) -> Result<()> {
        for (axis, &value) in ["x", "y", "z"].iter().zip(target.iter()) {
            if !value.is_finite() {
                return Err(Error::invalid("target", *axis, value, "finite (mm)"));
            }
        }
        if !length_of(target).is_finite() {
            return Err(Error::invalid(
                "target",
                "",
                length_of(target),
                "a finite distance from the base (mm)",
            ));
        }
        if self.arm.n_segments() == 1 && target.z <= 0.0 {
            return Err(Error::invalid(
                "target",
                "z",
                target.z,
                "> 0 mm (the tip of one segment stays above its base)",
            ));
        }
        if self.arm.n_segments() == 1 && self.arm.segments()[0].chord_for_face(*target).is_none() {
            return Err(Error::Unreachable(format!(
                "no pose of positive length puts the {} mm thick top plate's face at {:?} mm",
                self.arm.segments()[0].plate_thickness,
                target.as_slice()
            )));
        }
        Ok(())
    }

    /// Check that `stiffness` lies within the bounds (to a relative 1e-12).
    pub fn validate_stiffness(&self, argument: &'static str, stiffness: &[f64]) -> Result<()> {
        self.arm.validate_stiffness(stiffness)?;
        for (i, &k) in stiffness.iter().enumerate() {
            let (lo, hi) = (self.settings.k_min[i], self.settings.k_max[i]);
            if k < lo * (1.0 - 1e-12) || k > hi * (1.0 + 1e-12) {
                return Err(Error::invalid(
                    argument,
                    spring_label(i, self.arm.n_springs()),
                    k,
                    format!("within [k_min, k_max] = [{lo}, {hi}] N/mm"),
                ));
            }
        }
        Ok(())
    }

    /// The per-spring box on `Kdot` for a step of `dt` seconds: the stiffness bounds reached in
    /// `dt` within the rate limit. Contains 0 whenever the stiffness is within its bounds.
    fn rate_box(&self, stiffness: &[f64], dt: f64) -> RateBox {
        let mut bounds =
            RateBox::with_capacity(stiffness.len() + 1, self.uniformity_drift(stiffness, dt));
        for (i, &k) in stiffness.iter().enumerate() {
            let range = (k, self.settings.k_min[i], self.settings.k_max[i]);
            bounds.push(range, dt, self.rate_limit);
        }
        bounds
    }

    /// The null-space drift `z = -uniformity (K - mean(K))`, ring by ring.
    /// The rate is at most `0.1 / dt`, a guard on the discretisation only: in continuous time
    /// the null-space drift moves the tip not at all, but each step of it does by
    /// `O(dt^2 |drift|^2)`, and faster drifts stalled 13 of 15 three-segment runs at
    /// `uniformity = 300`, `dt = 0.01` (explicit Euler on `dK/dt = -u (K - mean)` also steps
    /// past the mean for `u dt > 1`).
    fn uniformity_drift(&self, stiffness: &[f64], dt: f64) -> DVector<f64> {
        let m = self.arm.n_springs();
        let mut z = DVector::zeros(stiffness.len());
        let uniformity = self.settings.uniformity.min(0.1 / dt);
        if uniformity > 0.0 {
            for (ring, drift) in stiffness
                .chunks_exact(m)
                .zip(z.as_mut_slice().chunks_exact_mut(m))
            {
                let mean = ring.iter().sum::<f64>() / m as f64;
                for (slot, &k) in drift.iter_mut().zip(ring) {
                    *slot = -uniformity * (k - mean);
                }
            }
        }
        z
    }

    /// One control step: writes `Kdot` (N/mm/s, `n_segments * n_springs`) into `rate`.
    ///
    /// `tendon` (mm) is used by arms of several segments; one segment runs at `|target|`.
    /// `dt` (s) is the step the rate will be applied for, which sets how far the stiffness
    /// bounds are.
    pub fn step(
        &self,
        scratch: &mut ControlScratch,
        stiffness: &[f64],
        tendon: f64,
        target: &Vector3<f64>,
        dt: f64,
        rate: &mut [f64],
    ) -> Result<StepInfo> {
        self.step_measured(scratch, stiffness, tendon, target, dt, None, rate)
    }

    /// [`StiffnessController::step`] fed back from `measured`, a measured tip position (mm,
    /// e.g. motion capture), where given: the error it closes is `measured - target`, while
    /// the model at `stiffness` still supplies the control matrix (Eq. 19) or Jacobian.
    /// [`StepInfo`]'s position and error are then the measured ones.
    #[allow(clippy::too_many_arguments)]
    pub fn step_measured(
        &self,
        scratch: &mut ControlScratch,
        stiffness: &[f64],
        tendon: f64,
        target: &Vector3<f64>,
        dt: f64,
        measured: Option<&Vector3<f64>>,
        rate: &mut [f64],
    ) -> Result<StepInfo> {
        check_finite_positive("dt", dt, "finite and > 0 s")?;
        self.validate_target(target)?;
        self.validate_stiffness("stiffness", stiffness)?;
        if let Some(position) = measured {
            if let Some(bad) = position.iter().find(|v| !v.is_finite()) {
                return Err(Error::invalid(
                    "measured_position",
                    "",
                    *bad,
                    "finite coordinates, mm",
                ));
            }
        }
        let state = StepState {
            stiffness,
            tendon: self.tendon_for(target, tendon),
            target,
            dt,
            measured,
        };
        let bounds = self.rate_box(stiffness, dt);

        let (info, tendon_rate) = if self.arm.n_segments() == 1 {
            (
                self.single_segment(scratch, &state, bounds.clone(), rate)?,
                0.0,
            )
        } else {
            self.whole_arm(scratch, &state, bounds.clone(), rate)?
        };
        // Interior-point solutions stop within ~1e-8 of an active bound: count those as on it.
        let bound_active = rate.iter().enumerate().any(|(i, &r)| {
            let (lo, hi) = (bounds.lower[i], bounds.upper[i]);
            let slack = 1e-6 * (hi - lo).max(f64::MIN_POSITIVE);
            lo == hi || r <= lo + slack || r >= hi - slack
        });
        Ok(StepInfo {
            tendon_rate,
            bound_active,
            ..info
        })
    }

    fn single_segment(
        &self,
        scratch: &mut ControlScratch,
        state: &StepState<'_>,
        bounds: RateBox,
        rate: &mut [f64],
    ) -> Result<StepInfo> {
        let StepState {
            stiffness,
            tendon,
            target,
            ..
        } = *state;
        let pose = &mut scratch.pose;
        forward(&self.arm, stiffness, tendon, self.settings.model, pose)?;
        let m = self.arm.n_springs();
        let segment = pose.segments[0];
        let chord = self.chord_target(target);
        let (position, xi) = match state.measured {
            // The measured face's chord, as the target's (a thick plate).
            Some(&measured) => {
                let measured_chord = self.chord_target(&measured);
                (measured, Vector2::new(measured_chord.x, measured_chord.y))
            }
            None => (pose.tip().origin, segment.xi()),
        };
        let residual = xi - Vector2::new(chord.x, chord.y);
        let info = StepInfo {
            tendon_rate: 0.0,
            position,
            error: (position - target).norm(),
            bound_active: false,
            stiffness_error: None,
        };
        let mut control = vec![0.0; 2 * m];
        control_matrix(
            &self.arm.segments()[0],
            self.arm.directions(0),
            &segment,
            &mut control,
        );
        let control = DMatrix::from_row_slice(2, m, &control);
        let wanted = residual * self.settings.gain;
        let weight = match self.settings.method {
            ControlMethod::Lyapunov => pose.sums[0]
                .a
                .try_inverse()
                .ok_or_else(|| Error::Solver("A is not invertible for this stiffness".into()))?,
            _ => Matrix2::identity(),
        };
        let weight = DMatrix::from_column_slice(2, 2, weight.as_slice());
        let wanted = DVector::from_column_slice(wanted.as_slice());
        let goal = RateGoal {
            jac: &control,
            weight: &weight,
            wanted: &wanted,
            barrier: None,
        };
        solve_rates(self.rate_fit(), &goal, &bounds, rate)?;
        Ok(info)
    }

    fn whole_arm(
        &self,
        scratch: &mut ControlScratch,
        state: &StepState<'_>,
        mut bounds: RateBox,
        rate: &mut [f64],
    ) -> Result<(StepInfo, f64)> {
        let StepState {
            stiffness,
            tendon,
            target,
            dt,
            ..
        } = *state;
        let n = self.arm.n_stiffness();
        let moves = self.moves_tendon();
        let jac = position_jacobian(
            &self.arm,
            stiffness,
            tendon,
            self.settings.model,
            &mut scratch.pose,
            &mut scratch.jacobian,
            moves,
        )?;
        let columns = jac.ncols();
        let position = state
            .measured
            .copied()
            .unwrap_or_else(|| scratch.pose.tip().origin);
        let springs = jac.columns(0, n).into_owned();
        let shaping = self.shape(&mut scratch.shaping, state, &springs)?;
        let info = StepInfo {
            tendon_rate: 0.0,
            position,
            error: (position - target).norm(),
            bound_active: false,
            stiffness_error: shaping.as_ref().map(|(_, error)| *error),
        };
        // Target velocity -gain (P - P_des): the residual to match is J x - (-gain e).
        let wanted =
            DVector::from_column_slice((-(position - target) * self.settings.gain).as_slice());
        if moves {
            let (t_lo, t_hi) = self.settings.tendon_limits.expect("moves_tendon");
            // Above the rest lengths' sum every segment is slack and stiffness has no
            // authority; what Eq. 18 admits below is kept by the barrier's tendon row.
            let slack = self
                .arm
                .segments()
                .iter()
                .map(|s| s.rest_length)
                .sum::<f64>();
            bounds.push(
                (tendon, t_lo, t_hi.min(SLACK_FRACTION * slack).max(tendon)),
                dt,
                self.tendon_rate_limit,
            );
            bounds.drift = std::mem::replace(&mut bounds.drift, DVector::zeros(0)).push(0.0);
            if let (Some(tendon), Some(spring)) = (self.tendon_rate_limit, self.rate_limit) {
                bounds.scale[n] = tendon / spring;
            }
        }
        let mut x = vec![0.0; columns];
        let (rows, floors) = self.barrier(&scratch.pose, &scratch.jacobian, (tendon, moves), dt);
        let goal = RateGoal {
            jac: &jac,
            weight: &DMatrix::identity(3, 3),
            wanted: &wanted,
            barrier: Some((&rows, &floors)),
        };
        match shaping {
            Some((drift, error)) => {
                self.shaped_rates(scratch, state, &goal, bounds, (&drift, error), &mut x)?;
            }
            None => solve_rates(self.rate_fit(), &goal, &bounds, &mut x)?,
        }
        rate.copy_from_slice(&x[..n]);
        Ok((info, if moves { x[n] } else { 0.0 }))
    }

    /// With a stiffness task, its drift within the null space of `tracking` (the position
    /// task's Jacobian in the springs) and its error.
    fn shape(
        &self,
        pose: &mut ArmPose,
        state: &StepState<'_>,
        tracking: &DMatrix<f64>,
    ) -> Result<Option<(DVector<f64>, f64)>> {
        let Some(task) = &self.settings.stiffness_task else {
            return Ok(None);
        };
        let step = DriftStep {
            stiffness: state.stiffness,
            tendon: state.tendon,
            tracking,
            dt: state.dt,
        };
        let (drift, error) = task.drift(&self.arm, self.settings.model, pose, &step)?;
        Ok(Some((drift, error)))
    }

    /// The rates with a stiffness task's `drift` added to the step's (its first `n` entries,
    /// the springs'), its part of the step slowed until it moves the tip at most
    /// [`StiffnessTask::step_budget`] further from the Jacobian's prediction than the step
    /// without it does. The part is `y = x1 - x0`, the difference of the rate fits with and
    /// without the drift; both fits hold the bounds, the barrier and the predicted tip
    /// velocity, so every `x0 + s y` with `0 <= s <= 1` does too, and its extra motion grows as
    /// `s^2` (`y` is in the tracking's null space). Slowing the drift itself instead did
    /// nothing where the rate box clipped it, and dropped the task. Without the drift if four
    /// tries do not get there.
    fn shaped_rates(
        &self,
        scratch: &mut ControlScratch,
        state: &StepState<'_>,
        goal: &RateGoal<'_>,
        mut bounds: RateBox,
        (drift, error): (&DVector<f64>, f64),
        x: &mut [f64],
    ) -> Result<()> {
        let task = self
            .settings
            .stiffness_task
            .as_ref()
            .expect("a stiffness task");
        let budget = task.step_budget(self.settings.gain, state.dt);
        let mut plain = vec![0.0; x.len()];
        solve_rates(self.rate_fit(), goal, &bounds, &mut plain)?;
        for (slot, value) in bounds.drift.iter_mut().zip(drift.iter()) {
            *slot += value;
        }
        solve_rates(self.rate_fit(), goal, &bounds, x)?;
        let part: Vec<f64> = x.iter().zip(&plain).map(|(a, b)| a - b).collect();
        let Some(without) = self.off_prediction(scratch, state, goal, &plain) else {
            x.copy_from_slice(&plain);
            return Ok(());
        };
        let limited_without = limited(&scratch.shaping);
        let mut scale = 1.0;
        for attempt in 0..4 {
            for ((slot, &base), &extra) in x.iter_mut().zip(&plain).zip(&part) {
                *slot = base + scale * extra;
            }
            let beyond = self
                .off_prediction(scratch, state, goal, x)
                .map_or(f64::INFINITY, |off| (off - without).norm());
            // The drift may put a segment on its plate limit only where that helps: `K_tip`
            // jumps there (the limit takes a motion away), and the task, following the
            // derivative of the active set it is in, does not come back from a worse one (a
            // run stalled 10x further from its goal than it had been).
            let lands = limited(&scratch.shaping)
                .iter()
                .zip(&limited_without)
                .any(|(&with, &without)| with && !without)
                && !self.landing_helps(task, &mut scratch.shaping, state, x, error);
            if beyond <= budget && !lands {
                return Ok(());
            }
            if attempt == 3 || !beyond.is_finite() {
                break;
            }
            scale *= if lands {
                0.5
            } else {
                0.9 * (budget / beyond).sqrt().min(1.0)
            };
        }
        x.copy_from_slice(&plain);
        Ok(())
    }

    /// The stiffness (within the bounds) and tendon length after a step of rates `x`.
    fn stepped(&self, state: &StepState<'_>, x: &[f64]) -> (Vec<f64>, f64) {
        let n = self.arm.n_stiffness();
        let stiffness = (0..n)
            .map(|i| {
                (state.stiffness[i] + state.dt * x[i])
                    .clamp(self.settings.k_min[i], self.settings.k_max[i])
            })
            .collect();
        (
            stiffness,
            state.tendon + x.get(n).map_or(0.0, |rate| state.dt * rate),
        )
    }

    /// Whether the stiffness error after a step of rates `x` is below `error`, the step's (the
    /// equilibrium there into `pose`, a scratch the next trial overwrites).
    fn landing_helps(
        &self,
        task: &StiffnessTask,
        pose: &mut ArmPose,
        state: &StepState<'_>,
        x: &[f64],
        error: f64,
    ) -> bool {
        let (stiffness, tendon) = self.stepped(state, x);
        task.residuals(&self.arm, &stiffness, tendon, self.settings.model, pose)
            .is_ok_and(|after| task.error(&after.residuals) < error)
    }

    /// How far a step of rates `x` moves the tip from the Jacobian's prediction, `P(k + dt x)
    /// - P(k) - dt J x` (mm), or None where the model has no pose there.
    fn off_prediction(
        &self,
        scratch: &mut ControlScratch,
        state: &StepState<'_>,
        goal: &RateGoal<'_>,
        x: &[f64],
    ) -> Option<Vector3<f64>> {
        let (stiffness, tendon) = self.stepped(state, x);
        let predicted = goal.jac * DVector::from_column_slice(x) * state.dt;
        let origin = scratch.pose.tip().origin;
        forward(
            &self.arm,
            &stiffness,
            tendon,
            self.settings.model,
            &mut scratch.shaping,
        )
        .ok()?;
        let off = scratch.shaping.tip().origin - origin - predicted;
        Some(Vector3::new(off[0], off[1], off[2]))
    }

    /// The barrier of several segments: rows `G` and floors `h` of `G x >= h`, one per free
    /// segment's margin `g` to its plate-collision limit (Eq. 3) and one for the tendon's
    /// margin to Eq. 18's shortest tendon, each `dg/dt >= -g / horizon`: a margin may close at
    /// most at the rate that closes it within the horizon (the stiffness bounds'
    /// [`BOUND_HORIZON`] rule), so the limit is neared exponentially and the law stays
    /// continuous. On a plate limit the arm's Jacobian changes abruptly, and a law that steps
    /// onto it and off again chatters; below the shortest tendon there is no pose at all. A
    /// segment already held by its limit is left out (it slides along it).
    fn barrier(
        &self,
        pose: &ArmPose,
        jacobian: &PositionJacobian,
        (tendon, with_tendon): (f64, bool),
        dt: f64,
    ) -> (DMatrix<f64>, Vec<f64>) {
        let (margins, gradient) = plate_limit_margins(&self.arm, pose, jacobian, with_tendon);
        let horizon = match self.rate_limit {
            Some(rate) => {
                BOUND_HORIZON * auto_rate_limit(&self.settings.k_min, &self.settings.k_max) / rate
            }
            None => dt,
        };
        let free: Vec<usize> = (0..margins.len())
            .filter(|&i| !pose.segments[i].at_limit && gradient.row(i).iter().any(|&g| g != 0.0))
            .collect();
        let mut rows = gradient.select_rows(&free).insert_row(free.len(), 0.0);
        let mut floors: Vec<f64> = free.iter().map(|&i| -margins[i] / horizon).collect();
        // Eq. 18: l_t > shortest(K) = sum l0 - m C, m = min_i l0_i K_i, C = sum_j 1/K_j, with
        // K_i the ring's sum (paper lengths, the controller's model). Keep
        // g = l_t - (1 + ADMISSIBLE_MARGIN) shortest(K) from closing faster than g / horizon.
        let rest: Vec<f64> = self.arm.segments().iter().map(|s| s.rest_length).collect();
        let axial = pose.axial_stiffness();
        let shortest = crate::paper::shortest_tendon(rest.iter().copied(), axial);
        let (weakest, least) = (0..axial.len())
            .map(|i| (i, rest[i] * axial[i]))
            .fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a });
        let compliance: f64 = axial.iter().map(|k| 1.0 / k).sum();
        let factor = 1.0 + ADMISSIBLE_MARGIN;
        let row = rows.nrows() - 1;
        let m = self.arm.n_springs();
        for j in 0..axial.len() {
            let through_min = if j == weakest {
                rest[j] * compliance
            } else {
                0.0
            };
            // d shortest / dK_j, and dK_j/dk_jv = 1.
            let slope = -through_min + least / (axial[j] * axial[j]);
            for v in 0..m {
                rows[(row, j * m + v)] = -factor * slope;
            }
        }
        if with_tendon {
            rows[(row, axial.len() * m)] = 1.0;
        }
        floors.push(-(tendon - factor * shortest).max(0.0) / horizon);
        (rows, floors)
    }
}
