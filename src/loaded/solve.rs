//! The loaded equilibrium's solve: an active-set Newton method, the loads applied by
//! continuation from the unloaded pose (see the module documentation), in a
//! [`LoadedWorkspace`]'s memory.

use nalgebra::{DMatrix, DVector, SymmetricEigen, Vector2, Vector3};

use super::problem::{
    cone_radius, first_crossing, Blocking, Coordinates, LoadedEquilibrium, LoadedProblem, Loads,
    Mode,
};
use super::workspace::{Answer, LoadedWorkspace};
use crate::error::{Error, Result};
use crate::model::Collisions;
use crate::paper::SegmentPose;

/// Newton iterations of one whole solve, every continuation stage together.
const MAX_ITERATIONS: usize = 3000;

/// A step moving no point by more than this fraction of the arm's rest length is the last.
const STEP_TOLERANCE: f64 = 1e-12;

/// A reduced gradient this small, relative to the arm's forces and moments, is stationary
/// (where a neutral direction keeps Newton's steps from shrinking).
const GRADIENT_TOLERANCE: f64 = 1e-13;

/// Where no step descends any more, a reduced gradient this small is stationary to rounding.
const STALLED_GRADIENT_TOLERANCE: f64 = 1e-10;

/// Relative size of a multiplier of the wrong sign that releases its constraint.
const MULTIPLIER_TOLERANCE: f64 = 1e-10;

/// Eigenvalues within this fraction of the largest of zero are neutral, not negative.
const NEUTRAL: f64 = 1e-10;

/// Eigenvalues within this fraction of the largest of zero are nearly neutral: along them the
/// potential changes below its rounding for any step a gradient asks.
const NEARLY_NEUTRAL: f64 = 1e-6;

/// The smallest load increment of the continuation. A stage shorter than this may leave its
/// branch (the branch folds there: the arm buckles or snaps through); longer ones may not.
const SMALLEST_INCREMENT: f64 = 1.0 / 64.0;

impl Loads {
    /// The loads times `factor`.
    fn scaled(&self, factor: f64) -> Loads {
        Loads {
            tip_force: self.tip_force * factor,
            gravity: self.gravity * factor,
        }
    }
}

/// Where the reduced Hessian is not positive definite, a direction that descends: Newton's on
/// the Hessian with its eigenvalues made positive (`|lambda|`, neutral ones left out), plus the
/// eigenvector of the most negative one (a saddle's way down, where the gradient vanishes).
/// Also whether the Hessian has a negative eigenvalue.
fn eigen_descent_direction(hessian: DMatrix<f64>, gradient: &DVector<f64>) -> (DVector<f64>, bool) {
    let eigen = SymmetricEigen::new(hessian);
    let largest = eigen.eigenvalues.amax().max(f64::MIN_POSITIVE);
    let floor = NEUTRAL * largest;
    let mut direction = DVector::zeros(gradient.len());
    let (mut least, mut least_index) = (f64::INFINITY, 0);
    for (i, &value) in eigen.eigenvalues.iter().enumerate() {
        if value < least {
            (least, least_index) = (value, i);
        }
        // A neutral direction (an axisymmetric ring's free turn) cannot lower the potential to
        // second order: no step along it.
        if value.abs() > floor {
            let vector = eigen.eigenvectors.column(i);
            direction -= vector * (vector.dot(gradient) / value.abs());
        }
    }
    let indefinite = least < -floor;
    if indefinite {
        let vector = eigen.eigenvectors.column(least_index);
        // Downhill along it if the gradient says which way; a fixed sign at a saddle.
        let sign = if vector.dot(gradient) > 0.0 {
            -1.0
        } else {
            1.0
        };
        direction += vector * (0.1 * sign);
    }
    (direction, indefinite)
}

/// The unit eigenvector of the Hessian's most negative eigenvalue, and that eigenvalue
/// relative to the largest in size.
fn most_negative_direction(hessian: DMatrix<f64>) -> (DVector<f64>, f64) {
    let eigen = SymmetricEigen::new(hessian);
    let least = eigen.eigenvalues.imin();
    let largest = eigen.eigenvalues.amax().max(f64::MIN_POSITIVE);
    (
        eigen.eigenvectors.column(least).into_owned(),
        eigen.eigenvalues[least] / largest,
    )
}

/// Newton's step restricted to the Hessian's directions that are not nearly neutral
/// (eigenvalues beyond `NEARLY_NEUTRAL` of the largest), and the gradient's size along those: along a
/// nearly neutral one the potential changes below its rounding for any step a gradient asks.
fn resolved_newton(hessian: DMatrix<f64>, gradient: &DVector<f64>) -> (DVector<f64>, f64) {
    let eigen = SymmetricEigen::new(hessian);
    let largest = eigen.eigenvalues.amax();
    let mut step = DVector::zeros(gradient.len());
    let mut left = 0.0;
    for (i, &value) in eigen.eigenvalues.iter().enumerate() {
        if value.abs() > NEARLY_NEUTRAL * largest {
            let vector = eigen.eigenvectors.column(i);
            let along = vector.dot(gradient);
            step -= vector * (along / value.abs());
            left += along * along;
        }
    }
    (step, left.sqrt())
}

