//! Quasi-static closed-loop simulation (paper Sec. IV-A, V-B): apply `Kdot` for `dt`, recompute
//! the equilibrium, repeat until the tip is within `tol` of the target or time runs out.

use crate::model::Configuration;
use nalgebra::{Vector2, Vector3};

use super::controller::{StepInfo, StiffnessController};
use super::inverse::{ring_for_tip, SpringBounds};
use crate::error::{Error, Result};
use crate::kinematics::{forward, ArmPose};
use crate::model::ArmGeometry;
use crate::solvers::QpOutcome;

/// Settings of one simulation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimulationSettings {
    /// Time step, s.
    pub dt: f64,
    /// Give up after this long, s.
    pub t_max: f64,
    /// Converged once `|P - P_des| < tol`, mm.
    pub tol: f64,
    /// The most rows the trajectory keeps (>= 2): beyond, every other row is dropped and the
    /// recording stride doubles, so memory stays bounded however long the run; the last step
    /// is always kept.
    pub max_records: usize,
    /// Standard deviation of the noise added to each coordinate of the measured tip, mm.
    /// With noise, or a plant, the controller is fed the measurement.
    pub measurement_noise: f64,
    /// Seed of the measurement noise.
    pub seed: u64,
    /// With the controller's stiffness task: converged only once also its largest
    /// `|ln(u^T K_tip u / s)|` is below this (dimensionless, 0.01 about 1%).
    pub stiffness_tol: f64,
}

/// Reproducible Gaussian noise: splitmix64 and Box-Muller, enough for measurement noise.
struct Noise {
    state: u64,
}

impl Noise {
    fn uniform(&mut self) -> f64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        // 53 random bits in (0, 1]: never 0, so the logarithm is finite.
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64 + f64::EPSILON / 2.0
    }

    fn normal(&mut self) -> f64 {
        let (u, v) = (self.uniform(), self.uniform());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

/// The default [`SimulationSettings::max_records`]: 600 s at the default 10 ms in full.
pub const DEFAULT_MAX_RECORDS: usize = 100_000;

/// Why a simulation stopped.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// The error fell below the tolerance.
    Converged,
    /// The target cannot be reached with these bounds (checked before the first step).
    Unreachable(String),
    /// The error stopped decreasing while above `tol` (the reason: no movement, or no
    /// progress over the window).
    Stalled(String),
    /// `t_max` passed first.
    TimeLimit,
    /// A step's solver failed (the reason); the trajectory up to it is kept.
    SolverFailed(String),
    /// The controller reached stiffness for which the model has no pose at the tendon (the
    /// reason); the trajectory up to it is kept.
    LeftModel(String),
    /// The observer asked to stop (the reason); the trajectory up to it is kept.
    Stopped(String),
}

/// The state of a running simulation, as shown to an observer.
#[derive(Debug, Clone, Copy)]
pub struct Progress<'a> {
    /// Simulated time, s.
    pub time: f64,
    /// `n_segments * n_springs`, N/mm.
    pub stiffness: &'a [f64],
    /// Tip position, mm.
    pub position: Vector3<f64>,
    /// `|P - P_des|`, mm.
    pub error: f64,
    /// Tendon length, mm.
    pub tendon: f64,
}

/// The most steps one simulation records (`t_max / dt`); beyond, the trajectory alone would
/// take tens of gigabytes.
pub const MAX_STEPS: f64 = 1e8;

/// Append to a recorded series, or [`Error::OutOfMemory`] instead of an abort.
fn record<T: Copy>(series: &mut Vec<T>, values: &[T]) -> Result<()> {
    series
        .try_reserve(values.len())
        .map_err(|_| Error::OutOfMemory {
            bytes: (series.len() + values.len()).saturating_mul(std::mem::size_of::<T>()),
        })?;
    series.extend_from_slice(values);
    Ok(())
}

/// How often a long run asks whether to go on (Ctrl-C): by elapsed time, whatever a step costs.
const CHECK_EVERY: std::time::Duration = std::time::Duration::from_millis(50);

