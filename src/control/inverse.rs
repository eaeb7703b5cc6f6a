//! The direct stiffness solve (not in the paper): at a fixed segment length the
//! equilibrium condition `A xi* + B = M(xi*) K = 0` (Eq. 14-16, 19) is linear in `K`, so the
//! ring that puts a free tip exactly at `xi*` is one QP.

use crate::model::Configuration;
use nalgebra::{DMatrix, DVector, Vector2, Vector3};

use crate::derivatives::{position_jacobian, PositionJacobian};
use crate::error::{Error, Result};
use crate::kinematics::{forward, ArmPose};
use crate::model::{ArmGeometry, Model, SegmentGeometry};
use crate::paper::{bending_scale, shortest_tendon};
use crate::solvers::{BoxQp, QpOutcome, RepeatedBoxQp};

/// Per-spring stiffness bounds, N/mm, for one ring or a whole arm (segment-major), checked by
/// [`crate::model::validate::check_bounds`] where they enter.
#[derive(Debug, Clone, Copy)]
pub struct SpringBounds<'a> {
    /// Lower bounds, N/mm.
    pub lower: &'a [f64],
    /// Upper bounds, N/mm.
    pub upper: &'a [f64],
}

impl SpringBounds<'_> {
    /// The middle of the bounds, spring by spring.
    pub fn middle(&self) -> Vec<f64> {
        self.lower
            .iter()
            .zip(self.upper)
            .map(|(lo, hi)| 0.5 * (lo + hi))
            .collect()
    }
}

/// The ring stiffness closest to `reference` (N/mm) with `M(xi*) K = 0` and
/// `lower <= K <= upper`, for tip `xi*` (mm) at segment length `length` (mm).
/// [`QpOutcome::Infeasible`] means no ring within the bounds holds the tip there.
pub fn ring_for_tip(
    geometry: &SegmentGeometry,
    directions: &[[f64; 2]],
    tip: Vector2<f64>,
    length: f64,
    bounds: SpringBounds<'_>,
    reference: &[f64],
) -> Result<QpOutcome> {
    let n = directions.len();
    let c = bending_scale(geometry, length);
    // Row-scale M so the equality is well conditioned whatever the length scale.
    let scale = 1.0 / (tip.norm() + c.abs()).max(f64::MIN_POSITIVE);
    let mut m = DMatrix::<f64>::zeros(2, n);
    for (v, &[ex, ey]) in directions.iter().enumerate() {
        let weight = (ex * tip.x + ey * tip.y + c) * scale;
        m[(0, v)] = ex * weight;
        m[(1, v)] = ey * weight;
    }
    let hessian = DMatrix::<f64>::identity(n, n) * 2.0;
    let linear = DVector::from_iterator(n, reference.iter().map(|r| -2.0 * r));
    BoxQp {
        hessian: &hessian,
        linear: &linear,
        equality: Some(&m),
        inequality: None,
        lower: bounds.lower,
        upper: bounds.upper,
    }
    .solve()
}

/// How far a one-segment tip can lean in direction `angle` (radians from +x) at segment length
/// `length` with ring stiffness within `[lower, upper]`, under the paper's rule: the largest
/// `rho` such that a free equilibrium (Eq. 14) lies at `rho (cos, sin)`, capped at the
/// plate-collision radius `d^2 / (2 R_o)` (a free tip beyond it is projected onto it). Bisection
/// on `rho` with the feasibility of the direct solve; `rho` is resolved to `1e-9 d`.
pub fn reach_along(
    geometry: &SegmentGeometry,
    directions: &[[f64; 2]],
    bounds: SpringBounds<'_>,
    length: f64,
    angle: f64,
) -> Result<f64> {
    let unit = Vector2::new(angle.cos(), angle.sin());
    let cap = geometry.max_inclination_sine(length) * length;
    let reference = bounds.middle();
    // At the boundary the feasibility QP is degenerate and the interior-point solver may stop
    // without a verdict: count that as outside, which errs by at most the bisection step.
    let feasible = |rho: f64| -> Result<bool> {
        match ring_for_tip(geometry, directions, unit * rho, length, bounds, &reference) {
            Ok(QpOutcome::Solved(_)) => Ok(true),
            Ok(QpOutcome::Infeasible) | Err(Error::Solver(_)) => Ok(false),
            Err(other) => Err(other),
        }
    };
    if feasible(cap)? {
        return Ok(cap);
    }
    let (mut inside, mut outside) = (0.0, cap);
    while outside - inside > 1e-9 * length {
        let middle = 0.5 * (inside + outside);
        if feasible(middle)? {
            inside = middle;
        } else {
            outside = middle;
        }
    }
    Ok(inside)
}

/// The tendon of a whole-arm stiffness solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TendonChoice {
    /// The tendon stays at this length, mm.
    Fixed(f64),
    /// Chosen by the solve within `[low, high]` mm, starting at `start`.
    Free {
        /// Shortest tendon, mm.
        low: f64,
        /// Longest tendon, mm.
        high: f64,
        /// Where the solve starts, mm.
        start: f64,
    },
}