/// Where segment `i`'s coordinates start.
fn offset_of(coordinates: &[Coordinates], i: usize) -> usize {
    coordinates[..i].iter().map(|c| c.dim()).sum()
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl LoadedProblem<'_> {
    /// Solve from the unloaded equilibrium `start` (its segments and whether its tendon is
    /// taut): the loads grow from 0 in stages that each keep to the branch they start on
    /// (positive definite Hessians all the way), halved down to `SMALLEST_INCREMENT` where
    /// they would not; a stage that short may leave its branch, which is then a fold.
    pub fn solve(&self, start: &[SegmentPose], taut: bool) -> Result<LoadedEquilibrium> {
        let mut work = LoadedWorkspace::default();
        self.solve_in(start, taut, &mut work)?;
        Ok(self.equilibrium(&mut work))
    }

    /// [`LoadedProblem::solve`] in `work`'s memory (Newton's iterations allocate nothing once
    /// it has grown to the arm), which keeps the answer: [`LoadedProblem::solved_segment`],
    /// [`LoadedWorkspace::tendon_force`], [`LoadedProblem::equilibrium`].
    pub fn solve_in(
        &self,
        start: &[SegmentPose],
        taut: bool,
        work: &mut LoadedWorkspace,
    ) -> Result<()> {
        work.reserve(self.arm.n_segments())?;
        // The points it keeps are another configuration's: never reused here.
        work.here.forget();
        work.trial.forget();
        work.reduced.forget();
        for (i, segment) in start.iter().enumerate() {
            if segment.length > 0.0 && segment.s.norm() >= 1.0 - 1e-12 {
                // Folded flat already (|s| = 1, beyond Eq. 3's range): no derivative, no load.
                return Err(self.folded_flat(i));
            }
        }
        work.state.coordinates.clear();
        work.state.coordinates.extend(start.iter().map(|segment| {
            if segment.length <= 0.0 {
                Coordinates::closed()
            } else if segment.at_limit {
                Coordinates::limited(segment.length, segment.s.y.atan2(segment.s.x))
            } else {
                Coordinates::free(segment.length, segment.s)
            }
        }));
        work.state.taut = taut;
        if taut {
            self.meet_tendon(&mut work.state.coordinates);
        }
        let mut budget = MAX_ITERATIONS;
        if self.loads == Loads::none() {
            // Without a load the potential is the springs' energy, convex in every segment's
            // `(d, s)` under convex constraints: one minimum and no branch to follow, so one
            // Newton solve, which a positive definite Hessian need not guard.
            self.newton(work, false, &mut budget)?;
            return self.finish(work);
        }
        let (mut done, mut increment) = (0.0, 1.0);
        while done < 1.0 {
            let next = if done + increment > 1.0 - 1e-12 {
                1.0
            } else {
                done + increment
            };
            let stage = LoadedProblem {
                loads: self.loads.scaled(next),
                ..*self
            };
            let strict = increment > SMALLEST_INCREMENT;
            // The branch's tangent where the stage starts (its point is the stage's first
            // Newton point when the stage ends at the full loads).
            let tangent = if strict {
                self.tip_tangent(work, done)
            } else {
                None
            };
            work.saved.clone_from(&work.state);
            let reached = stage.newton(work, strict, &mut budget)?;
            if reached && (!strict || self.on_branch(work, tangent, next - done)) {
                done = next;
                increment = (2.0 * increment).min(1.0);
            } else {
                work.state.clone_from(&work.saved);
                increment *= 0.5;
            }
        }
        self.finish(work)
    }

    /// Whether a stage that moved the load fraction by `by` stayed on its branch, given the
    /// tip and the branch's tangent where it started: the tip moved as the tangent predicts,
    /// to within half the predicted move and 1% of the arm's length. A stage can descend into
    /// a neighbouring basin without meeting negative curvature; its tip then jumps away from
    /// the prediction.
    fn on_branch(
        &self,
        work: &mut LoadedWorkspace,
        tangent: Option<(Vector3<f64>, Vector3<f64>)>,
        by: f64,
    ) -> bool {
        let Some((tip, tangent)) = tangent else {
            return true;
        };
        let predicted = tangent * by;
        // At the full loads: the point `finish` asks for after the last stage.
        let point = if self.full_point(work) {
            &work.here
        } else {
            &work.trial
        };
        let moved = point.tip - tip;
        (moved - predicted).norm() <= 0.5 * predicted.norm() + 0.01 * self.arm.rest_length_total()
    }

    /// The state's point at these loads with the frames: `work.here` where Newton left it
    /// there (true), else `work.trial`, evaluated unless it is there already.
    fn full_point(&self, work: &mut LoadedWorkspace) -> bool {
        if work.here.is_at(&work.state.coordinates, self.loads, true) {
            return true;
        }
        self.evaluate_trial(work, true);
        false
    }

    /// The state's point at these loads into `work.trial`, unless it is there already.
    fn evaluate_trial(&self, work: &mut LoadedWorkspace, frames: bool) {
        let LoadedWorkspace {
            trial,
            chain,
            state,
            ..
        } = work;
        if !trial.is_at(&state.coordinates, self.loads, frames) {
            self.evaluate_into(&state.coordinates, frames, trial, chain);
        }
    }

    /// The state's point at these loads into `work.here`: the trial's where it is that
    /// point (a line search's accepted step), else evaluated.
    fn evaluate_here(&self, work: &mut LoadedWorkspace, frames: bool) {
        let (here, trial) = (&mut work.here, &mut work.trial);
        let coordinates = &work.state.coordinates;
        if here.is_at(coordinates, self.loads, frames) {
            return;
        }
        if trial.is_at(coordinates, self.loads, frames) {
            std::mem::swap(here, trial);
        } else {
            self.evaluate_into(coordinates, frames, here, &mut work.chain);
        }
    }

    /// The tip and its derivative in the load fraction along the branch at the state (loads
    /// times `at`): `dz/dlambda = -Z (Z^T H Z)^-1 Z^T dg/dlambda`, the loads' potential being
    /// linear in the fraction, so one evaluation at the full loads gives both. `None` where
    /// the reduced Hessian is not positive definite.
    fn tip_tangent(
        &self,
        work: &mut LoadedWorkspace,
        at: f64,
    ) -> Option<(Vector3<f64>, Vector3<f64>)> {
        let in_here = self.full_point(work);
        let LoadedWorkspace {
            here,
            trial,
            reduced,
            direction,
            step,
            state,
            ..
        } = work;
        let point = if in_here { &*here } else { &*trial };
        if !reduced.prepare(&state.coordinates, state.taut, point, at) {
            return None;
        }
        reduced.reduce_into(&point.load_gradient, direction);
        reduced.solve_in_place(direction);
        reduced.expand_into(direction, point.total, step);
        let mut tangent = Vector3::zeros();
        for (column, &change) in step.iter().enumerate() {
            let velocity = &point.tip_jacobian[3 * column..3 * column + 3];
            tangent -= Vector3::from_column_slice(velocity) * change;
        }
        Some((point.tip, tangent))
    }

    /// A taut tendon's equality, exactly: the last open segment takes the rounding.
    fn meet_tendon(&self, coordinates: &mut [Coordinates]) {
        let Some(last) = coordinates.iter().rposition(|c| c.mode != Mode::Closed) else {
            return;
        };
        let sum: f64 = coordinates[..last]
            .iter()
            .filter(|c| c.mode != Mode::Closed)
            .map(|c| c.length())
            .sum();
        coordinates[last].values[0] = self.tendon_length - sum;
    }

    /// The tendon's tension at a stationary point with it taut: `grad Phi + T a = 0` along the
    /// open segments' lengths, `T = -mean dPhi/dd`.
    fn tension_at(coordinates: &[Coordinates], gradient: &[f64]) -> f64 {
        let (mut sum, mut count, mut row) = (0.0, 0usize, 0);
        for c in coordinates {
            if c.mode != Mode::Closed {
                sum += gradient[row];
                count += 1;
            }
            row += c.dim();
        }
        -sum / count.max(1) as f64
    }

    /// Newton's method at these loads from `work.state`, the active set updated on the way;
    /// false, with `strict`, as soon as a Hessian is not positive semi-definite (the stage
    /// would leave the branch it starts on).
    fn newton(&self, work: &mut LoadedWorkspace, strict: bool, budget: &mut usize) -> Result<bool> {
        let n = work.state.coordinates.len();
        let scale_length = self.arm.rest_length_total();
        let scale_force = (0..n)
            .map(|i| {
                self.ring(i).iter().sum::<f64>() * self.arm.segments()[i].rest_length
                    + self.arm.plate_mass(i) * self.loads.gravity.norm()
            })
            .sum::<f64>()
            + self.loads.tip_force.norm();
        let moment_arm = self
            .arm
            .segments()
            .iter()
            .map(|g| 2.0 * g.spring_radius)
            .fold(1.0, f64::max);
        // Without a load the springs' energy is the potential: no frames needed.
        let frames = self.loads != Loads::none();
        let mut releases = 0;
        while *budget > 0 {
            *budget -= 1;
            crate::interrupt::poll()?;
            self.evaluate_here(work, frames);
            let here = &work.here;
            if !(here.potential.is_finite() && here.hessian.iter().all(|v| v.is_finite())) {
                return Err(Error::Solver(
                    "the loaded equilibrium left the poses of the model (a non-finite value \
                     appeared): the loads may fold a segment flat"
                        .into(),
                ));
            }
            let definite =
                work.reduced
                    .prepare(&work.state.coordinates, work.state.taut, here, 1.0);
            let reduced_gradient_norm = dot(&work.reduced.gradient, &work.reduced.gradient).sqrt();
            let indefinite = if definite {
                work.direction.clone_from(&work.reduced.gradient);
                work.reduced.solve_in_place(&mut work.direction);
                for value in &mut work.direction {
                    *value = -*value;
                }
                false
            } else {
                let (hessian, gradient) = work.reduced.to_matrices();
                let (direction, indefinite) = eigen_descent_direction(hessian, &gradient);
                work.direction.clear();
                work.direction.extend_from_slice(direction.as_slice());
                indefinite
            };
            if indefinite && strict {
                return Ok(false);
            }
            let total = work.here.total;
            work.reduced
                .expand_into(&work.direction, total, &mut work.step);
            let movement = self.movement(&work.state.coordinates, &work.step);
            let stationary = reduced_gradient_norm <= GRADIENT_TOLERANCE * scale_force * moment_arm;
            let last = !indefinite && (movement <= STEP_TOLERANCE * scale_length || stationary);
            let (limit, blocking) =
                self.max_step(&work.state.coordinates, &work.step, work.state.taut);
            // Near the minimum the potential changes below its rounding: there Newton's full
            // step is taken on trust (quadratic convergence), elsewhere it descends.
            let trusted = !indefinite && movement <= 1e-5 * scale_length;
            let within_rounding = !indefinite && movement <= STEP_TOLERANCE * scale_length;
            let t = if within_rounding && limit > 0.0 {
                // A step below the rounding of the pose: staying keeps this point's
                // evaluation for what follows (the multipliers, the branch check, `finish`).
                0.0
            } else {
                self.line_search(work, frames, limit.min(1.0), trusted)
            };
            if let (Some(blocking), true) = (blocking, t >= limit && limit <= 1.0) {
                self.activate(work, blocking)?;
                continue;
            }
            let mut nearly_neutral = false;
            if indefinite && t == 0.0 {
                // At a saddle the combined step may not descend where its parts would (an
                // exactly symmetric arm past buckling): down the most negative curvature alone,
                // either way.
                let (curvature, least) = most_negative_direction(work.reduced.to_matrices().0);
                let mut changed = false;
                for sign in [1.0, -1.0] {
                    let scaled: Vec<f64> = curvature.iter().map(|v| v * 0.1 * sign).collect();
                    work.reduced.expand_into(&scaled, total, &mut work.step);
                    let (limit, blocking) =
                        self.max_step(&work.state.coordinates, &work.step, work.state.taut);
                    let t = self.line_search(work, frames, limit.min(1.0), false);
                    if let (Some(blocking), true) = (blocking, t >= limit && limit <= 1.0) {
                        self.activate(work, blocking)?;
                        changed = true;
                    }
                    if t > 0.0 {
                        changed = true;
                        break;
                    }
                }
                if changed {
                    continue;
                }
                // Neither way descends. A curvature this slight is a neutral direction that
                // rounding put below zero (an axisymmetric arm bent under an axial load turns
                // freely about its axis; away from the stationary point the straight step
                // along the turn curves by the gradient's size, either sign): handled as a
                // nearly neutral direction below, whatever the bits of the Hessian.
                if least >= -NEARLY_NEUTRAL {
                    nearly_neutral = true;
                } else {
                    return Err(Error::Solver(
                        "the loaded equilibrium is stuck at a saddle of the potential: no step \
                         descends to rounding"
                            .into(),
                    ));
                }
            }
            // No descent left along a direction that should descend: a nearly neutral direction
            // (a ring symmetric about its axis turning on its plate limit) takes Newton's step,
            // along which the potential changes below its rounding. Step along the others only;
            // stationary if that finds nothing and the gradient off them is at its rounding
            // floor, otherwise a failure, not a pose.
            let mut stalled = t == 0.0 && !last && (!indefinite || nearly_neutral);
            if stalled {
                let (hessian, gradient) = work.reduced.to_matrices();
                let (resolved, gradient_left) = resolved_newton(hessian, &gradient);
                work.reduced
                    .expand_into(resolved.as_slice(), total, &mut work.step);
                let (limit, blocking) =
                    self.max_step(&work.state.coordinates, &work.step, work.state.taut);
                let small =
                    self.movement(&work.state.coordinates, &work.step) <= 1e-5 * scale_length;
                let t = self.line_search(work, frames, limit.min(1.0), small);
                if let (Some(blocking), true) = (blocking, t >= limit && limit <= 1.0) {
                    self.activate(work, blocking)?;
                    continue;
                }
                if t > 0.0 {
                    continue;
                }
                if gradient_left > STALLED_GRADIENT_TOLERANCE * scale_force * moment_arm {
                    return Err(Error::Solver(format!(
                        "the loaded equilibrium's line search stalled {} mm from a stationary \
                         point (no descent to rounding)",
                        crate::error::show(movement)
                    )));
                }
                stalled = true;
            }
            let last = last || stalled;
            if last {
                match self.release(work, scale_force, frames) {
                    None => return Ok(true),
                    Some(_) if releases >= 4 * n + 4 => {
                        return Err(Error::Solver(
                            "the loaded equilibrium's active set does not settle (a plate limit \
                             or the tendon is released and met again): a degenerate pose"
                                .into(),
                        ))
                    }
                    Some(release) => {
                        releases += 1;
                        self.release_one(work, release, frames);
                    }
                }
            }
        }
        Err(Error::Solver(format!(
            "the loaded equilibrium did not converge in {MAX_ITERATIONS} Newton steps"
        )))
    }

    /// Backtracking from `t` along `work.step` from `work.here` (Armijo on the potential, or
    /// taken as is when `trusted`); moves the state's coordinates and returns the fraction
    /// taken (0: none descends). A point it evaluated and took stays in `work.trial`.
    fn line_search(
        &self,
        work: &mut LoadedWorkspace,
        frames: bool,
        mut t: f64,
        trusted: bool,
    ) -> f64 {
        let LoadedWorkspace {
            here,
            trial,
            chain,
            step,
            state,
            moved,
            ..
        } = work;
        let slope = dot(&here.gradient, step);
        loop {
            self.moved_into(&state.coordinates, step, t, moved);
            if trusted || t == 0.0 || {
                self.evaluate_into(moved, frames, trial, chain);
                let there = trial.potential;
                there <= here.potential + 1e-4 * t * slope && there < here.potential
            } {
                std::mem::swap(&mut state.coordinates, moved);
                return t;
            }
            t *= 0.5;
            if t < 1e-12 {
                // No descent along a descent direction: rounding; stop moving.
                t = 0.0;
            }
        }
    }

    /// The largest distance (mm) a step moves a segment's length or bending.
    fn movement(&self, coordinates: &[Coordinates], step: &[f64]) -> f64 {
        let mut largest: f64 = 0.0;
        let mut start = 0;
        for c in coordinates {
            let reach = c.length().abs().max(1e-3 * self.arm.rest_length_total());
            for a in 0..c.dim() {
                let size = step[start + a].abs();
                largest = largest.max(if a == 0 { size } else { size * reach });
            }
            start += c.dim();
        }
        largest
    }

    /// `coordinates + t step` into `out`.
    fn moved_into(
        &self,
        coordinates: &[Coordinates],
        step: &[f64],
        t: f64,
        out: &mut Vec<Coordinates>,
    ) {
        out.clear();
        let mut start = 0;
        for c in coordinates {
            let mut next = *c;
            for a in 0..c.dim() {
                next.values[a] += t * step[start + a];
            }
            start += c.dim();
            out.push(next);
        }
    }

    /// `coordinates + t step`.
    #[cfg(test)]
    pub(super) fn moved(
        &self,
        coordinates: &[Coordinates],
        step: &DVector<f64>,
        t: f64,
    ) -> Vec<Coordinates> {
        let mut out = Vec::new();
        self.moved_into(coordinates, step.as_slice(), t, &mut out);
        out
    }

    /// The largest fraction of `step` that stays feasible, and the constraint met there.
    fn max_step(
        &self,
        coordinates: &[Coordinates],
        step: &[f64],
        taut: bool,
    ) -> (f64, Option<Blocking>) {
        let mut limit = f64::INFINITY;
        let mut blocking = None;
        let mut meet = |t: f64, what: Blocking| {
            if t < limit {
                limit = t;
                blocking = Some(what);
            }
        };
        let (mut lengths, mut growth) = (0.0, 0.0);
        let mut start = 0;
        for (i, c) in coordinates.iter().enumerate() {
            let here = start;
            start += c.dim();
            if c.mode == Mode::Closed {
                continue;
            }
            let geometry = &self.arm.segments()[i];
            let (d, dd) = (c.length(), step[here]);
            lengths += d;
            growth += dd;
            if dd < 0.0 {
                meet((d / -dd).max(0.0), Blocking::Close(i));
            }
            match c.mode {
                Mode::Free => {
                    let (s, ds) = (
                        Vector2::new(c.values[1], c.values[2]),
                        Vector2::new(step[here + 1], step[here + 2]),
                    );
                    // |s + t ds|^2 <= 1 and, with the plates, <= ((d + t dd) / (2 R_o))^2.
                    let unit =
                        first_crossing(ds.norm_squared(), 2.0 * s.dot(&ds), s.norm_squared() - 1.0);
                    if let Some(t) = unit {
                        meet(t, Blocking::Cone(i));
                    }
                    if self.workspace == Collisions::Exact {
                        let w = 0.5 / geometry.plate_radius;
                        let plate = first_crossing(
                            ds.norm_squared() - (dd * w).powi(2),
                            2.0 * (s.dot(&ds) - d * dd * w * w),
                            s.norm_squared() - (d * w).powi(2),
                        );
                        if let Some(t) = plate {
                            meet(t, Blocking::Cone(i));
                        }
                    }
                }
                Mode::Limit => {
                    let flat = 2.0 * geometry.plate_radius;
                    if self.workspace == Collisions::Exact && d < flat && dd > 0.0 {
                        meet((flat - d) / dd, Blocking::FoldFlat(i));
                    }
                }
                Mode::Closed => {}
            }
        }
        if !taut && growth > 0.0 {
            let t = ((self.tendon_length - lengths) / growth).max(0.0);
            if t <= 1.0 {
                meet(t, Blocking::Tendon);
            }
        }
        (limit, blocking)
    }

    /// Make `blocking` active (its constraint met by the step `work.step` just taken).
    fn activate(&self, work: &mut LoadedWorkspace, blocking: Blocking) -> Result<()> {
        let state = &mut work.state;
        match blocking {
            Blocking::Tendon => {
                state.taut = true;
                self.meet_tendon(&mut state.coordinates);
            }
            Blocking::Cone(i) => {
                let c = state.coordinates[i];
                let geometry = &self.arm.segments()[i];
                let (d, s) = (c.length(), Vector2::new(c.values[1], c.values[2]));
                if cone_radius(geometry, self.workspace, d) >= 1.0 {
                    // |s| = 1: the segment folds flat, no pose (Eq. 3 is undefined there).
                    return Err(match self.workspace {
                        Collisions::Exact => self.folded_flat(i),
                        _ => Error::NoPose {
                            segment: i + 1,
                            inclination_sine: s.norm(),
                        },
                    });
                }
                // At the apex (d = s = 0) the step says which way the plate tilts.
                let start = offset_of(&state.coordinates, i);
                let towards = if s.norm() > 0.0 {
                    s
                } else {
                    Vector2::new(work.step[start + 1], work.step[start + 2])
                };
                state.coordinates[i] = Coordinates::limited(d, towards.y.atan2(towards.x));
            }
            Blocking::Close(i) => {
                if self.workspace != Collisions::Exact {
                    // Without plates nothing stops the bending of a closed segment: no pose.
                    return Err(Error::NoPose {
                        segment: i + 1,
                        inclination_sine: f64::INFINITY,
                    });
                }
                state.coordinates[i] = Coordinates::closed();
                if state.taut {
                    self.meet_tendon(&mut state.coordinates);
                }
            }
            Blocking::FoldFlat(i) => return Err(self.folded_flat(i)),
        }
        Ok(())
    }

    fn folded_flat(&self, i: usize) -> Error {
        Error::NotDifferentiable {
            segment: i + 1,
            reason: "is folded flat (sin(inclination) = 1, where its length reaches 2 R_o and \
                     Eq. 3 stops bounding it)"
                .into(),
        }
    }

    /// The gradient with every segment in free coordinates `(d, s)` where it is (a closed
    /// one at `d = 0`, `s = 0`), evaluated into `work.trial`. A segment's partial derivatives
    /// do not depend on how the others are held (their poses are kept either way), so this
    /// one point gives every held segment's multiplier.
    fn freed_gradient(&self, work: &mut LoadedWorkspace, frames: bool) {
        work.moved.clear();
        let freed = work.state.coordinates.iter().enumerate();
        work.moved
            .extend(freed.map(|(i, c)| Coordinates::free(c.length(), self.bending(i, c))));
        self.evaluate_into(&work.moved, frames, &mut work.trial, &mut work.chain);
    }

    /// At a stationary point of the current active set: the constraint to release, if a
    /// multiplier has the wrong sign (the most wrong, relative to its scale).
    fn release(
        &self,
        work: &mut LoadedWorkspace,
        scale_force: f64,
        frames: bool,
    ) -> Option<Blocking> {
        let mut worst: Option<(f64, Blocking)> = None;
        let mut consider = |violation: f64, blocking: Blocking| {
            if violation > MULTIPLIER_TOLERANCE && worst.is_none_or(|(w, _)| violation > w) {
                worst = Some((violation, blocking));
            }
        };
        let taut = work.state.taut;
        let tension = if taut {
            Self::tension_at(&work.state.coordinates, &work.here.gradient)
        } else {
            0.0
        };
        if taut {
            // A tendon cannot push.
            consider(-tension / scale_force, Blocking::Tendon);
        }
        if work.state.coordinates.iter().all(|c| c.mode == Mode::Free) {
            return worst.map(|(_, blocking)| blocking);
        }
        // The multipliers, from the gradient with the segments freed where they are.
        self.freed_gradient(work, frames);
        let gradient = &work.trial.gradient;
        for (i, c) in work.state.coordinates.iter().enumerate() {
            if c.mode == Mode::Free {
                continue;
            }
            let s = self.bending(i, c);
            let start = 3 * i;
            let scale = 2.0 * self.arm.segments()[i].spring_radius * scale_force;
            match c.mode {
                Mode::Limit => {
                    // Positive: the plates would have to pull the segment outwards.
                    let radial =
                        Vector2::new(gradient[start + 1], gradient[start + 2]).dot(&s.normalize());
                    consider(radial / scale, Blocking::Cone(i));
                }
                Mode::Closed => {
                    // Opening runs up the edge of the plate cone, `s = d / (2 R_o) u` towards
                    // the steepest `u`: the slope there is `dPhi/dd + T - |grad_s Phi| / (2
                    // R_o)`; negative, opening lowers the potential.
                    let bending = Vector2::new(gradient[start + 1], gradient[start + 2]);
                    let slope = gradient[start] + tension
                        - bending.norm() * 0.5 / self.arm.segments()[i].plate_radius;
                    consider(-slope / scale_force, Blocking::Close(i));
                }
                Mode::Free => {}
            }
        }
        worst.map(|(_, blocking)| blocking)
    }

    /// Release `blocking`: a slack tendon, a segment off its limit, a closed segment opening
    /// on its plate limit (towards where its springs push it).
    fn release_one(&self, work: &mut LoadedWorkspace, blocking: Blocking, frames: bool) {
        match blocking {
            Blocking::Tendon => work.state.taut = false,
            Blocking::Cone(i) => {
                let c = work.state.coordinates[i];
                work.state.coordinates[i] = Coordinates::free(c.length(), self.bending(i, &c));
            }
            Blocking::Close(i) => {
                // Closed, its bending is 0: freed at the apex.
                self.freed_gradient(work, frames);
                let gradient = &work.trial.gradient;
                let downhill = -Vector2::new(gradient[3 * i + 1], gradient[3 * i + 2]);
                work.state.coordinates[i] = Coordinates::limited(0.0, downhill.y.atan2(downhill.x));
            }
            Blocking::FoldFlat(_) => {}
        }
    }

    /// The equilibrium at the state, checked: stable (the reduced Hessian positive
    /// semi-definite, definite unless a direction is neutral), every spring on a stiffening
    /// part of its law; the answer kept in `work`.
    fn finish(&self, work: &mut LoadedWorkspace) -> Result<()> {
        let frames = self.loads != Loads::none();
        self.evaluate_here(work, frames);
        let LoadedWorkspace {
            here,
            reduced,
            state,
            answer,
            ..
        } = work;
        let neutral = if reduced.prepare(&state.coordinates, state.taut, here, 1.0) {
            false
        } else {
            let eigen = reduced.to_matrices().0.symmetric_eigenvalues();
            if eigen.min() < -NEUTRAL * eigen.amax() {
                return Err(Error::Solver(
                    "the loads leave no stable equilibrium on the path from the unloaded \
                     pose (the potential's Hessian is not positive definite there)"
                        .into(),
                ));
            }
            true
        };
        if here.least_slope <= 0.0 {
            return Err(Error::InvalidOption {
                argument: "spring_law",
                message: format!(
                    "under these loads a spring reaches a compression where its law softens \
                     (f' = {} <= 0); the equilibrium is not unique there",
                    crate::error::show(here.least_slope)
                ),
            });
        }
        let open = state.coordinates.iter().any(|c| c.mode != Mode::Closed);
        let tendon_force = if state.taut && open {
            Self::tension_at(&state.coordinates, &here.gradient).max(0.0)
        } else {
            0.0
        };
        *answer = Answer {
            tendon_force,
            neutral,
        };
        Ok(())
    }

    /// Segment `i` of the equilibrium [`LoadedProblem::solve_in`] left in `work`.
    pub fn solved_segment(&self, work: &LoadedWorkspace, i: usize) -> SegmentPose {
        let c = &work.state.coordinates[i];
        SegmentPose {
            length: c.length(),
            s: self.bending(i, c),
            // A closed segment's plates are together: on their limit (as the exact modes say).
            at_limit: c.mode != Mode::Free && self.workspace == Collisions::Exact,
        }
    }

    /// The equilibrium [`LoadedProblem::solve_in`] left in `work`, with what its derivatives
    /// need (the potential's derivatives and the tip's Jacobian there).
    pub fn equilibrium(&self, work: &mut LoadedWorkspace) -> LoadedEquilibrium {
        self.evaluate_here(work, true);
        let n = work.state.coordinates.len();
        LoadedEquilibrium {
            segments: (0..n).map(|i| self.solved_segment(work, i)).collect(),
            tendon_force: work.answer.tendon_force,
            energy: work.here.energy,
            potential: work.here.potential,
            coordinates: work.state.coordinates.clone(),
            tendon_taut: work.state.taut,
            neutral: work.answer.neutral,
            evaluation: work.here.to_evaluation(),
        }
    }
}