/// The recorded trajectory: one entry per recorded step (every step until
/// [`SimulationSettings::max_records`] would be exceeded, then every `2^j`-th), the initial
/// state and the last step included.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// Time of every step, s.
    pub time: Vec<f64>,
    /// `steps * n_segments * n_springs`, N/mm.
    pub stiffness: Vec<f64>,
    /// `steps * 3`, mm.
    pub position: Vec<f64>,
    /// `|P - P_des|` per step, mm.
    pub error: Vec<f64>,
    /// Tendon length per step, mm.
    pub tendon: Vec<f64>,
    /// Whether a stiffness or rate bound was active in the step taken from this state.
    pub bound_active: Vec<bool>,
    /// With a stiffness task, its error per step (`StepInfo::stiffness_error`); else empty.
    pub stiffness_error: Vec<f64>,
    /// How the run ended.
    pub outcome: Outcome,
}

impl Trajectory {
    fn rows(&self) -> usize {
        self.time.len()
    }

    /// Keep the rows `keep` says to, in order.
    fn retain_rows(&mut self, keep: impl Fn(usize) -> bool) {
        let n = self.stiffness.len() / self.rows().max(1);
        let kept: Vec<usize> = (0..self.rows()).filter(|&r| keep(r)).collect();
        fn pick<T: Copy>(series: &mut Vec<T>, width: usize, kept: &[usize]) {
            let picked: Vec<T> = kept
                .iter()
                .flat_map(|&r| series[r * width..(r + 1) * width].iter().copied())
                .collect();
            *series = picked;
        }
        pick(&mut self.time, 1, &kept);
        pick(&mut self.stiffness, n, &kept);
        pick(&mut self.position, 3, &kept);
        pick(&mut self.error, 1, &kept);
        pick(&mut self.tendon, 1, &kept);
        pick(&mut self.bound_active, 1, &kept);
        if !self.stiffness_error.is_empty() {
            pick(&mut self.stiffness_error, 1, &kept);
        }
    }

    fn drop_last_row(&mut self) {
        let rows = self.rows() - 1;
        let n = self.stiffness.len() / self.rows();
        self.time.truncate(rows);
        self.stiffness.truncate(rows * n);
        self.position.truncate(rows * 3);
        self.error.truncate(rows);
        self.tendon.truncate(rows);
        self.bound_active.truncate(rows);
        if !self.stiffness_error.is_empty() {
            self.stiffness_error.truncate(rows);
        }
    }
}

/// Before simulating one segment: can any ring within the bounds hold the tip at the target
/// (at the tendon `|p_des|`, the chord's length with a thick plate)? `None` when it can,
/// otherwise the reason.
pub fn single_segment_unreachable(
    controller: &StiffnessController,
    target: &Vector3<f64>,
) -> Result<Option<String>> {
    let arm = controller.arm();
    let geometry = &arm.segments()[0];
    let chord = controller.chord_target(target);
    let length = crate::model::length_of(&chord);
    let tip = Vector2::new(chord.x, chord.y);
    let sine = crate::model::length_2d(tip.x, tip.y) / length;
    // A target `forward` put on the limit sits there to within rounding.
    if geometry.beyond_plate_limit(sine, length) {
        return Ok(Some(format!(
            "the target's inclination (sin = {sine:.6}) exceeds the plate-collision limit \
             d/(2 R_o) = {:.6} (Eq. 3) at d = |p_des| = {length} mm",
            geometry.max_inclination_sine(length)
        )));
    }
    if length >= geometry.rest_length && sine > 0.0 {
        return Ok(Some(format!(
            "|p_des| = {length} mm is not shorter than the rest length {} mm: the segment is \
             straight there and stiffness cannot bend it",
            geometry.rest_length
        )));
    }
    let settings = controller.settings();
    let bounds = SpringBounds {
        lower: &settings.k_min,
        upper: &settings.k_max,
    };
    match ring_for_tip(
        geometry,
        arm.directions(0),
        tip,
        length,
        bounds,
        &bounds.middle(),
    )? {
        QpOutcome::Solved(_) => Ok(None),
        QpOutcome::Infeasible => Ok(Some(
            "no stiffness within [k_min, k_max] holds the tip at the target (the equilibrium \
             M(xi_des) K = 0 of Eq. 14 has no solution within the bounds)"
                .into(),
        )),
    }
}

