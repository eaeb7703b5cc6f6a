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

use crate::arm::{ArmPose, ForwardOptions};
use crate::convex::{QpOutcome, RepeatedBoxQp};
use crate::error::{Error, Result};
use crate::geometry::{length_of, ArmGeometry};
use crate::gradients::{control_matrix, PositionJacobian};
use crate::validate::{check_bounds, check_finite_positive, spring_label};

/// How `Kdot` is chosen each step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControlMethod {
    /// Eq. 20: the pseudo-inverse solution, then clipped componentwise to the bounds.
    Pinv,
    /// Eq. 21 as bounded least squares: `min |M Kdot - gain (xi - xi_des)|^2`.
    Qp,
    /// The same residual weighted by `A^-1`, i.e. matching the predicted tip velocity in the
    /// `A` norm. `Kdot = 0` is always feasible, so `dV/dt <= 0` holds under any bounds.
    Lyapunov,
}

impl std::str::FromStr for ControlMethod {
    type Err = Error;
    fn from_str(text: &str) -> Result<Self> {
        match text {
            "pinv" => Ok(ControlMethod::Pinv),
            "qp" => Ok(ControlMethod::Qp),
            "lyapunov" => Ok(ControlMethod::Lyapunov),
            other => Err(Error::InvalidOption {
                argument: "method",
                message: format!("got '{other}', allowed: 'qp', 'pinv', 'lyapunov'"),
            }),
        }
    }
}

/// Controller parameters, validated by [`StiffnessController::new`].
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerSettings {
    /// How `Kdot` is chosen.
    pub method: ControlMethod,
    /// One segment: N/(mm s), `M Kdot = gain (xi - xi_des)`. Several: 1/s, the target tip
    /// velocity is `-gain (P - P_des)`.
    pub gain: f64,
    /// Largest `|dk_v/dt|`, N/mm/s.
    pub rate_limit: Option<f64>,
    /// Rate (1/s) at which each ring's spread around its mean is pulled out, within what the
    /// tracking leaves free (the null space of `M`); 0 for the plain controller.
    pub uniformity: f64,
    /// Per-spring bounds, `n_segments * n_springs` values each, N/mm.
    pub k_min: Vec<f64>,
    /// Upper bounds, as `k_min`.
    pub k_max: Vec<f64>,
    /// Several segments: the tendon moves within these bounds (mm) when given.
    pub tendon_limits: Option<(f64, f64)>,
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
}

/// Working memory of the controller, reused across steps.
pub struct ControlScratch {
    /// The pose of the last step.
    pub pose: ArmPose,
    jacobian: PositionJacobian,
    qp: RepeatedBoxQp,
}

/// The box on one step's rates (`lower <= rate <= upper`, per N/mm/s, then the tendon rate
/// when it moves) and the null-space drift the remaining freedom is pulled towards.
#[derive(Clone)]
struct RateBox {
    lower: Vec<f64>,
    upper: Vec<f64>,
    drift: DVector<f64>,
}

/// What one step's rates must achieve: `J x` close to `wanted` in the `weight` norm.
struct RateGoal<'a> {
    jac: &'a DMatrix<f64>,
    weight: &'a DMatrix<f64>,
    wanted: &'a DVector<f64>,
}

/// The state a step starts from.
struct StepState<'a> {
    stiffness: &'a [f64],
    tendon: f64,
    target: &'a Vector3<f64>,
    dt: f64,
    /// A measured tip position (mm) to feed back in place of the model's.
    measured: Option<&'a Vector3<f64>>,
}

/// The stiffness controller of one arm.
#[derive(Debug, Clone)]
pub struct StiffnessController {
    arm: ArmGeometry,
    settings: ControllerSettings,
}