impl LoadedWorkspace {
    /// The tendon force of the last solve, N (0 when slack).
    pub fn tendon_force(&self) -> f64 {
        self.answer.tendon_force
    }

    /// The springs' energy of the last solve, N mm.
    pub fn energy(&self) -> f64 {
        self.here.energy
    }

    /// The total potential of the last solve (springs less the loads' work), N mm.
    pub fn potential(&self) -> f64 {
        self.here.potential
    }
}

#[cfg(test)]
mod tests {
    use crate::model::Configuration;
    use nalgebra::{DVector, Vector2, Vector3};

    use super::super::problem::{
        offsets, Coordinates, LoadedEquilibrium, LoadedProblem, Loads, Mode, TendonHold,
    };
    use crate::kinematics::{forward, forward_loaded, ArmPose};
    use crate::model::{ArmGeometry, Collisions, Model, SpringLaw};
    use crate::paper::SegmentPose;
    use crate::test_support::{loaded_arm, Rng};

    fn law(trial: usize) -> SpringLaw {
        if trial % 3 == 2 {
            SpringLaw::polynomial(&[0.02, 0.001]).unwrap()
        } else {
            SpringLaw::Linear
        }
    }

    /// The loaded equilibrium of one configuration, through `forward_loaded`.
    fn loaded(
        arm: &ArmGeometry,
        stiffness: &[f64],
        tendon: f64,
        loads: Loads,
    ) -> crate::Result<(LoadedEquilibrium, ArmPose)> {
        let mut pose = ArmPose::new(arm);
        let equilibrium = forward_loaded(
            &Configuration::new(arm, stiffness, tendon, Model::exact()),
            loads,
            &mut pose,
        )?;
        Ok((equilibrium, pose))
    }