/// Before simulating several segments: is the target farther from the base than any pose
/// reaches? The tip is the end of a chain of chords (of lengths `d_i`, summing to the tendon,
/// the docs' physics page, and each at most its rest length) and plate thicknesses, so
/// `|P| <= min(l_t, sum l0) + sum t_i` (`l_t` the tendon, or the top of `tendon_limits` when it
/// moves). `None` when the target is within that span: nearer
/// targets may still be out of reach (the bounds, the plate limits), which no local solve can
/// prove; the run then ends `stalled` when it stops making progress.
pub fn several_segments_unreachable(
    controller: &StiffnessController,
    target: &Vector3<f64>,
    tendon: f64,
) -> Option<String> {
    let arm = controller.arm();
    let longest = match (
        controller.moves_tendon(),
        controller.settings().tendon_limits,
    ) {
        (true, Some((_, high))) => high,
        _ => tendon,
    };
    let thickness: f64 = arm.segments().iter().map(|s| s.plate_thickness).sum();
    // A tendon beyond the rest lengths' sum is slack: the arm is straight at its rest lengths.
    let rest: f64 = arm.segments().iter().map(|s| s.rest_length).sum();
    let longest = longest.min(rest);
    let span = longest + thickness;
    let distance = crate::model::length_of(target);
    // Rounding: a target `forward` put on a straight, fully stretched arm lies on the span.
    (distance > span * (1.0 + 1e-12)).then(|| {
        format!(
            "the target is {distance:.4} mm from the base, {:.4} mm beyond the {span:.4} mm \
             that any pose spans (a tendon of {longest} mm plus {thickness} mm of plates)",
            distance - span
        )
    })
}

/// Steps without movement before a simulation counts as stalled.
const STALL_STEPS: usize = 50;

/// The progress window as a fraction of `t_max`: a run whose best error has not improved in
/// that long is stalled, so no run spends more than this fraction of `t_max` going nowhere.
const PROGRESS_WINDOW: f64 = 0.1;

/// The relative improvement of the best error that counts as progress.
const PROGRESS: f64 = 1e-3;

/// Run the controller from `initial` (N/mm) towards `target` (mm). `tendon` (mm) is the
/// starting tendon of an arm of several segments; one segment runs at `|target|`.
pub fn simulate(
    controller: &StiffnessController,
    initial: &[f64],
    target: &Vector3<f64>,
    tendon: f64,
    settings: SimulationSettings,
) -> Result<Trajectory> {
    simulate_checked(
        controller,
        initial,
        target,
        tendon,
        settings,
        None,
        &mut || true,
        None,
    )
}

/// Shown the state at most every 50 ms of computation; `true` stops the run
/// ([`Outcome::Stopped`]).
pub type Observer<'a> = &'a mut dyn FnMut(&Progress) -> bool;