impl StiffnessController {
    /// A controller of `arm` with validated `settings`.
    pub fn new(arm: ArmGeometry, settings: ControllerSettings) -> Result<Self> {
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
        if let Some(rate) = settings.rate_limit {
            check_finite_positive("rate_limit", rate, "finite and > 0 N/mm/s, or None")?;
        }
        if !(settings.uniformity.is_finite() && settings.uniformity >= 0.0) {
            return Err(Error::invalid(
                "uniformity",
                "",
                settings.uniformity,
                "finite and >= 0 (1/s)",
            ));
        }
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
        Ok(StiffnessController { arm, settings })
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
            pose: self.arm.new_pose(),
            jacobian: self.arm.new_position_jacobian(),
            qp: RepeatedBoxQp::default(),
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
    /// `dt` and the rate limit. Contains 0 whenever the stiffness is within its bounds.
    fn rate_box(&self, stiffness: &[f64], dt: f64, lower: &mut [f64], upper: &mut [f64]) {
        let limit = self.settings.rate_limit.unwrap_or(f64::INFINITY);
        for i in 0..stiffness.len() {
            lower[i] = ((self.settings.k_min[i] - stiffness[i]) / dt)
                .max(-limit)
                .min(0.0);
            upper[i] = ((self.settings.k_max[i] - stiffness[i]) / dt)
                .min(limit)
                .max(0.0);
        }
    }

    /// The null-space drift `z = -uniformity (K - mean(K))`, ring by ring.
    fn uniformity_drift(&self, stiffness: &[f64]) -> DVector<f64> {
        let m = self.arm.n_springs();
        let mut z = DVector::zeros(stiffness.len());
        if self.settings.uniformity > 0.0 {
            for (ring, drift) in stiffness
                .chunks_exact(m)
                .zip(z.as_mut_slice().chunks_exact_mut(m))
            {
                let mean = ring.iter().sum::<f64>() / m as f64;
                for (slot, &k) in drift.iter_mut().zip(ring) {
                    *slot = -self.settings.uniformity * (k - mean);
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
        let n = self.arm.n_stiffness();
        let mut bounds = RateBox {
            lower: vec![0.0; n],
            upper: vec![0.0; n],
            drift: self.uniformity_drift(stiffness),
        };
        self.rate_box(stiffness, dt, &mut bounds.lower, &mut bounds.upper);

        let (info, tendon_rate) = if self.arm.n_segments() == 1 {
            (self.single_segment(scratch, &state, &bounds, rate)?, 0.0)
        } else {
            self.whole_arm(scratch, &state, bounds.clone(), rate)?
        };
        // Interior-point solutions stop within ~1e-8 of an active bound: count those as on it.
        let bound_active =
            rate.iter()
                .zip(bounds.lower.iter().zip(&bounds.upper))
                .any(|(&r, (&lo, &hi))| {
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
        bounds: &RateBox,
        rate: &mut [f64],
    ) -> Result<StepInfo> {
        let StepState {
            stiffness,
            tendon,
            target,
            ..
        } = *state;
        let pose = &mut scratch.pose;
        self.arm
            .forward(stiffness, tendon, ForwardOptions::default(), pose)?;
        let m = self.arm.n_springs();
        let segment = pose.segments[0];
        let chord = self.chord_target(target);
        let (position, xi) = match state.measured {
            // The measured face's chord, as the target's (a thick plate, issue 12).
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
        };
        self.solve_rates(&mut scratch.qp, &goal, bounds, rate)?;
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
        let jac = self.arm.position_jacobian(
            stiffness,
            tendon,
            ForwardOptions::default(),
            &mut scratch.pose,
            &mut scratch.jacobian,
            moves,
        )?;
        let columns = jac.ncols();
        let position = state
            .measured
            .copied()
            .unwrap_or_else(|| scratch.pose.tip().origin);
        let info = StepInfo {
            tendon_rate: 0.0,
            position,
            error: (position - target).norm(),
            bound_active: false,
        };
        // Target velocity -gain (P - P_des): the residual to match is J x - (-gain e).
        let wanted =
            DVector::from_column_slice((-(position - target) * self.settings.gain).as_slice());
        if moves {
            let (t_lo, t_hi) = self.settings.tendon_limits.expect("moves_tendon");
            // The tendon must also stay above what Eq. 18 admits for this stiffness.
            let admissible = crate::lengths::shortest_tendon(
                self.arm.segments().iter().map(|s| s.rest_length),
                scratch.pose.axial_stiffness(),
            ) * 1.02;
            bounds
                .lower
                .push(((t_lo.max(admissible) - tendon) / dt).min(0.0));
            bounds.upper.push(((t_hi - tendon) / dt).max(0.0));
            bounds.drift = bounds.drift.push(0.0);
        }
        let mut x = vec![0.0; columns];
        let goal = RateGoal {
            jac: &jac,
            weight: &DMatrix::identity(3, 3),
            wanted: &wanted,
        };
        self.solve_rates(&mut scratch.qp, &goal, &bounds, &mut x)?;
        rate.copy_from_slice(&x[..n]);
        Ok((info, if moves { x[n] } else { 0.0 }))
    }

    /// Rates `x` within `[lower, upper]` making `J x` match `wanted` in the `W` norm, with the
    /// remaining freedom pulled towards `drift`.
    fn solve_rates(
        &self,
        qp: &mut RepeatedBoxQp,
        goal: &RateGoal<'_>,
        bounds: &RateBox,
        x: &mut [f64],
    ) -> Result<()> {
        let RateGoal {
            jac,
            weight,
            wanted,
        } = *goal;
        let (lower, upper, drift) = (&bounds.lower, &bounds.upper, &bounds.drift);
        let normal = jac.transpose() * weight * jac;
        let size = normal.trace() / x.len() as f64;
        // No authority only where the Jacobian vanishes (every segment at its rest length). A
        // rank-deficient one (a straight arm cannot move its tip along z by stiffness alone)
        // still gives the best step within reach: least squares, or the SVD pseudo-inverse.
        if size <= 0.0 {
            return Err(Error::Unreachable(
                "the stiffness has no authority over the tip here (a segment at its rest \
                 length, d = l0, cannot be bent by stiffness changes): shorten the tendon"
                    .into(),
            ));
        }
        match self.settings.method {
            ControlMethod::Pinv => {
                // Eq. 20 with the null-space drift: x = J+ w + (I - J+ J) z.
                let largest = jac.singular_values().max();
                let pinv = jac
                    .clone()
                    .pseudo_inverse(1e-10 * largest)
                    .map_err(|e| Error::Solver(format!("pseudo-inverse: {e}")))?;
                let solution =
                    &pinv * wanted + (DMatrix::identity(x.len(), x.len()) - &pinv * jac) * drift;
                for i in 0..x.len() {
                    x[i] = solution[i].clamp(lower[i], upper[i]);
                }
            }
            // `new` refuses Lyapunov on several segments.
            ControlMethod::Qp | ControlMethod::Lyapunov => {
                // min |J x - w|_W^2 + rho |x - z|^2, rho tiny against J^T W J: it only picks
                // the point of the exact-match set closest to the drift.
                let rho = 1e-5 * size;
                let hessian = (&normal + DMatrix::identity(x.len(), x.len()) * rho) * 2.0;
                let linear = -(jac.transpose() * weight * wanted + drift * rho) * 2.0;
                match qp.solve(&hessian, &linear, lower, upper)? {
                    QpOutcome::Solved(solution) => x.copy_from_slice(&solution),
                    QpOutcome::Infeasible => {
                        return Err(Error::Solver(
                            "the bounded least-squares step (Eq. 21) was reported infeasible, \
                             although Kdot = 0 is always feasible"
                                .into(),
                        ))
                    }
                }
            }
        }
        Ok(())
    }
}