    /// Without loads the potential is the springs' energy, whose minimum under the tendon the
    /// exact forward finds by another method (a monotone search on the tendon force, segment
    /// by segment). Newton started away from it (every segment shorter, bent differently, the
    /// tendon slack) ends there: lengths, bending, the plate limits and the tendon force.
    #[test]
    fn without_loads_newton_from_elsewhere_reaches_the_force_search_minimum() {
        let mut rng = Rng(91);
        let mut limited = 0;
        for trial in 0..18 {
            let n = 1 + trial % 3;
            let (arm, stiffness, mut tendon) = loaded_arm(&mut rng, n, law(trial), false);
            if trial % 2 == 1 {
                tendon = arm.rest_length_total() * rng.uniform(0.3, 0.5);
            }
            let mut pose = ArmPose::new(&arm);
            forward(
                &Configuration::new(&arm, &stiffness, tendon, Model::exact()),
                &mut pose,
            )
            .unwrap();
            let start: Vec<SegmentPose> = pose
                .segments
                .iter()
                .zip(arm.segments())
                .map(|(segment, geometry)| {
                    let length = 0.85 * segment.length;
                    let reach = 0.3 * geometry.max_inclination_sine(length);
                    let nudge =
                        Vector2::new(rng.uniform(-reach, reach), rng.uniform(-reach, reach));
                    SegmentPose {
                        length,
                        s: segment.s * 0.4 + nudge * 0.5,
                        at_limit: false,
                    }
                })
                .collect();
            let problem =
                LoadedProblem::new(&arm, &stiffness, tendon, Loads::none(), Collisions::Exact);
            let found = problem.solve(&start, false).unwrap();
            for (i, (ours, theirs)) in found.segments.iter().zip(&pose.segments).enumerate() {
                assert!(
                    (ours.length - theirs.length).abs() < 1e-8 * arm.rest_length_total(),
                    "{trial} segment {i}: d = {} vs {}",
                    ours.length,
                    theirs.length
                );
                assert!((ours.s - theirs.s).norm() < 1e-8, "{trial} segment {i}: s");
                assert_eq!(ours.at_limit, theirs.at_limit, "{trial} segment {i}");
            }
            let force = pose.tendon_force;
            assert!(
                (found.tendon_force - force).abs() < 1e-7 * (1.0 + force),
                "{trial}"
            );
            assert!((found.energy - pose.energy).abs() < 1e-9 * (1.0 + pose.energy));
            limited += pose.segments.iter().filter(|s| s.at_limit).count();
        }
        assert!(
            limited >= 4,
            "only {limited} segments on their plate limits"
        );
    }