/// [`simulate`] around `plant`, if given (an arm of the same shape whose tip is measured in
/// place of the controller's model, so model error can be studied; the trajectory then records
/// the plant's true tip and error), asking `keep_going` every 50 ms whether to continue (a
/// `false` stops it with [`Error::Interrupted`]) and showing `observer`, if any, the state as
/// often.
#[allow(clippy::too_many_arguments)]
pub fn simulate_checked(
    controller: &StiffnessController,
    initial: &[f64],
    target: &Vector3<f64>,
    tendon: f64,
    settings: SimulationSettings,
    plant: Option<&ArmGeometry>,
    keep_going: &mut dyn FnMut() -> bool,
    mut observer: Option<Observer>,
) -> Result<Trajectory> {
    check("dt", settings.dt, "finite and > 0 s")?;
    check("t_max", settings.t_max, "finite and > 0 s")?;
    check("tol", settings.tol, "finite and > 0 mm")?;
    check("stiffness_tol", settings.stiffness_tol, "finite and > 0")?;
    let model = controller.settings().model;
    let shaping = controller.settings().stiffness_task.is_some();
    // Beyond a kilometre it is no measurement, and a reading could overflow.
    if !(0.0..=1e6).contains(&settings.measurement_noise) {
        return Err(Error::invalid(
            "measurement_noise",
            "",
            settings.measurement_noise,
            "0 <= sigma <= 1e6 mm",
        ));
    }
    if let Some(plant) = plant {
        let model = controller.arm();
        if (plant.n_segments(), plant.n_springs()) != (model.n_segments(), model.n_springs()) {
            return Err(Error::InvalidArgument {
                argument: "plant",
                message: format!(
                    "has {} segments of {} springs, the controller's arm {} of {}",
                    plant.n_segments(),
                    plant.n_springs(),
                    model.n_segments(),
                    model.n_springs()
                ),
            });
        }
    }
    if settings.max_records < 2 {
        return Err(Error::invalid(
            "max_records",
            "",
            settings.max_records as f64,
            ">= 2 (the start and the last step)",
        ));
    }
    controller.validate_target(target)?;
    controller.validate_stiffness("initial_stiffness", initial)?;
    let arm = controller.arm();
    let mut tendon = controller.tendon_for(target, tendon);
    check("tendon_length", tendon, "finite and > 0 mm")?;
    if let (true, Some((low, high))) = (
        controller.moves_tendon(),
        controller.settings().tendon_limits,
    ) {
        if !(low..=high).contains(&tendon) {
            return Err(Error::invalid(
                "tendon_length",
                "",
                tendon,
                format!("within tendon_limits [{low}, {high}] mm"),
            ));
        }
    }

    let n = arm.n_stiffness();
    let steps = (settings.t_max / settings.dt).ceil();
    if steps > MAX_STEPS {
        // The step is what makes a run too long to record: dt is named, its floor said.
        return Err(Error::invalid(
            "dt",
            "",
            settings.dt,
            format!(
                "at least t_max / {MAX_STEPS:e} = {} s (at most {MAX_STEPS:e} steps of t_max = \
                 {} s; a larger dt, or a shorter t_max)",
                crate::error::show(settings.t_max / MAX_STEPS),
                crate::error::show(settings.t_max)
            ),
        ));
    }
    let steps = steps as usize;
    let mut trajectory = Trajectory {
        time: Vec::new(),
        stiffness: Vec::new(),
        position: Vec::new(),
        error: Vec::new(),
        tendon: Vec::new(),
        bound_active: Vec::new(),
        stiffness_error: Vec::new(),
        outcome: Outcome::TimeLimit,
    };
    let mut stiffness = initial.to_vec();
    let mut plant_pose = ArmPose::new(plant.unwrap_or(arm));
    let mut noise = Noise {
        state: settings.seed,
    };
    let mut rate = vec![0.0; n];
    let mut scratch = controller.new_scratch();
    let unreachable = if arm.n_segments() == 1 {
        single_segment_unreachable(controller, target)?
    } else {
        several_segments_unreachable(controller, target, tendon)
    };
    let mut still = 0;
    // Rows are recorded every `stride` steps; `last_is_extra`: the last row is off the stride,
    // kept only so that the latest step is always there.
    let (mut stride, mut last_is_extra) = (1usize, false);
    let window =
        ((PROGRESS_WINDOW * settings.t_max / settings.dt).ceil() as usize).max(STALL_STEPS);
    let (mut best_error, mut best_step) = (f64::INFINITY, 0);
    let mut best_stiffness = f64::INFINITY;
    let mut asked = std::time::Instant::now();
    let mut observed = asked;
    for step in 0..=steps {
        if asked.elapsed() >= CHECK_EVERY {
            if !keep_going() {
                return Err(Error::Interrupted);
            }
            asked = std::time::Instant::now();
        }
        let time = step as f64 * settings.dt;
        // Fed back from a measurement (a plant, or noise): the true tip of the arm measured.
        let truth = if plant.is_some() || settings.measurement_noise > 0.0 {
            let measured_arm = plant.unwrap_or(arm);
            match forward(
                &Configuration::new(measured_arm, &stiffness, tendon, model),
                &mut plant_pose,
            ) {
                Ok(()) => Some(plant_pose.tip().origin),
                Err(error @ (Error::TendonTooShort { .. } | Error::NoPose { .. })) if step > 0 => {
                    let whose = if plant.is_some() { "the plant: " } else { "" };
                    trajectory.outcome =
                        Outcome::LeftModel(format!("{whose}{}", error.describe(None)));
                    return Ok(trajectory);
                }
                Err(other) => return Err(other),
            }
        } else {
            None
        };
        let sigma = settings.measurement_noise;
        let measured = truth.map(|exact| exact + Vector3::from_fn(|_, _| sigma * noise.normal()));
        let info = match controller.step(
            &mut scratch,
            &stiffness,
            tendon,
            target,
            settings.dt,
            measured.as_ref(),
            &mut rate,
        ) {
            // What the trajectory records: the true tip, not the noisy reading.
            Ok(info) => match truth {
                Some(position) => StepInfo {
                    position,
                    error: (position - target).norm(),
                    ..info
                },
                None => info,
            },
            Err(Error::Unreachable(reason)) if step == 0 => {
                record_pose_only(
                    controller,
                    &mut trajectory,
                    &stiffness,
                    tendon,
                    target,
                    time,
                )?;
                // Already there (the rest pose, say): converged, whatever the authority.
                trajectory.outcome = if trajectory.error[0] < settings.tol {
                    Outcome::Converged
                } else {
                    Outcome::Unreachable(reason)
                };
                return Ok(trajectory);
            }
            Err(Error::Unreachable(reason)) => {
                // Mid-run: the stiffness lost its authority (segments slack at their rest
                // lengths): the run can go no further.
                trajectory.outcome = Outcome::Stalled(format!(
                    "the controller lost its authority over the tip at t = {time} s: {reason}"
                ));
                return Ok(trajectory);
            }
            Err(Error::Solver(reason)) => {
                if step == 0 {
                    record_pose_only(
                        controller,
                        &mut trajectory,
                        &stiffness,
                        tendon,
                        target,
                        time,
                    )?;
                }
                trajectory.outcome = Outcome::SolverFailed(reason);
                return Ok(trajectory);
            }
            Err(error @ (Error::TendonTooShort { .. } | Error::NoPose { .. })) if step > 0 => {
                // The stiffness the controller reached has no pose at this tendon (Eq. 18
                // needs a longer one): a status, the trajectory kept.
                trajectory.outcome = Outcome::LeftModel(error.describe(None));
                return Ok(trajectory);
            }
            Err(other) => return Err(other),
        };
        if last_is_extra {
            trajectory.drop_last_row();
        }
        record(&mut trajectory.time, &[time])?;
        record(&mut trajectory.stiffness, &stiffness)?;
        record(&mut trajectory.position, info.position.as_slice())?;
        record(&mut trajectory.error, &[info.error])?;
        record(&mut trajectory.tendon, &[tendon])?;
        record(&mut trajectory.bound_active, &[info.bound_active])?;
        if let Some(error) = info.stiffness_error {
            record(&mut trajectory.stiffness_error, &[error])?;
        }
        last_is_extra = step % stride != 0;
        if trajectory.rows() > settings.max_records {
            // Rows are steps 0, stride, 2 stride, ... (the last perhaps extra): keep the
            // multiples of 2 stride and the latest.
            let rows = trajectory.rows();
            trajectory.retain_rows(|r| r % 2 == 0 || r + 1 == rows);
            stride *= 2;
            last_is_extra = step % stride != 0;
        }
        if let Some(observe) = observer.as_mut() {
            if observed.elapsed() >= CHECK_EVERY {
                let progress = Progress {
                    time,
                    stiffness: &stiffness,
                    position: info.position,
                    error: info.error,
                    tendon,
                };
                if observe(&progress) {
                    trajectory.outcome = Outcome::Stopped(format!(
                        "the callback stopped the run at t = {time} s (error {:.4} mm)",
                        info.error
                    ));
                    return Ok(trajectory);
                }
                observed = std::time::Instant::now();
            }
        }
        let shaped = info
            .stiffness_error
            .is_none_or(|error| error < settings.stiffness_tol);
        if info.error < settings.tol && shaped {
            trajectory.outcome = Outcome::Converged;
            return Ok(trajectory);
        }
        if let Some(reason) = &unreachable {
            trajectory.outcome = Outcome::Unreachable(reason.clone());
            return Ok(trajectory);
        }
        if step == steps {
            break;
        }
        let moved = rate.iter().any(|&r| r != 0.0) || info.tendon_rate != 0.0;
        still = if moved { 0 } else { still + 1 };
        if still >= STALL_STEPS {
            trajectory.outcome = Outcome::Stalled(match info.stiffness_error {
                Some(stiffness_error) if info.error < settings.tol => format!(
                    "the tip is within tol but the stiffness error {stiffness_error:.4} > \
                     stiffness_tol = {} and the controller stopped moving (stiffness or rate \
                     bounds active): the bounds allow no closer stiffness here",
                    settings.stiffness_tol
                ),
                _ => format!(
                    "the controller stopped moving at error {:.4} mm > tol = {} mm (stiffness \
                     or rate bounds active)",
                    info.error, settings.tol
                ),
            });
            return Ok(trajectory);
        }
        // Progress: either error falling (the position's only once it is above tol).
        let stiffness_error = info.stiffness_error.unwrap_or(0.0);
        let position_progress = info.error >= settings.tol || !shaping;
        if (position_progress && info.error < best_error * (1.0 - PROGRESS))
            || stiffness_error < best_stiffness * (1.0 - PROGRESS)
        {
            if position_progress {
                best_error = best_error.min(info.error);
            }
            best_stiffness = best_stiffness.min(stiffness_error);
            best_step = step;
        } else if step - best_step >= window {
            trajectory.outcome = Outcome::Stalled(if info.error < settings.tol {
                format!(
                    "the tip is within tol but the stiffness error has not fallen below \
                     {best_stiffness:.4} (stiffness_tol = {}) in the last {:.4} s \
                     ({PROGRESS_WINDOW} t_max): the bounds allow no closer stiffness here",
                    settings.stiffness_tol,
                    (step - best_step) as f64 * settings.dt
                )
            } else {
                format!(
                    "the error has not fallen below {best_error:.4} mm (tol = {} mm) in the last \
                     {:.4} s ({PROGRESS_WINDOW} t_max)",
                    settings.tol,
                    (step - best_step) as f64 * settings.dt
                )
            });
            return Ok(trajectory);
        }
        for (i, k) in stiffness.iter_mut().enumerate() {
            // The rate box already keeps K within bounds; clamp away rounding.
            let s = controller.settings();
            *k = (*k + settings.dt * rate[i]).clamp(s.k_min[i], s.k_max[i]);
        }
        tendon += settings.dt * info.tendon_rate;
    }
    trajectory.outcome = Outcome::TimeLimit;
    Ok(trajectory)
}