/// What [`solve_arm_stiffness`] solves.
#[derive(Debug, Clone, Copy)]
pub struct ArmSolve<'a> {
    /// The end-effector target, mm.
    pub target: Vector3<f64>,
    /// The stiffness bounds.
    pub bounds: SpringBounds<'a>,
    /// The stiffness to start from and stay close to, N/mm.
    pub reference: &'a [f64],
    /// Fixed or chosen tendon.
    pub tendon: TendonChoice,
    /// The model the target is reached in.
    pub options: Model,
    /// The accepted end-effector error, mm.
    pub tol: f64,
    /// Gauss-Newton iterations at most.
    pub max_iterations: usize,
}

/// Result of [`solve_arm_stiffness`].
#[derive(Debug, Clone, PartialEq)]
pub struct ArmSolution {
    /// The stiffness found, N/mm, segment-major.
    pub stiffness: Vec<f64>,
    /// The tendon length, mm.
    pub tendon: f64,
    /// `|P - target|` at the end, mm.
    pub residual: f64,
    /// Iterations taken.
    pub iterations: usize,
}

/// Stiffness (and tendon) putting the end effector of an arm at `target` (mm): a bounded
/// Gauss-Newton iteration on the whole-arm Jacobian from `reference`, each step the box QP
/// `min |J delta + r|^2 + rho |delta|^2` within the bounds (the damping vanishes at a solution,
/// so the residual goes to zero where the target is reachable), with a backtracking line search.
/// Returns the last iterate; `residual > tol` means the local search found no solution.
/// `keep_going` is asked every 50 ms of work whether to go on (`false`: [`Error::Interrupted`]).
pub fn solve_arm_stiffness(
    arm: &ArmGeometry,
    problem: &ArmSolve<'_>,
    keep_going: &mut dyn FnMut() -> bool,
) -> Result<ArmSolution> {
    let mut asked = std::time::Instant::now();
    let mut interrupted = move || -> bool {
        if asked.elapsed() < std::time::Duration::from_millis(50) {
            return false;
        }
        asked = std::time::Instant::now();
        !keep_going()
    };
    let ArmSolve {
        target,
        bounds: SpringBounds { lower, upper },
        reference,
        tendon,
        options,
        tol,
        max_iterations,
    } = *problem;
    let target = &target;
    let n = arm.n_stiffness();
    let moves = matches!(tendon, TendonChoice::Free { .. });
    let columns = n + usize::from(moves);
    let mut stiffness: Vec<f64> = reference
        .iter()
        .zip(lower.iter().zip(upper))
        .map(|(r, (lo, hi))| r.clamp(*lo, *hi))
        .collect();
    let mut length = match tendon {
        TendonChoice::Fixed(l) => l,
        TendonChoice::Free { low, high, start } => start.clamp(low, high),
    };
    let mut pose = ArmPose::new(arm);
    let mut work = PositionJacobian::new(arm);
    let mut qp = RepeatedBoxQp::default();
    let residual_at = |k: &[f64], l: f64, pose: &mut ArmPose| -> Result<f64> {
        forward(&Configuration::new(arm, k, l, options), pose)?;
        Ok((pose.tip().origin - target).norm())
    };
    let mut residual = f64::INFINITY;
    let mut damping = 1e-9;
    for iteration in 0..max_iterations {
        let jac = position_jacobian(
            &Configuration::new(arm, &stiffness, length, options),
            &mut pose,
            &mut work,
            moves,
        )?;
        let r = pose.tip().origin - target;
        residual = r.norm();
        if residual <= tol {
            return Ok(ArmSolution {
                stiffness,
                tendon: length,
                residual,
                iterations: iteration,
            });
        }
        let mut lo: Vec<f64> = (0..n).map(|i| lower[i] - stiffness[i]).collect();
        let mut hi: Vec<f64> = (0..n).map(|i| upper[i] - stiffness[i]).collect();
        if let TendonChoice::Free { low, high, .. } = tendon {
            let admissible = shortest_tendon(
                arm.segments().iter().map(|s| s.rest_length),
                pose.axial_stiffness(),
            ) * 1.001;
            lo.push((low.max(admissible) - length).min(0.0));
            hi.push((high - length).max(0.0));
        }
        let normal = jac.transpose() * &jac;
        let scale = normal.trace() / columns as f64 + f64::MIN_POSITIVE;
        let linear = jac.transpose() * DVector::from_column_slice(r.as_slice()) * 2.0;
        // Levenberg-Marquardt: damping relative to J^T J, lowered after a successful step and
        // raised (retrying from the same point) when a step does not lower the residual.
        let mut accepted = false;
        for _ in 0..24 {
            if interrupted() {
                return Err(Error::Interrupted);
            }
            let hessian = (&normal + DMatrix::identity(columns, columns) * (damping * scale)) * 2.0;
            let QpOutcome::Solved(step) = qp.solve(&hessian, &linear, &lo, &hi)? else {
                return Err(Error::Solver(
                    "the Gauss-Newton step QP was infeasible".into(),
                ));
            };
            let trial: Vec<f64> = (0..n)
                .map(|i| (stiffness[i] + step[i]).clamp(lower[i], upper[i]))
                .collect();
            let trial_length = if moves { length + step[n] } else { length };
            if let Ok(value) = residual_at(&trial, trial_length, &mut pose) {
                if value < residual {
                    stiffness = trial;
                    length = trial_length;
                    damping = (damping * 0.1).max(1e-12);
                    accepted = true;
                    break;
                }
            }
            damping *= 10.0;
        }
        if !accepted {
            break;
        }
    }
    let residual = residual_at(&stiffness, length, &mut pose).unwrap_or(residual);
    Ok(ArmSolution {
        stiffness,
        tendon: length,
        residual,
        iterations: max_iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{ArmGeometry, Model};

    #[test]
    fn the_solved_ring_puts_the_tip_there() {
        let arm = ArmGeometry::new(6, &[10.0], &[8.0], &[8.0]).unwrap();
        let target = Vector2::new(0.9, 0.3);
        let length = (0.9f64 * 0.9 + 0.3 * 0.3 + 4.5 * 4.5).sqrt();
        let QpOutcome::Solved(k) = ring_for_tip(
            &arm.segments()[0],
            arm.directions(0),
            target,
            length,
            SpringBounds {
                lower: &[0.05; 6],
                upper: &[2.0; 6],
            },
            &[1.0; 6],
        )
        .unwrap() else {
            panic!("reachable")
        };
        let mut pose = ArmPose::new(&arm);
        forward(
            &Configuration::new(&arm, &k, length, Model::paper()),
            &mut pose,
        )
        .unwrap();
        assert!(
            (pose.segments[0].xi() - target).norm() < 1e-7,
            "{:?}",
            pose.segments[0].xi()
        );
        // Far outside what the bounds allow: infeasible.
        let far = ring_for_tip(
            &arm.segments()[0],
            arm.directions(0),
            Vector2::new(3.0, 0.0),
            length,
            SpringBounds {
                lower: &[0.9; 6],
                upper: &[1.1; 6],
            },
            &[1.0; 6],
        )
        .unwrap();
        assert!(matches!(far, QpOutcome::Infeasible));
    }

    #[test]
    fn reach_boundary_points_are_feasible_and_beyond_is_not() {
        let arm = ArmGeometry::new(6, &[10.0], &[8.0], &[8.0]).unwrap();
        let geometry = &arm.segments()[0];
        let (lo, hi) = ([0.3; 6], [1.2; 6]);
        for angle in [0.0f64, 0.7, 2.0, 4.0] {
            let bounds = SpringBounds {
                lower: &lo,
                upper: &hi,
            };
            let rho = reach_along(geometry, arm.directions(0), bounds, 6.0, angle).unwrap();
            assert!(rho > 0.0);
            let unit = Vector2::new(angle.cos(), angle.sin());
            let at = ring_for_tip(
                geometry,
                arm.directions(0),
                unit * rho * 0.999,
                6.0,
                SpringBounds {
                    lower: &lo,
                    upper: &hi,
                },
                &[0.75; 6],
            )
            .unwrap();
            let past = ring_for_tip(
                geometry,
                arm.directions(0),
                unit * rho * 1.01,
                6.0,
                SpringBounds {
                    lower: &lo,
                    upper: &hi,
                },
                &[0.75; 6],
            )
            .unwrap();
            assert!(matches!(at, QpOutcome::Solved(_)) && matches!(past, QpOutcome::Infeasible));
        }
    }

    #[test]
    fn arm_solve_hits_a_reachable_target() {
        let arm = ArmGeometry::new(6, &[31.0; 3], &[25.0; 3], &[63.0; 3]).unwrap();
        let truth: Vec<f64> = (0..18).map(|i| 0.5 + 0.1 * ((i * 7) % 11) as f64).collect();
        let mut pose = ArmPose::new(&arm);
        forward(
            &Configuration::new(&arm, &truth, 60.0, Model::paper()),
            &mut pose,
        )
        .unwrap();
        let target = pose.tip().origin;
        let solution = solve_arm_stiffness(
            &arm,
            &ArmSolve {
                target,
                bounds: SpringBounds {
                    lower: &[0.3; 18],
                    upper: &[3.0; 18],
                },
                reference: &[1.0; 18],
                tendon: TendonChoice::Free {
                    low: 30.0,
                    high: 93.0,
                    start: 70.0,
                },
                options: Model::paper(),
                tol: 1e-9,
                max_iterations: 100,
            },
            &mut || true,
        )
        .unwrap();
        assert!(solution.residual <= 1e-9, "{solution:?}");
        assert!(solution.stiffness.iter().all(|&k| (0.3..=3.0).contains(&k)));
    }
}