    /// The first-order conditions at the answer, read off the potential's values alone
    /// (central differences, not the solver's gradient): stationary along every move the
    /// active constraints allow, curving up along each; a taut tendon's reported force is the
    /// multiplier `-dPhi/dd_i` of every open segment's length, and it pulls (`>= 0`); a slack
    /// one leaves `sum d < l_t`; and a plate limit only pushes (bending a held segment back
    /// inwards does not lower the potential).
    #[test]
    fn the_answer_satisfies_the_optimality_conditions() {
        let mut rng = Rng(92);
        let (mut held, mut taut, mut slack, mut checked) = (0, 0, 0, 0);
        for trial in 0..30 {
            let n = 1 + trial % 3;
            let (arm, stiffness, mut tendon) = loaded_arm(&mut rng, n, law(trial), true);
            if trial % 2 == 1 {
                // Short tendons bend the segments onto their plate limits.
                tendon = arm.rest_length_total() * rng.uniform(0.3, 0.5);
            } else if trial % 4 == 0 {
                // Longer than the arm and pushed down: slack.
                tendon = arm.rest_length_total() * 1.05;
            }
            let loads = Loads {
                tip_force: Vector3::new(
                    rng.uniform(-2.0, 2.0),
                    rng.uniform(-2.0, 2.0),
                    if trial % 4 == 0 {
                        -3.0
                    } else {
                        rng.uniform(-3.0, 3.0)
                    },
                ),
                gravity: Vector3::new(rng.uniform(-5.0, 5.0), 0.0, -9.81),
            };
            let Ok((found, _)) = loaded(&arm, &stiffness, tendon, loads) else {
                continue;
            };
            checked += 1;
            let problem = LoadedProblem::new(&arm, &stiffness, tendon, loads, Collisions::Exact);
            let z = found.coordinates.clone();
            let phi = |coordinates: &[Coordinates]| problem.evaluate(coordinates).0;
            let total: usize = z.iter().map(|c| c.dim()).sum();
            let starts = offsets(&z);
            let open: Vec<usize> = (0..n).filter(|&i| z[i].mode != Mode::Closed).collect();
            let unit = |index: usize| {
                let mut u = DVector::zeros(total);
                u[index] = 1.0;
                u
            };
            let force_scale = stiffness.iter().sum::<f64>() * arm.rest_length_total()
                + loads.tip_force.norm()
                + 10.0;
            // Far above the differences' rounding (~1e-16 |Phi| / h), far below a force.
            let tolerance = 1e-9 * force_scale * arm.rest_length_total();
            let slope = |u: &DVector<f64>, h: f64| {
                (phi(&problem.moved(&z, u, h)) - phi(&problem.moved(&z, u, -h))) / (2.0 * h)
            };
            // The moves the active set allows: every bending coordinate, and the lengths
            // (paired with the last open one's when the tendon is taut).
            let mut moves = Vec::new();
            for &i in &open {
                for a in 1..z[i].dim() {
                    moves.push(unit(starts[i] + a));
                }
                if !found.tendon_taut {
                    moves.push(unit(starts[i]));
                } else if i != *open.last().unwrap() {
                    moves.push(unit(starts[i]) - unit(starts[*open.last().unwrap()]));
                }
            }
            for u in &moves {
                let g = slope(u, 1e-5);
                assert!(g.abs() <= tolerance, "{trial}: dPhi = {g} along {u}");
                let h = 1e-4;
                let curvature = (phi(&problem.moved(&z, u, h)) - 2.0 * phi(&z)
                    + phi(&problem.moved(&z, u, -h)))
                    / (h * h);
                assert!(
                    curvature >= -1e-3 * force_scale,
                    "{trial}: curvature {curvature}"
                );
            }
            assert!(found.tendon_force >= 0.0);
            let lengths: f64 = z.iter().map(|c| c.length()).sum();
            if found.tendon_taut {
                taut += 1;
                for &i in &open {
                    let g = slope(&unit(starts[i]), 1e-5);
                    assert!(
                        (g + found.tendon_force).abs() <= tolerance,
                        "{trial} segment {i}: dPhi/dd = {g}, tendon force {}",
                        found.tendon_force
                    );
                }
            } else {
                slack += 1;
                assert_eq!(found.tendon_force, 0.0);
                assert!(
                    lengths < tendon,
                    "{trial}: slack with sum d = {lengths} >= {tendon}"
                );
            }
            for &i in &open {
                if z[i].mode != Mode::Limit {
                    continue;
                }
                held += 1;
                let s = problem.bending(i, &z[i]);
                let at = |shrink: f64| {
                    let mut freed = z.clone();
                    freed[i] = Coordinates::free(z[i].length(), s * (1.0 - shrink));
                    phi(&freed)
                };
                let inwards = (at(1e-6) - at(0.0)) / 1e-6;
                assert!(inwards >= -tolerance, "{trial} segment {i}: {inwards}");
            }
        }
        assert!(
            checked >= 25 && taut >= 10 && slack >= 4 && held >= 5,
            "{checked} states: {taut} taut, {slack} slack, {held} segments held"
        );
    }