fn record_pose_only(
    controller: &StiffnessController,
    trajectory: &mut Trajectory,
    stiffness: &[f64],
    tendon: f64,
    target: &Vector3<f64>,
    time: f64,
) -> Result<()> {
    let arm = controller.arm();
    let mut pose = ArmPose::new(arm);
    forward(
        &Configuration::new(arm, stiffness, tendon, controller.settings().model),
        &mut pose,
    )?;
    let position = pose.tip().origin;
    trajectory.time.push(time);
    trajectory.stiffness.extend_from_slice(stiffness);
    trajectory.position.extend_from_slice(position.as_slice());
    trajectory.error.push((position - target).norm());
    trajectory.tendon.push(tendon);
    trajectory.bound_active.push(false);
    if controller.settings().stiffness_task.is_some() {
        // The run stopped before a step evaluated the tip stiffness.
        trajectory.stiffness_error.push(f64::NAN);
    }
    Ok(())
}

fn check(argument: &'static str, value: f64, allowed: &str) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(argument, "", value, allowed))
    }
}

#[cfg(test)]
mod tests {
    use super::super::controller::{ControllerSettings, RateLimit};
    use super::super::rates::ControlMethod;
    use super::*;
    use crate::model::ArmGeometry;

    fn controller(method: ControlMethod) -> StiffnessController {
        let arm = ArmGeometry::new(6, &[10.0], &[8.0], &[8.0]).unwrap();
        StiffnessController::new(
            arm,
            ControllerSettings {
                method,
                gain: 1.0,
                rate_limit: RateLimit::Unlimited,
                damping: None,
                uniformity: 0.0,
                k_min: vec![0.05; 6],
                k_max: vec![2.0; 6],
                tendon_limits: None,
                model: Default::default(),
                stiffness_task: None,
            },
        )
        .unwrap()
    }

