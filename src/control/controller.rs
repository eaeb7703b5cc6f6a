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

use crate::model::Configuration;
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
    ///
    /// One segment of the paper's hardware arm driven to a target by Eq. 21 (`qp`), its
    /// steps integrated explicitly; each step keeps the stiffness within its bounds.
    ///
    /// ```
    /// use nalgebra::Vector3;
    /// use stiffarm::control::{ControlMethod, ControllerSettings, RateLimit, StiffnessController};
    /// use stiffarm::{ArmGeometry, Model};
    ///
    /// let arm = ArmGeometry::new(6, &[31.0], &[25.0], &[63.0]).unwrap();
    /// let settings = ControllerSettings {
    ///     method: ControlMethod::Qp,
    ///     gain: 5.0,
    ///     rate_limit: RateLimit::Auto,
    ///     damping: None,
    ///     uniformity: 0.0,
    ///     k_min: vec![0.1; 6],
    ///     k_max: vec![2.0; 6],
    ///     tendon_limits: None,
    ///     model: Model::paper(),
    ///     stiffness_task: None,
    /// };
    /// let controller = StiffnessController::new(arm, settings).unwrap();
    /// assert_eq!(controller.rate_limit(), Some(1.9)); // the widest range per second
    ///
    /// let target = Vector3::new(2.0, 1.0, 24.0); // mm; one segment runs at |target|
    /// let (mut stiffness, mut rate, dt) = (vec![1.0; 6], vec![0.0; 6], 0.01);
    /// let mut scratch = controller.new_scratch();
    /// let start = controller
    ///     .step(&mut scratch, &stiffness, 0.0, &target, dt, None, &mut rate)
    ///     .unwrap();
    /// let mut error = start.error;
    /// for _ in 0..300 {
    ///     let info = controller
    ///         .step(&mut scratch, &stiffness, 0.0, &target, dt, None, &mut rate)
    ///         .unwrap();
    ///     error = info.error;
    ///     for (k, r) in stiffness.iter_mut().zip(&rate) {
    ///         *k += dt * r;
    ///     }
    ///     assert!(stiffness.iter().all(|&k| (0.1..=2.0).contains(&k)));
    /// }
    /// assert!(error < 0.1 * start.error, "{} -> {error} mm", start.error);
    /// ```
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
    /// bounds are. Fed back from `measured`, a measured tip position (mm, e.g. motion
    /// capture), where given: the error it closes is `measured - target`, while the model at
    /// `stiffness` still supplies the control matrix (Eq. 19) or Jacobian. [`StepInfo`]'s
    /// position and error are then the measured ones.
    #[allow(clippy::too_many_arguments)]
    pub fn step(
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
            let (lo, hi) = (bounds.step.lower[i], bounds.step.upper[i]);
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
        forward(
            &Configuration::new(&self.arm, stiffness, tendon, self.settings.model),
            pose,
        )?;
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
            &Configuration::new(&self.arm, stiffness, tendon, self.settings.model),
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
            &Configuration::new(&self.arm, &stiffness, tendon, self.settings.model),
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Collisions, LengthModel};
    use crate::test_support::{hardware_arm, Rng};

    fn settings(n_stiffness: usize, method: ControlMethod) -> ControllerSettings {
        ControllerSettings {
            method,
            gain: 1.0,
            rate_limit: RateLimit::Unlimited,
            damping: None,
            uniformity: 0.0,
            k_min: vec![0.05; n_stiffness],
            k_max: vec![5.0; n_stiffness],
            tendon_limits: None,
            model: Model::paper(),
            stiffness_task: None,
        }
    }

    /// The two models a one-segment controller runs in (they agree off the plate limit).
    fn models() -> [Model; 2] {
        [
            Model::paper(),
            Model::new(LengthModel::Exact, Collisions::Exact).unwrap(),
        ]
    }

    /// One segment's `xi` (mm) at ring `k` and length `d` in `model`.
    fn xi(arm: &ArmGeometry, k: &[f64], d: f64, model: Model) -> Vector2<f64> {
        let mut pose = ArmPose::new(arm);
        forward(&Configuration::new(arm, k, d, model), &mut pose).unwrap();
        pose.segments[0].xi()
    }

    /// `dxi/dK` (2 x m) of one segment at a fixed length by central differences of the
    /// forward solve: the tip's true response, which Eq. 26 predicts as `-A^-1 M`.
    fn sensitivity(arm: &ArmGeometry, k: &[f64], d: f64, model: Model) -> DMatrix<f64> {
        let m = k.len();
        let mut s = DMatrix::zeros(2, m);
        for v in 0..m {
            let h = 1e-6 * k[v];
            let (mut up, mut down) = (k.to_vec(), k.to_vec());
            up[v] += h;
            down[v] -= h;
            let column = (xi(arm, &up, d, model) - xi(arm, &down, d, model)) / (2.0 * h);
            s.set_column(v, &column);
        }
        s
    }

    /// Eq. 15 from the ring's directions: `A = sum_v k_v e_v e_v^T`.
    fn eq15(arm: &ArmGeometry, k: &[f64]) -> DMatrix<f64> {
        let mut a = DMatrix::zeros(2, 2);
        for (&kv, &[x, y]) in k.iter().zip(arm.directions(0)) {
            let e = nalgebra::Vector2::new(x, y);
            a += DMatrix::from_column_slice(2, 2, (e * e.transpose() * kv).as_slice());
        }
        a
    }

    /// A random one-segment state of the hardware arm (l0 = 31, R = 25, R_o = 63 mm), its ring
    /// drawn from `lo..hi` N/mm, whose
    /// pose is free and clear of its plate limit (where Eq. 14 holds unprojected and central
    /// differences do not straddle the limit's kink), with a target on the sphere of the
    /// segment's length well inside the limit. `None` if the pose is near the limit.
    fn free_state(
        rng: &mut Rng,
        arm: &ArmGeometry,
        model: Model,
        (lo, hi): (f64, f64),
    ) -> Option<(Vec<f64>, f64, Vector3<f64>)> {
        let k: Vec<f64> = (0..6).map(|_| rng.uniform(lo, hi)).collect();
        let d = 31.0 * rng.uniform(0.6, 0.95);
        let limit = arm.segments()[0].max_inclination_sine(d);
        let mut pose = ArmPose::new(arm);
        forward(&Configuration::new(arm, &k, d, model), &mut pose).ok()?;
        if pose.segments[0].at_limit || pose.segments[0].s.norm() > 0.8 * limit {
            return None;
        }
        let (radius, angle) = (
            0.5 * limit * d * rng.uniform(0.0, 1.0),
            rng.uniform(0.0, 6.3),
        );
        let (x, y) = (radius * angle.cos(), radius * angle.sin());
        Some((k, d, Vector3::new(x, y, (d * d - x * x - y * y).sqrt())))
    }

    /// Every setting out of range is refused with its own argument named, the boundaries as
    /// documented (damping 0 and 1e6 allowed, a rate limit or gain of 0 not).
    #[test]
    fn settings_errors_name_their_argument() {
        let arm = hardware_arm(1);
        let check = |argument: &str, change: &dyn Fn(&mut ControllerSettings)| {
            let mut bad = settings(6, ControlMethod::Qp);
            change(&mut bad);
            let error = StiffnessController::new(arm.clone(), bad).unwrap_err();
            assert_eq!(error.argument(), Some(argument), "{error}");
            assert!(error.to_string().starts_with(argument), "{error}");
        };
        check("k_min", &|s| s.k_min.pop().map(drop).unwrap());
        check("k_max", &|s| s.k_max.push(1.0));
        check("k_max", &|s| s.k_max[3] = 0.01);
        for bad in [f64::NAN, 0.0, -1.0, f64::INFINITY] {
            check("k_min", &|s| s.k_min[2] = bad);
            check("gain", &|s| s.gain = bad);
            check("rate_limit", &|s| s.rate_limit = RateLimit::PerSecond(bad));
        }
        for bad in [-1e-300, 1e6 * (1.0 + 1e-15), f64::NAN, f64::INFINITY] {
            check("damping", &|s| s.damping = Some(bad));
        }
        for bad in [-1.0, f64::NAN, f64::INFINITY] {
            check("uniformity", &|s| s.uniformity = bad);
        }
        for bad in [
            (0.0, 10.0),
            (-1.0, 10.0),
            (10.0, 5.0),
            (5.0, f64::INFINITY),
            (f64::NAN, 1.0),
        ] {
            check("tendon_limits", &|s| s.tendon_limits = Some(bad));
        }
        for fine in [Some(0.0), Some(1e6)] {
            let mut good = settings(6, ControlMethod::Qp);
            good.damping = fine;
            assert!(
                StiffnessController::new(arm.clone(), good).is_ok(),
                "{fine:?}"
            );
        }
        let mut good = settings(6, ControlMethod::Lyapunov);
        good.tendon_limits = Some((5.0, 5.0));
        assert!(StiffnessController::new(arm.clone(), good).is_ok());
        // Lyapunov's descent function is one segment's (Eq. 22).
        let error =
            StiffnessController::new(hardware_arm(2), settings(12, ControlMethod::Lyapunov))
                .unwrap_err();
        assert_eq!(error.argument(), Some("method"), "{error}");
        assert!(StiffnessController::new(hardware_arm(2), settings(12, ControlMethod::Qp)).is_ok());
        let error = "fast".parse::<RateLimit>().unwrap_err();
        assert_eq!(error.argument(), Some("rate_limit"));
        assert_eq!("auto".parse::<RateLimit>().unwrap(), RateLimit::Auto);
        assert_eq!(
            "newton".parse::<ControlMethod>().unwrap_err().argument(),
            Some("method")
        );
        // A step's own arguments.
        let controller = StiffnessController::new(arm, settings(6, ControlMethod::Qp)).unwrap();
        let mut scratch = controller.new_scratch();
        let mut rate = [0.0; 6];
        let target = Vector3::new(1.0, 0.0, 25.0);
        let step = |scratch: &mut ControlScratch, k: &[f64], target: &Vector3<f64>, dt: f64| {
            controller
                .step(scratch, k, 0.0, target, dt, None, &mut [0.0; 6])
                .unwrap_err()
                .argument()
        };
        assert_eq!(step(&mut scratch, &[1.0; 6], &target, 0.0), Some("dt"));
        assert_eq!(
            step(&mut scratch, &[6.0; 6], &target, 0.01),
            Some("stiffness")
        );
        let below = Vector3::new(1.0, 0.0, -1.0);
        assert_eq!(step(&mut scratch, &[1.0; 6], &below, 0.01), Some("target"));
        let nan = Vector3::new(f64::NAN, 0.0, 25.0);
        assert_eq!(step(&mut scratch, &[1.0; 6], &nan, 0.01), Some("target"));
        assert!(controller
            .step(&mut scratch, &[1.0; 6], 0.0, &target, 0.01, None, &mut rate)
            .is_ok());
    }

    /// One free segment, no bound active (Lemma 4.1's case): the step solves Eq. 27,
    /// `M Kdot = gain (xi - xi_des)`, for `M = -A dxi/dK` (Eq. 26) with `dxi/dK` taken by
    /// central differences of the forward solve and `A` from Eq. 15; that `M` is Eq. 19's
    /// `e_v (e_v . xi + d (l0 - d) / (2R))`, and pinv's step is the least-norm one (Eq. 20).
    #[test]
    fn a_free_segment_step_solves_eq27_for_an_independent_m() {
        let arm = hardware_arm(1);
        let mut rng = Rng(81);
        let mut tested = 0;
        for trial in 0..80 {
            let model = models()[trial % 2];
            let Some((k, d, target)) = free_state(&mut rng, &arm, model, (0.5, 2.0)) else {
                continue;
            };
            let here = xi(&arm, &k, d, model);
            let m = -eq15(&arm, &k) * sensitivity(&arm, &k, d, model);
            let c = d * (31.0 - d) / (2.0 * 25.0);
            for (v, &[ex, ey]) in arm.directions(0).iter().enumerate() {
                let weight = ex * here.x + ey * here.y + c;
                let column = Vector2::new(ex * weight, ey * weight);
                let fd = Vector2::new(m[(0, v)], m[(1, v)]);
                assert!(
                    (fd - column).norm() < 1e-6 * (1.0 + column.norm()),
                    "{trial} {v}"
                );
            }
            let gain = rng.uniform(0.5, 5.0);
            let wanted = (here - Vector2::new(target.x, target.y)) * gain;
            let wanted = DVector::from_column_slice(wanted.as_slice());
            for method in [ControlMethod::Pinv, ControlMethod::Qp] {
                let controller = StiffnessController::new(
                    arm.clone(),
                    ControllerSettings {
                        gain,
                        model,
                        ..settings(6, method)
                    },
                )
                .unwrap();
                let mut rate = vec![0.0; 6];
                let info = controller
                    .step(
                        &mut controller.new_scratch(),
                        &k,
                        0.0,
                        &target,
                        1e-3,
                        None,
                        &mut rate,
                    )
                    .unwrap();
                assert!(!info.bound_active, "{trial} {method:?}");
                let rate = DVector::from_vec(rate);
                let residual = (&m * &rate - &wanted).norm();
                // qp's tiny regularisation (1e-5 of the fit's scale) leaves ~1e-5 of it.
                let tolerance = if method == ControlMethod::Pinv {
                    1e-6
                } else {
                    1e-4
                };
                assert!(
                    residual <= tolerance * wanted.norm(),
                    "{trial} {method:?}: |M Kdot - gain (xi - xi_des)| = {residual} of {}",
                    wanted.norm()
                );
                // Least norm: Kdot lies in the row space of M.
                let gram = &m * m.transpose();
                let projected = m.transpose() * gram.cholesky().unwrap().solve(&(&m * &rate));
                assert!(
                    (&projected - &rate).norm() <= 1e-4 * rate.norm(),
                    "{trial} {method:?}: not the least-norm step"
                );
            }
            tested += 1;
        }
        assert!(tested > 40, "only {tested} free states");
    }

    /// The lyapunov method's guarantee (Eq. 31): `dV/dt = 2 (xi - xi_des) . dxi/dK Kdot <= 0`
    /// for `V = |xi - xi_des|^2` (Eq. 22), with `dxi/dK` by central differences, at any step
    /// length: on random states under tight and active stiffness bounds and rate limits, and
    /// on states built to defeat an unweighted fit. There one spring alone may move, and the
    /// error `e` lies between the half-planes `m . e > 0` and `(A^-1 m) . e < 0` (`m` its
    /// column of `M = -A dxi/dK`, `A` from Eq. 15): qp's step `t m` with `t > 0` then gives
    /// `dV/dt = -2 t e^T A^-1 m > 0`, which these states check qp does, so the test sees the
    /// `A^-1` weighting that makes the difference.
    #[test]
    fn lyapunov_steps_never_increase_v() {
        let arm = hardware_arm(1);
        let mut rng = Rng(82);
        let (mut tested, mut adversarial, mut qp_ascends) = (0, 0, 0);
        for trial in 0..160 {
            let model = models()[trial % 2];
            let Some((k, d, mut target)) = free_state(&mut rng, &arm, model, (0.1, 5.0)) else {
                continue;
            };
            let here = xi(&arm, &k, d, model);
            let sensitivity = sensitivity(&arm, &k, d, model);
            let rate_limit = [
                RateLimit::Unlimited,
                RateLimit::Auto,
                RateLimit::PerSecond(rng.uniform(0.01, 1.0)),
            ][trial % 3];
            let (k_min, k_max): (Vec<f64>, Vec<f64>) = if trial % 2 == 0 {
                // Bounds close around the state, some springs on one.
                let factor = |rng: &mut Rng, choices: [f64; 3]| {
                    choices[(rng.uniform(0.0, 3.0) as usize).min(2)]
                };
                k.iter()
                    .map(|&kv| {
                        let lo = kv * factor(&mut rng, [1.0, 0.99, 0.5]);
                        (lo, kv * factor(&mut rng, [1.0, 1.01, 2.0]))
                    })
                    .unzip()
            } else {
                let free = (rng.uniform(0.0, 6.0) as usize).min(5);
                let a_inverse = eq15(&arm, &k).try_inverse().unwrap();
                let m = -eq15(&arm, &k) * sensitivity.column(free);
                let (p, q) = (m.normalize(), (&a_inverse * &m).normalize());
                let wedge = &p - &q;
                if wedge.norm() < 0.05 {
                    continue; // A nearly isotropic along m: no such error.
                }
                let limit = arm.segments()[0].max_inclination_sine(d) * d;
                let want = here - Vector2::new(wedge[0], wedge[1]).normalize() * 0.2 * limit;
                if want.norm() > 0.9 * limit {
                    continue;
                }
                target = Vector3::new(want.x, want.y, (d * d - want.norm_squared()).sqrt());
                adversarial += 1;
                k.iter()
                    .enumerate()
                    .map(|(v, &kv)| {
                        if v == free {
                            (0.5 * kv, 2.0 * kv)
                        } else {
                            (kv, kv)
                        }
                    })
                    .unzip()
            };
            let error = here - Vector2::new(target.x, target.y);
            let error = DVector::from_column_slice(error.as_slice());
            let dt = 10f64.powf(rng.uniform(-3.0, -1.0));
            let v_dot = |method: ControlMethod| {
                let controller = StiffnessController::new(
                    arm.clone(),
                    ControllerSettings {
                        gain: 2.0,
                        rate_limit,
                        k_min: k_min.clone(),
                        k_max: k_max.clone(),
                        model,
                        ..settings(6, method)
                    },
                )
                .unwrap();
                let mut rate = vec![0.0; 6];
                controller
                    .step(
                        &mut controller.new_scratch(),
                        &k,
                        0.0,
                        &target,
                        dt,
                        None,
                        &mut rate,
                    )
                    .unwrap();
                let velocity = &sensitivity * DVector::from_vec(rate);
                (2.0 * error.dot(&velocity), error.norm() * velocity.norm())
            };
            let (descent, scale) = v_dot(ControlMethod::Lyapunov);
            assert!(descent <= 1e-7 * scale, "{trial}: dV/dt = {descent}");
            if trial % 2 == 1 {
                let (qp, scale) = v_dot(ControlMethod::Qp);
                qp_ascends += usize::from(qp > 1e-3 * scale);
            }
            tested += 1;
        }
        assert!(
            tested > 80 && adversarial > 30,
            "{tested} states, {adversarial} built"
        );
        assert!(
            qp_ascends * 10 > adversarial * 9,
            "qp increased V on only {qp_ascends} of {adversarial} built states"
        );
    }

    /// Every method and rate limit on arms of one to three segments (a moving tendon
    /// included): `k_min <= K + dt Kdot <= k_max`, `|Kdot| <= rate limit`, and the tendon
    /// within its limits and its own rate limit.
    #[test]
    fn steps_respect_the_bounds_and_the_rate_limits() {
        let mut rng = Rng(83);
        let mut stepped = 0;
        for trial in 0..60 {
            let n = 1 + trial % 3;
            let arm = hardware_arm(n);
            let count = 6 * n;
            let k_min: Vec<f64> = (0..count).map(|_| rng.uniform(0.2, 0.8)).collect();
            let k_max: Vec<f64> = k_min.iter().map(|lo| lo + rng.uniform(0.0, 2.0)).collect();
            let k: Vec<f64> = (0..count)
                .map(|i| match rng.uniform(0.0, 4.0) as usize {
                    0 => k_min[i],
                    1 => k_max[i],
                    _ => rng.uniform(k_min[i], k_max[i]),
                })
                .collect();
            let method = if n == 1 {
                METHODS_OF_ONE[trial % 3]
            } else {
                [ControlMethod::Pinv, ControlMethod::Qp][trial % 2]
            };
            let rate_limit = [
                RateLimit::Unlimited,
                RateLimit::Auto,
                RateLimit::PerSecond(rng.uniform(0.01, 2.0)),
            ][(trial / 3) % 3];
            let tendon_limits =
                (n > 1 && trial % 2 == 0).then_some((10.0 * n as f64, 28.0 * n as f64));
            let model = models()[(trial / 2) % 2];
            let controller = StiffnessController::new(
                arm.clone(),
                ControllerSettings {
                    gain: rng.uniform(0.5, 20.0),
                    rate_limit,
                    uniformity: [0.0, 0.5][trial % 2],
                    k_min: k_min.clone(),
                    k_max: k_max.clone(),
                    tendon_limits,
                    model,
                    ..settings(count, method)
                },
            )
            .unwrap();
            // A target the arm reaches at another stiffness within the bounds.
            let tendon = 31.0 * n as f64 * rng.uniform(0.5, 0.85);
            let other: Vec<f64> = (0..count)
                .map(|i| rng.uniform(k_min[i], k_max[i]))
                .collect();
            let mut pose = ArmPose::new(&arm);
            forward(
                &Configuration::new(&arm, &other, tendon * rng.uniform(0.95, 1.05), model),
                &mut pose,
            )
            .unwrap();
            let target = pose.tip().origin;
            let dt = 10f64.powf(rng.uniform(-3.0, -0.5));
            let mut rate = vec![f64::NAN; count];
            let mut scratch = controller.new_scratch();
            let Ok(info) = controller.step(&mut scratch, &k, tendon, &target, dt, None, &mut rate)
            else {
                continue;
            };
            stepped += 1;
            let limit = controller.rate_limit().unwrap_or(f64::INFINITY);
            for i in 0..count {
                let next = k[i] + dt * rate[i];
                assert!(
                    next >= k_min[i] * (1.0 - 1e-12) && next <= k_max[i] * (1.0 + 1e-12),
                    "{trial}: spring {i} steps to {next}, outside [{}, {}]",
                    k_min[i],
                    k_max[i]
                );
                assert!(
                    rate[i].abs() <= limit * (1.0 + 1e-12),
                    "{trial}: rate {}",
                    rate[i]
                );
            }
            if let Some((lo, hi)) = tendon_limits {
                let next = tendon + dt * info.tendon_rate;
                assert!(
                    next >= lo * (1.0 - 1e-12) && next <= hi * (1.0 + 1e-12),
                    "{trial}"
                );
                // With a rate limit, the tendon may cross its range in a second (RateLimit).
                if rate_limit != RateLimit::Unlimited {
                    assert_eq!(controller.tendon_rate_limit(), Some(hi - lo));
                    assert!(
                        info.tendon_rate.abs() <= (hi - lo) * (1.0 + 1e-12),
                        "{trial}"
                    );
                }
            } else {
                assert_eq!(info.tendon_rate, 0.0);
            }
        }
        assert!(stepped > 45, "only {stepped} of 60 steps ran");
    }

    const METHODS_OF_ONE: [ControlMethod; 3] = [
        ControlMethod::Pinv,
        ControlMethod::Qp,
        ControlMethod::Lyapunov,
    ];

    /// At the target there is nothing to do: every method asks for no change, one segment
    /// or several.
    #[test]
    fn a_target_at_the_tip_asks_for_no_change() {
        let mut rng = Rng(84);
        for trial in 0..12 {
            let n = 1 + trial % 3;
            let arm = hardware_arm(n);
            let k: Vec<f64> = (0..6 * n).map(|_| rng.uniform(0.5, 2.0)).collect();
            let tendon = 31.0 * n as f64 * rng.uniform(0.6, 0.9);
            let mut pose = ArmPose::new(&arm);
            forward(
                &Configuration::new(&arm, &k, tendon, Model::paper()),
                &mut pose,
            )
            .unwrap();
            let target = pose.tip().origin;
            let methods: &[ControlMethod] = if n == 1 {
                &METHODS_OF_ONE
            } else {
                &METHODS_OF_ONE[..2]
            };
            for &method in methods {
                let controller =
                    StiffnessController::new(arm.clone(), settings(6 * n, method)).unwrap();
                let mut rate = vec![f64::NAN; 6 * n];
                let info = controller
                    .step(
                        &mut controller.new_scratch(),
                        &k,
                        tendon,
                        &target,
                        0.01,
                        None,
                        &mut rate,
                    )
                    .unwrap();
                assert!(
                    info.error < 1e-9,
                    "{trial} {method:?}: error {}",
                    info.error
                );
                assert!(
                    rate.iter().all(|r| r.abs() < 1e-9),
                    "{trial} {method:?}: {rate:?}"
                );
            }
        }
    }
}