    /// Linear response: from the unloaded pose a small tip force `F` moves the tip by `C F`,
    /// `C` the compliance at the unloaded pose (`tip_compliance`, by implicit differentiation)
    /// and the move by the continuation solve, to second order: ten times the force, about a
    /// hundred times the error.
    #[test]
    fn a_small_tip_force_moves_the_tip_by_the_compliance() {
        let mut rng = Rng(93);
        let mut tested = 0;
        for trial in 0..24 {
            let n = 1 + trial % 3;
            let (arm, stiffness, tendon) = loaded_arm(&mut rng, n, law(trial), false);
            let (rest, pose) = loaded(&arm, &stiffness, tendon, Loads::none()).unwrap();
            let compliance = rest.tip_compliance(TendonHold::Length).unwrap();
            let direction = Vector3::new(
                rng.uniform(-1.0, 1.0),
                rng.uniform(-1.0, 1.0),
                rng.uniform(-1.0, 1.0),
            )
            .normalize();
            let mut errors = Vec::new();
            let mut same_set = true;
            for size in [1e-2, 1e-3] {
                let force = direction * size;
                let loads = Loads {
                    tip_force: force,
                    gravity: Vector3::zeros(),
                };
                let (there, moved) = loaded(&arm, &stiffness, tendon, loads).unwrap();
                same_set &= there.tendon_taut == rest.tendon_taut
                    && there
                        .segments
                        .iter()
                        .zip(&rest.segments)
                        .all(|(a, b)| a.at_limit == b.at_limit);
                let predicted = compliance * force;
                let error = (moved.tip().origin - pose.tip().origin - predicted).norm();
                assert!(
                    error <= 0.05 * predicted.norm() + 1e-9,
                    "{trial}: {error} off a move of {}",
                    predicted.norm()
                );
                errors.push(error);
            }
            if !same_set {
                continue; // A limit met on the way: the response has a kink there.
            }
            tested += 1;
            assert!(
                errors[1] * 30.0 <= errors[0] || errors[1] < 1e-10,
                "{trial}: errors {errors:?} do not shrink quadratically"
            );
        }
        assert!(tested >= 18, "{tested}");
    }