    #[test]
    fn fig5_goal_is_reached_by_every_method() {
        let target = Vector3::new(0.9, 0.3, 4.5);
        for method in [
            ControlMethod::Pinv,
            ControlMethod::Qp,
            ControlMethod::Lyapunov,
        ] {
            let ctrl = controller(method);
            let settings = SimulationSettings {
                dt: 0.01,
                t_max: 600.0,
                tol: 0.05,
                max_records: DEFAULT_MAX_RECORDS,
                measurement_noise: 0.0,
                seed: 0,
                stiffness_tol: 0.01,
            };
            let run = simulate(
                &ctrl,
                &[0.9, 0.1, 0.9, 0.1, 0.9, 0.1],
                &target,
                0.0,
                settings,
            )
            .unwrap();
            assert_eq!(run.outcome, Outcome::Converged, "{method:?}");
            assert!(*run.error.last().unwrap() < 0.05);
            // Bounds hold at every step.
            assert!(run.stiffness.iter().all(|&k| (0.05..=2.0).contains(&k)));
        }
    }

    #[test]
    fn unreachable_targets_are_reported_not_simulated() {
        let ctrl = controller(ControlMethod::Qp);
        let settings = SimulationSettings {
            dt: 0.01,
            t_max: 600.0,
            tol: 0.05,
            max_records: DEFAULT_MAX_RECORDS,
            measurement_noise: 0.0,
            seed: 0,
            stiffness_tol: 0.01,
        };
        // Past the plate limit: sin(inclination) = 0.8 > d / (2 R_o).
        let run = simulate(
            &ctrl,
            &[0.5; 6],
            &Vector3::new(4.0, 0.0, 3.0),
            0.0,
            settings,
        )
        .unwrap();
        assert!(matches!(run.outcome, Outcome::Unreachable(_)));
        assert_eq!(run.time.len(), 1);
    }