    /// The tendon is one-sided. A straight arm of even rings under an axial tip force keeps
    /// straight, each segment an axial spring of `K_i = sum k` (Eq. 17): with a tendon
    /// compressing it by `T0 = (sum l0 - l_t) / sum 1/K_i` (Eq. 18), a pull `P` away from the
    /// base leaves the lengths and raises the tension to `T0 + P`; a push below `T0` lowers
    /// it to `T0 - P`; a push beyond `T0` slackens the tendon, `d_i = l0_i - P / K_i` and
    /// `sum d < l_t`.
    #[test]
    fn a_push_beyond_the_tendon_force_slackens_it() {
        let mut rng = Rng(94);
        for trial in 0..12 {
            let n = 1 + trial % 3;
            let rest: Vec<f64> = (0..n).map(|_| rng.uniform(20.0, 30.0)).collect();
            // Springs far enough out (R = 20 mm) that the pushes stay well below buckling.
            let arm = ArmGeometry::new(6, &rest, &vec![20.0; n], &vec![30.0; n])
                .unwrap()
                .with_plate_thickness(&vec![1.0; n])
                .unwrap();
            let rings: Vec<f64> = (0..n).map(|_| rng.uniform(1.0, 2.0)).collect();
            let stiffness: Vec<f64> = rings.iter().flat_map(|&k| [k; 6]).collect();
            let axial: Vec<f64> = rings.iter().map(|k| 6.0 * k).collect();
            let compliance: f64 = axial.iter().map(|k| 1.0 / k).sum();
            let tendon = arm.rest_length_total() * rng.uniform(0.97, 0.99);
            let t0 = (arm.rest_length_total() - tendon) / compliance;
            let axial_tip = |force: f64| {
                let loads = Loads {
                    tip_force: Vector3::new(0.0, 0.0, force),
                    gravity: Vector3::zeros(),
                };
                loaded(&arm, &stiffness, tendon, loads).unwrap()
            };
            let (unloaded, _) = axial_tip(0.0);
            assert!((unloaded.tendon_force - t0).abs() < 1e-9 * t0, "{trial}");
            let unloaded_lengths: Vec<f64> = unloaded.segments.iter().map(|s| s.length).collect();
            for (force, tension) in [(0.7 * t0, 1.7 * t0), (-0.6 * t0, 0.4 * t0)] {
                let (found, pose) = axial_tip(force);
                assert!(found.tendon_taut, "{trial} {force}");
                assert!(
                    (found.tendon_force - tension).abs() < 1e-8 * t0,
                    "{trial}: tension {} under {force} N, expected {tension}",
                    found.tendon_force
                );
                for (segment, &d) in found.segments.iter().zip(&unloaded_lengths) {
                    assert!((segment.length - d).abs() < 1e-9 * d);
                    assert!(segment.s.norm() < 1e-9);
                }
                assert!((pose.tip().origin.z - (tendon + n as f64)).abs() < 1e-9 * tendon);
            }
            let push = 1.5 * t0;
            let (found, pose) = axial_tip(-push);
            assert!(!found.tendon_taut, "{trial}: still taut under {push} N");
            assert_eq!(found.tendon_force, 0.0);
            let mut total = 0.0;
            for (i, segment) in found.segments.iter().enumerate() {
                let expected = rest[i] - push / axial[i];
                assert!(
                    (segment.length - expected).abs() < 1e-9 * rest[i],
                    "{trial} segment {i}: {} vs {expected}",
                    segment.length
                );
                assert!(segment.s.norm() < 1e-9, "{trial} segment {i} bends");
                total += segment.length;
            }
            assert!(
                total < tendon && (tendon - total - 0.5 * t0 * compliance).abs() < 1e-9 * tendon
            );
            assert!((pose.tip().origin.z - (total + n as f64)).abs() < 1e-9 * tendon);
        }
    }

    /// One pose (its workspace) reused along a sweep gives every configuration bit for bit
    /// what a fresh pose gives: nothing of one solve leaks into the next. The sweep shortens
    /// the tendon from slack (every configuration then starts from the same straight pose
    /// whatever its rings) across the plate limits, under gravity and under a nonlinear law
    /// without load; and without load the one Newton solve is the force search's minimum
    /// (no continuation needed), to 1e-8 mm.
    #[test]
    fn a_reused_workspace_is_a_fresh_one_along_a_sweep_across_the_plate_limit() {
        use crate::kinematics::forward_loaded_pose;
        let mut rng = Rng(95);
        let law = SpringLaw::polynomial(&[0.02]).unwrap();
        let gravity = Loads {
            tip_force: Vector3::zeros(),
            gravity: Vector3::new(0.0, 0.0, -9.81),
        };
        let arm = ArmGeometry::new(6, &[31.0; 3], &[25.0; 3], &[63.0; 3])
            .unwrap()
            .with_plate_thickness(&[4.0; 3])
            .unwrap()
            .with_plate_masses(&[0.058; 3])
            .unwrap();
        let law_arm = ArmGeometry::new(6, &[31.0; 3], &[25.0; 3], &[63.0; 3])
            .unwrap()
            .with_spring_laws(&[law])
            .unwrap();
        let (mut reused, mut reused_law) = (ArmPose::new(&arm), ArmPose::new(&law_arm));
        let (mut limited, mut slack) = (0, 0);
        for step in 0..60 {
            let tendon = 100.0 - 70.0 * step as f64 / 59.0;
            let stiffness: Vec<f64> = (0..18).map(|_| rng.uniform(0.5, 2.0)).collect();
            for (arm, loads, pose) in [
                (&arm, gravity, &mut reused),
                (&law_arm, Loads::none(), &mut reused_law),
            ] {
                let configuration = Configuration::new(arm, &stiffness, tendon, Model::exact());
                let mut fresh = ArmPose::new(arm);
                let ours = if loads == Loads::none() {
                    forward(&configuration, pose).map(|_| ())
                } else {
                    forward_loaded_pose(&configuration, loads, pose)
                };
                let theirs = if loads == Loads::none() {
                    forward(&configuration, &mut fresh).map(|_| ())
                } else {
                    forward_loaded_pose(&configuration, loads, &mut fresh)
                };
                assert_eq!(ours.is_ok(), theirs.is_ok(), "{step}");
                if ours.is_err() {
                    continue;
                }
                assert_eq!(pose.tip().origin, fresh.tip().origin, "{step}");
                assert_eq!(pose.tendon_force, fresh.tendon_force, "{step}");
                assert_eq!(pose.energy, fresh.energy, "{step}");
                limited += pose.segments.iter().filter(|s| s.at_limit).count();
                slack += usize::from(pose.tendon_force == 0.0);
            }
            // Without load: the force search over law segments, an independent solver.
            let mut searched = reused_law.clone();
            crate::kinematics::law_lengths_by_force_search_for_tests(
                &law_arm,
                &stiffness,
                tendon,
                &mut searched,
            );
            for (d, s) in searched.lengths().iter().zip(&reused_law.segments) {
                assert!((d - s.length).abs() < 1e-8, "{step}: {d} vs {}", s.length);
            }
        }
        assert!(
            limited > 20 && slack > 4,
            "{limited} limited, {slack} slack"
        );
    }

    /// An axisymmetric arm (every ring uniform, linear springs) pushed along its axis past
    /// buckling, with a slack tendon, its plates weightless or heavy under gravity along the
    /// axis: the straight pose is a saddle, and the bent pose the solve finds can turn freely
    /// about the axis, a neutral direction that rounding puts on either side of zero on the way.
    /// Over many rings and pushes the solve ends at a stable bent pose of lower potential than
    /// the straight one, where segment `i` carries `F_i = P + g sum_(j >= i) m_j`:
    /// `sum F_i^2 / (12 k_i) + P z_tip + g sum m_j z_j`, with `d_i = l0 - F_i / (6 k_i)` and
    /// `z_j` plate `j`'s centre.
    #[test]
    fn an_axisymmetric_arm_past_buckling_bends_whatever_the_rounding() {
        let mut rng = Rng(96);
        let (thickness, g) = (4.0, 9.81);
        for trial in 0..60 {
            let masses = if trial % 2 == 0 {
                [0.0; 3]
            } else {
                [0.03, 0.05, 0.04]
            };
            let arm = ArmGeometry::new(6, &[20.0; 3], &[8.0; 3], &[30.0; 3])
                .unwrap()
                .with_plate_thickness(&[thickness; 3])
                .unwrap()
                .with_plate_masses(&masses)
                .unwrap();
            let rings: Vec<f64> = (0..3).map(|_| rng.uniform(0.8, 1.2)).collect();
            let stiffness: Vec<f64> = rings.iter().flat_map(|&k| [k; 6]).collect();
            let push = rng.uniform(3.0, 5.0) * rings.iter().cloned().fold(f64::INFINITY, f64::min);
            let loads = Loads {
                tip_force: Vector3::new(0.0, 0.0, -push),
                gravity: Vector3::new(0.0, 0.0, -g),
            };
            let (found, pose) = loaded(&arm, &stiffness, 300.0, loads)
                .unwrap_or_else(|error| panic!("{trial} (push {push} N): {error}"));
            let tip = pose.tip().origin;
            assert!(tip.xy().norm() > 10.0, "{trial}: not bent, tip {tip:?}");
            let (mut straight, mut height) = (0.0, 0.0);
            for (i, &k) in rings.iter().enumerate() {
                let carried = push + g * masses[i..].iter().sum::<f64>();
                straight += carried * carried / (12.0 * k);
                height += 20.0 - carried / (6.0 * k) + thickness;
                straight += g * masses[i] * (height - 0.5 * thickness);
            }
            straight += push * height;
            assert!(
                found.potential < straight,
                "{trial}: {} >= {straight}",
                found.potential
            );
            assert!(!found.tendon_taut, "{trial}");
        }
    }
}