    #[test]
    fn a_long_run_keeps_a_bounded_evenly_strided_subset_of_its_steps() {
        let ctrl = controller(ControlMethod::Qp);
        let target = Vector3::new(0.9, 0.3, 4.5);
        let run_with = |max_records| {
            let settings = SimulationSettings {
                dt: 0.001,
                t_max: 600.0,
                tol: 0.05,
                max_records,
                measurement_noise: 0.0,
                seed: 0,
                stiffness_tol: 0.01,
            };
            simulate(
                &ctrl,
                &[0.9, 0.1, 0.9, 0.1, 0.9, 0.1],
                &target,
                0.0,
                settings,
            )
            .unwrap()
        };
        let full = run_with(DEFAULT_MAX_RECORDS);
        assert_eq!(full.outcome, Outcome::Converged);
        assert!(full.time.len() > 100, "{} steps", full.time.len());
        for max_records in [2, 3, 10, 37] {
            let kept = run_with(max_records);
            assert_eq!(kept.outcome, full.outcome);
            let rows = kept.time.len();
            assert!(
                rows <= max_records && rows >= 2,
                "{rows} rows of {max_records}"
            );
            // Every kept row is the full run's row of that step, unchanged.
            for (r, &time) in kept.time.iter().enumerate() {
                let step = full.time.iter().position(|&t| t == time).unwrap();
                assert_eq!(
                    kept.stiffness[r * 6..(r + 1) * 6],
                    full.stiffness[step * 6..(step + 1) * 6]
                );
                assert_eq!(kept.error[r], full.error[step]);
                assert_eq!(
                    kept.position[r * 3..(r + 1) * 3],
                    full.position[step * 3..(step + 1) * 3]
                );
            }
            // The start, the last step and an even stride between them.
            assert_eq!(kept.time[0], 0.0);
            assert_eq!(kept.time.last(), full.time.last());
            let stride = kept.time[1] - kept.time[0];
            for pair in kept.time[..rows - 1].windows(2) {
                assert!((pair[1] - pair[0] - stride).abs() < 1e-9);
            }
        }
    }
}
