//! One controller step's rates as a small QP: the box (bounds within a horizon, the rate
//! limit), the damped least-squares fit, the barrier rows, the whole-step slowing and the
//! null-space drift. What `StiffnessController` solves each step.

use nalgebra::{DMatrix, DVector};

use crate::error::{Error, Result};
use crate::model::validate::named_options;
use crate::solvers::{BoxQp, QpOutcome};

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

named_options!(ControlMethod, "method", {
    Qp => "qp",
    Pinv => "pinv",
    Lyapunov => "lyapunov",
});

/// The damping of several segments' steps by default: `lambda = 0.02 sigma_max` of the
/// (rate-scaled) Jacobian. A direction of the tip at most 5x weaker than the strongest is
/// tracked at 99% of the gain or more (`sigma^2 / (sigma^2 + lambda^2)`); weaker ones smoothly
/// less, instead of with the huge rates that drive the springs from bound to bound.
pub const DEFAULT_DAMPING: f64 = 0.02;

/// How a step's rates are fitted: the method, the damping in force and how many of the rates
/// are springs (the rest, the tendon).
#[derive(Clone, Copy)]
pub(crate) struct RateFit {
    pub(crate) method: ControlMethod,
    pub(crate) damping: f64,
    pub(crate) springs: usize,
}

/// A box on rates, `lower <= rate <= upper` (per N/mm/s, then the tendon rate when it moves).
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct RateBounds {
    pub(crate) lower: Vec<f64>,
    pub(crate) upper: Vec<f64>,
}

impl RateBounds {
    fn with_capacity(n: usize) -> Self {
        RateBounds {
            lower: Vec::with_capacity(n),
            upper: Vec::with_capacity(n),
        }
    }

    fn push(&mut self, lower: f64, upper: f64) {
        self.lower.push(lower);
        self.upper.push(upper);
    }
}

/// The boxes on one step's rates: `step`, the bounds reached within the step, within the
/// rate limit; `fit`, where the fit is made first: with a rate limit, the bounds reached
/// within a fixed horizon ([`BOUND_HORIZON`]), so the law does not depend on `dt`; without
/// one, the same box as the step's (Eq. 21 as the paper states it).
#[derive(Clone)]
pub(crate) struct RateBox {
    pub(crate) step: RateBounds,
    pub(crate) fit: RateBounds,
    /// Each rate's limit (infinite where there is none).
    pub(crate) limit: Vec<f64>,
    /// The null-space drift the remaining freedom is pulled towards.
    pub(crate) drift: DVector<f64>,
    /// Each rate's unit in the fit (1 for the springs; the tendon's rate limit over the
    /// springs' for the tendon), so damping weighs each rate against its own range.
    pub(crate) scale: Vec<f64>,
}

/// With a rate limit, a step's fit may drive a variable at most at its distance to a bound
/// divided by this fraction of the time its whole range takes at the limit (0.25 s for the
/// default limit): a spring slows down within the last quarter of its range and meets its
/// bound exponentially, by a law that is continuous in the state and so the same at any `dt`
/// (0.1 gave 5-7% differences in convergence time between `dt = 0.01` and `0.001` on the
/// hardware arm, 0.25 at most 4.5%). The plate-limit barrier uses the same horizon.
pub const BOUND_HORIZON: f64 = 0.25;

impl RateBox {
    pub(crate) fn with_capacity(n: usize, drift: DVector<f64>) -> Self {
        RateBox {
            step: RateBounds::with_capacity(n),
            fit: RateBounds::with_capacity(n),
            limit: Vec::with_capacity(n),
            drift,
            scale: Vec::with_capacity(n),
        }
    }

    /// A variable at `value` within `low..=high`, moving for `dt` at most at `limit`.
    pub(crate) fn push(
        &mut self,
        (value, low, high): (f64, f64, f64),
        dt: f64,
        limit: Option<f64>,
    ) {
        let (to_low, to_high) = (low - value, high - value);
        let fastest = limit.unwrap_or(f64::INFINITY);
        self.step.push(
            (to_low / dt).max(-fastest).min(0.0),
            (to_high / dt).min(fastest).max(0.0),
        );
        let horizon = match limit {
            Some(rate) => BOUND_HORIZON * (high - low) / rate,
            None => dt,
        };
        if horizon > 0.0 {
            self.fit
                .push((to_low / horizon).min(0.0), (to_high / horizon).max(0.0));
        } else {
            self.fit.push(0.0, 0.0);
        }
        self.limit.push(fastest);
        self.scale.push(1.0);
    }
}

/// What one step's rates must achieve: `J x` close to `wanted` in the `weight` norm.
pub(crate) struct RateGoal<'a> {
    pub(crate) jac: &'a DMatrix<f64>,
    pub(crate) weight: &'a DMatrix<f64>,
    pub(crate) wanted: &'a DVector<f64>,
    /// Several segments: keep off the plate limits, `rows x >= -margins / horizon` (see
    /// [`StiffnessController::plate_limit_barrier`]).
    pub(crate) barrier: Option<(&'a DMatrix<f64>, &'a [f64])>,
}

/// Rates `x` within `[lower, upper]` making `J x` match `wanted` in the `W` norm
/// (damped least squares) within the plate-limit barrier, slowed as a whole to the rate
/// limit; then, with a drift, the rates closest to it among those that keep the same
/// predicted tip velocity `J x` (the drift stays in the tracking's null space, so it cannot
/// push the tip away however the state moves).
pub(crate) fn solve_rates(
    fit_kind: RateFit,
    goal: &RateGoal<'_>,
    bounds: &RateBox,
    x: &mut [f64],
) -> Result<()> {
    let RateGoal {
        jac,
        weight,
        wanted,
        barrier,
    } = *goal;
    let n = x.len();
    let scale = &bounds.scale;
    // Scaled rates u = x / scale: every column in the springs' units.
    let jac = DMatrix::from_fn(jac.nrows(), n, |r, c| jac[(r, c)] * scale[c]);
    let scaled = |values: &[f64]| -> Vec<f64> { (0..n).map(|i| values[i] / scale[i]).collect() };
    let (fit_lower, fit_upper) = (scaled(&bounds.fit.lower), scaled(&bounds.fit.upper));
    let (lower, upper, limit) = (
        scaled(&bounds.step.lower),
        scaled(&bounds.step.upper),
        scaled(&bounds.limit),
    );
    let drift = DVector::from_fn(n, |i, _| bounds.drift[i] / scale[i]);
    // The barrier as `G u <= h` in the scaled rates: -rows D u <= -floors.
    let barrier = barrier.map(|(rows, floors)| {
        let g = DMatrix::from_fn(rows.nrows(), n, |r, c| -rows[(r, c)] * scale[c]);
        let h: Vec<f64> = floors.iter().map(|f| -f).collect();
        (g, h)
    });
    let keeps_off = |u: &DVector<f64>| match &barrier {
        Some((g, h)) => (g * u).iter().zip(h).all(|(value, bound)| value <= bound),
        None => true,
    };
    // The largest t in [0, 1] with `from + t (to - from)` inside the barrier (it holds at
    // `from`).
    let barrier_reach = |from: &DVector<f64>, change: &DVector<f64>| -> f64 {
        let Some((g, h)) = &barrier else { return 1.0 };
        let (start, slope) = (g * from, g * change);
        (0..h.len()).fold(1.0_f64, |t, r| {
            if slope[r] > 0.0 {
                t.min(((h[r] - start[r]) / slope[r]).max(0.0))
            } else {
                t
            }
        })
    };
    // W = L L^T; G = L^T J has J^T W J = G^T G, so its SVD gives the fit's directions.
    let root = weight
        .clone()
        .cholesky()
        .ok_or_else(|| Error::Solver("the step's weight is not positive definite".into()))?
        .l();
    let fit = root.transpose() * &jac;
    let svd = fit
        .clone()
        .svd(fit_kind.method == ControlMethod::Pinv, true);
    let largest = svd.singular_values.max();
    // No authority only where the Jacobian vanishes (every segment at its rest length). A
    // rank-deficient one (a straight arm cannot move its tip along z by stiffness alone)
    // still gives the best step within reach.
    if largest.is_nan() || largest <= 0.0 {
        return Err(Error::Unreachable(
            "the stiffness has no authority over the tip here (a segment at its rest \
             length, d = l0, cannot be bent by stiffness changes): shorten the tendon"
                .into(),
        ));
    }
    let v_t = svd.v_t.as_ref().expect("svd with v_t");
    let row_space: Vec<usize> = (0..svd.singular_values.len())
        .filter(|&i| svd.singular_values[i] > 1e-10 * largest)
        .collect();
    // Damping is relative to the springs' own authority: a moving tendon's column (scaled
    // by its rate limit, which grows with its range) must not damp the springs away.
    let springs = fit_kind.springs;
    let spring_largest = if n > springs {
        fit.columns(0, springs).singular_values().max()
    } else {
        largest
    };
    let damping = (fit_kind.damping * spring_largest).powi(2);
    let target = root.transpose() * wanted;
    let qp_step = || -> Result<DVector<f64>> {
        // min |G u - w|^2 + (lambda^2 + rho) |u|^2; rho, tiny against G^T G, only makes
        // the minimiser unique (the minimum-norm one) when lambda = 0.
        let normal = fit.transpose() * &fit;
        let rho = 1e-5 * normal.trace() / n as f64;
        let hessian = (normal + DMatrix::identity(n, n) * (damping + rho)) * 2.0;
        let linear = -(fit.transpose() * &target) * 2.0;
        let problem = BoxQp {
            hessian: &hessian,
            linear: &linear,
            equality: None,
            inequality: barrier.as_ref().map(|(g, h)| (g, h.as_slice())),
            lower: &fit_lower,
            upper: &fit_upper,
        };
        match problem.solve_small()? {
            QpOutcome::Solved(solution) => Ok(DVector::from_vec(solution)),
            QpOutcome::Infeasible => Err(infeasible_step()),
        }
    };
    let mut u = match fit_kind.method {
        ControlMethod::Pinv => {
            // Eq. 20 (damped): u = sum sigma/(sigma^2 + lambda^2) v (u_i . w).
            let u_left = svd.u.as_ref().expect("svd with u");
            let mut solution = DVector::zeros(n);
            for &i in &row_space {
                let sigma = svd.singular_values[i];
                let coefficient = sigma / (sigma * sigma + damping) * u_left.column(i).dot(&target);
                solution += v_t.row(i).transpose() * coefficient;
            }
            let fits = (0..n).all(|i| fit_lower[i] <= solution[i] && solution[i] <= fit_upper[i]);
            if barrier.is_some() && !(fits && keeps_off(&solution)) {
                // Several segments: where the bounds or the barrier bind, clipping removes
                // what the tip needs (and a projection onto the barrier can leave nothing):
                // the bounded least squares of Eq. 21 redistributes it.
                qp_step()?
            } else {
                // Eq. 20's clipping (one segment).
                for i in 0..n {
                    solution[i] = solution[i].clamp(fit_lower[i], fit_upper[i]);
                }
                solution
            }
        }
        ControlMethod::Qp | ControlMethod::Lyapunov => qp_step()?,
    };
    // The rate limit slows the whole step, keeping its direction: clipping rates one by
    // one would turn it with every step and chatter from bound to bound. Slowing keeps
    // the barrier (its floors are <= 0).
    let over = (0..n).map(|i| u[i].abs() / limit[i]).fold(0.0, f64::max);
    if over > 1.0 {
        u /= over;
    }
    let inside = |v: &DVector<f64>| {
        v.iter()
            .zip(lower.iter().zip(&upper))
            .all(|(v, (&lo, &hi))| lo <= *v && *v <= hi)
    };
    let tracking_fits = inside(&u);
    for i in 0..n {
        u[i] = u[i].clamp(lower[i], upper[i]);
    }
    // Pinv: when the tracking takes all the room, none is left for drift.
    if drift.iter().any(|&z| z != 0.0) && (tracking_fits || fit_kind.method != ControlMethod::Pinv)
    {
        // The change y towards the drift that keeps G (u + y) = G u: y in the null space.
        let wish = &drift - &u;
        let mut free = wish.clone();
        for &i in &row_space {
            let row = v_t.row(i).transpose();
            free -= &row * row.dot(&wish);
        }
        let change = if inside(&(&u + &free)) && keeps_off(&(&u + &free)) {
            free
        } else if fit_kind.method == ControlMethod::Pinv {
            // Eq. 20's null-space term, shortened until the step fits the box.
            let mut reach = barrier_reach(&u, &free);
            for i in 0..n {
                let end = u[i] + free[i];
                if end > upper[i] {
                    reach = reach.min((upper[i] - u[i]) / free[i]);
                } else if end < lower[i] {
                    reach = reach.min((lower[i] - u[i]) / free[i]);
                }
            }
            free * reach.clamp(0.0, 1.0)
        } else {
            let rows = v_t.select_rows(&row_space);
            null_space_step(&u, &wish, &rows, barrier.as_ref(), (&lower, &upper))?
        };
        u += change;
    }
    for i in 0..n {
        x[i] = (u[i] * scale[i]).clamp(bounds.step.lower[i], bounds.step.upper[i]);
    }
    Ok(())
}

/// `min |y - wish|^2` over `rows y = 0` with `lower <= u + y <= upper` and the barrier
/// `G (u + y) <= h` (clarabel; `y = 0` is feasible).
fn null_space_step(
    u: &DVector<f64>,
    wish: &DVector<f64>,
    rows: &DMatrix<f64>,
    barrier: Option<&(DMatrix<f64>, Vec<f64>)>,
    (lower, upper): (&[f64], &[f64]),
) -> Result<DVector<f64>> {
    let n = u.len();
    let lower: Vec<f64> = (0..n).map(|i| (lower[i] - u[i]).min(0.0)).collect();
    let upper: Vec<f64> = (0..n).map(|i| (upper[i] - u[i]).max(0.0)).collect();
    let hessian = DMatrix::identity(n, n) * 2.0;
    let linear = -wish * 2.0;
    // G (u + y) <= h as G y <= h - G u, which holds at y = 0 (up to rounding).
    let shifted = barrier.map(|(g, h)| {
        let slack: Vec<f64> = (g * u)
            .iter()
            .zip(h)
            .map(|(value, bound)| (bound - value).max(0.0))
            .collect();
        (g, slack)
    });
    let problem = BoxQp {
        hessian: &hessian,
        linear: &linear,
        equality: (rows.nrows() > 0).then_some(rows),
        inequality: shifted.as_ref().map(|(g, h)| (*g, h.as_slice())),
        lower: &lower,
        upper: &upper,
    };
    match problem.solve_small()? {
        QpOutcome::Solved(change) => Ok(DVector::from_vec(change)),
        QpOutcome::Infeasible => Err(infeasible_step()),
    }
}

fn infeasible_step() -> Error {
    Error::Solver(
        "the bounded least-squares step (Eq. 21) was reported infeasible, although Kdot = 0 is \
         always feasible"
            .into(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::Rng;

    const METHODS: [ControlMethod; 3] = [
        ControlMethod::Pinv,
        ControlMethod::Qp,
        ControlMethod::Lyapunov,
    ];

    /// A box of `n` rates with the step's and the fit's bounds the same, no rate limit, no
    /// drift: Eq. 21 as the paper states it.
    fn plain_box(lower: Vec<f64>, upper: Vec<f64>) -> RateBox {
        let n = lower.len();
        RateBox {
            fit: RateBounds {
                lower: lower.clone(),
                upper: upper.clone(),
            },
            step: RateBounds { lower, upper },
            limit: vec![f64::INFINITY; n],
            drift: DVector::zeros(n),
            scale: vec![1.0; n],
        }
    }

    fn rates(
        method: ControlMethod,
        damping: f64,
        goal: &RateGoal<'_>,
        bounds: &RateBox,
    ) -> DVector<f64> {
        let n = bounds.step.lower.len();
        let mut x = vec![f64::NAN; n];
        let fit = RateFit {
            method,
            damping,
            springs: n,
        };
        solve_rates(fit, goal, bounds, &mut x).unwrap();
        DVector::from_vec(x)
    }

    /// A random box around 0, some sides closed (a spring already on its bound).
    fn random_box(rng: &mut Rng, n: usize) -> (Vec<f64>, Vec<f64>) {
        let mut side = |sign: f64| -> Vec<f64> {
            (0..n)
                .map(|_| {
                    if rng.uniform(0.0, 1.0) < 0.15 {
                        0.0
                    } else {
                        sign * rng.uniform(0.1, 3.0)
                    }
                })
                .collect()
        };
        (side(-1.0), side(1.0))
    }

    /// A random symmetric positive definite `rows x rows` weight (the lyapunov method's
    /// `A^-1`), or the identity.
    fn random_weight(rng: &mut Rng, rows: usize, identity: bool) -> DMatrix<f64> {
        if identity {
            return DMatrix::identity(rows, rows);
        }
        let b = DMatrix::from_fn(rows, rows, |_, _| rng.uniform(-1.0, 1.0));
        &b * b.transpose() + DMatrix::identity(rows, rows) * 0.1
    }

    /// The minimiser of the strictly convex `1/2 x^T H x + f^T x` over a box by brute force:
    /// every variable free, on its lower or on its upper bound (`3^n` faces), the face's
    /// stationary point kept where it is feasible. The true minimiser is the stationary point
    /// of its own face, so the best feasible one is it.
    fn brute_force_box_qp(
        hessian: &DMatrix<f64>,
        linear: &DVector<f64>,
        lower: &[f64],
        upper: &[f64],
    ) -> DVector<f64> {
        let n = linear.len();
        let objective = |x: &DVector<f64>| 0.5 * x.dot(&(hessian * x)) + linear.dot(x);
        let mut best: Option<(f64, DVector<f64>)> = None;
        for code in 0..3usize.pow(n as u32) {
            let mut x = DVector::zeros(n);
            let mut free = Vec::new();
            let mut digits = code;
            for i in 0..n {
                match digits % 3 {
                    0 => free.push(i),
                    1 => x[i] = lower[i],
                    _ => x[i] = upper[i],
                }
                digits /= 3;
            }
            if !free.is_empty() {
                let reduced = hessian.select_rows(&free).select_columns(&free);
                let right = -(linear + hessian * &x).select_rows(&free);
                let Some(solution) = reduced.cholesky().map(|c| c.solve(&right)) else {
                    continue;
                };
                for (slot, &i) in free.iter().enumerate() {
                    x[i] = solution[slot];
                }
            }
            let feasible = (0..n).all(|i| lower[i] - 1e-12 <= x[i] && x[i] <= upper[i] + 1e-12);
            if feasible
                && best
                    .as_ref()
                    .is_none_or(|(value, _)| objective(&x) < *value)
            {
                best = Some((objective(&x), x));
            }
        }
        best.expect("x = 0 is feasible").1
    }

    /// Eq. 21 as bounded least squares (qp), and the same residual in a weight's norm
    /// (lyapunov), against a brute force over every active set of the box, for the objective
    /// `solve_rates` documents: `|L^T (J x - w)|^2 + (lambda^2 + rho) |x|^2` with `W = L L^T`,
    /// `lambda = damping sigma_max(L^T J)` and the tiny `rho = 1e-5 trace(J^T W J) / n` that
    /// makes the minimiser unique.
    #[test]
    fn bounded_fits_match_a_brute_force_over_every_active_set() {
        let mut rng = Rng(71);
        let mut active = 0;
        for trial in 0..200 {
            let rows = 2 + trial % 2;
            let n = 3 + trial % 3;
            let jac = DMatrix::from_fn(rows, n, |_, _| rng.uniform(-2.0, 2.0));
            let weight = random_weight(&mut rng, rows, trial % 4 == 0);
            let wanted = &jac * DVector::from_fn(n, |_, _| rng.uniform(-6.0, 6.0));
            let damping = [0.0, 0.02, 0.3][trial % 3];
            let (lower, upper) = random_box(&mut rng, n);
            let bounds = plain_box(lower.clone(), upper.clone());
            let goal = RateGoal {
                jac: &jac,
                weight: &weight,
                wanted: &wanted,
                barrier: None,
            };
            let method = if trial % 2 == 0 {
                ControlMethod::Qp
            } else {
                ControlMethod::Lyapunov
            };
            let x = rates(method, damping, &goal, &bounds);

            let root = weight.clone().cholesky().unwrap().l();
            let fit = root.transpose() * &jac;
            let target = root.transpose() * &wanted;
            let lambda = damping * fit.singular_values().max();
            let normal = fit.transpose() * &fit;
            let rho = 1e-5 * normal.trace() / n as f64;
            let hessian = &normal + DMatrix::identity(n, n) * (lambda * lambda + rho);
            let linear = -(fit.transpose() * &target);
            let brute = brute_force_box_qp(&hessian, &linear, &lower, &upper);
            assert!(
                (&x - &brute).amax() < 1e-8 * (1.0 + brute.amax()),
                "trial {trial} {method:?}: {x} vs {brute}"
            );
            active += usize::from((0..n).any(|i| x[i] == lower[i] || x[i] == upper[i]));
        }
        assert!(active > 100, "a bound active in only {active} of 200");
    }

    /// Eq. 20 undamped: where the pseudo-inverse step fits the fit's box it is
    /// `J^T (J J^T)^-1 w` (the least-norm exact solution, written without an SVD); where it
    /// does not, each rate is clipped to its bound.
    #[test]
    fn pinv_is_the_least_norm_solution_clipped_to_the_box() {
        let mut rng = Rng(72);
        let (mut inside, mut clipped) = (0, 0);
        for trial in 0..100 {
            let (rows, n) = (2, 3 + trial % 4);
            let jac = DMatrix::from_fn(rows, n, |_, _| rng.uniform(-2.0, 2.0));
            let wanted = DVector::from_fn(rows, |_, _| rng.uniform(-4.0, 4.0));
            let (lower, upper) = random_box(&mut rng, n);
            let goal = RateGoal {
                jac: &jac,
                weight: &DMatrix::identity(rows, rows),
                wanted: &wanted,
                barrier: None,
            };
            // The step's box wider than the fit's: the clip is the fit's (Eq. 20's bounds).
            let mut bounds = plain_box(vec![-1e3; n], vec![1e3; n]);
            bounds.fit.lower = lower.clone();
            bounds.fit.upper = upper.clone();
            let x = rates(ControlMethod::Pinv, 0.0, &goal, &bounds);
            let gram = &jac * jac.transpose();
            let least_norm = jac.transpose() * gram.cholesky().unwrap().solve(&wanted);
            let expected = DVector::from_fn(n, |i, _| least_norm[i].clamp(lower[i], upper[i]));
            assert!(
                (&x - &expected).amax() < 1e-10 * (1.0 + least_norm.amax()),
                "trial {trial}: {x} vs {expected}"
            );
            if expected == least_norm {
                inside += 1;
                assert!((&jac * &x - &wanted).amax() < 1e-10 * (1.0 + wanted.amax()));
            } else {
                clipped += 1;
            }
        }
        assert!(
            inside > 10 && clipped > 10,
            "{inside} inside, {clipped} clipped"
        );
    }

    /// A step box built for a variable at `value` within `low..=high` over `dt` at most at
    /// `limit`: it reaches no further than the bounds within the step and the limit, contains
    /// 0, and (with a limit) its fit box does not depend on `dt`.
    #[test]
    fn the_step_box_keeps_the_bounds_within_the_step_and_the_limit() {
        let mut rng = Rng(73);
        for trial in 0..500 {
            let low = rng.uniform(0.1, 2.0);
            let high = low + [0.0, rng.uniform(0.0, 3.0)][usize::from(trial % 10 != 0)];
            let value = [low, high, rng.uniform(low, high)][trial % 3];
            let dt = 10f64.powf(rng.uniform(-4.0, 0.0));
            let limit = (trial % 2 == 0).then(|| rng.uniform(0.01, 5.0));
            let mut bounds = RateBox::with_capacity(1, DVector::zeros(1));
            bounds.push((value, low, high), dt, limit);
            let (lo, hi) = (bounds.step.lower[0], bounds.step.upper[0]);
            assert!(lo <= 0.0 && 0.0 <= hi, "trial {trial}");
            assert!(value + dt * lo >= low * (1.0 - 1e-14), "trial {trial}");
            assert!(value + dt * hi <= high * (1.0 + 1e-14), "trial {trial}");
            assert!(bounds.fit.lower[0] <= 0.0 && 0.0 <= bounds.fit.upper[0]);
            if let Some(limit) = limit {
                assert!(-lo <= limit && hi <= limit, "trial {trial}");
                let mut other = RateBox::with_capacity(1, DVector::zeros(1));
                other.push((value, low, high), dt * 7.0, Some(limit));
                assert_eq!(other.fit.lower, bounds.fit.lower);
                assert_eq!(other.fit.upper, bounds.fit.upper);
            } else {
                assert_eq!((bounds.fit.lower[0], bounds.fit.upper[0]), (lo, hi));
            }
        }
    }

    /// Every method, with and without a drift and a barrier, on boxes from
    /// [`RateBox::push`] with and without a rate limit: the rates stay in the step's box
    /// (the bounds and the limit), and the barrier `rows x >= floors` holds.
    #[test]
    fn rates_honour_the_box_the_limit_and_the_barrier() {
        let mut rng = Rng(74);
        for trial in 0..300 {
            let n = 3 + trial % 4;
            let rows = 2 + trial % 2;
            let dt = 10f64.powf(rng.uniform(-3.0, -1.0));
            let limit = (trial % 3 != 0).then(|| rng.uniform(0.05, 3.0));
            let drift = if trial % 2 == 0 {
                DVector::from_fn(n, |_, _| rng.uniform(-2.0, 2.0))
            } else {
                DVector::zeros(n)
            };
            let mut bounds = RateBox::with_capacity(n, drift);
            for _ in 0..n {
                let low = rng.uniform(0.1, 1.0);
                let high = low + rng.uniform(0.0, 2.0);
                let value = [low, high, rng.uniform(low, high)][(trial / 3) % 3];
                bounds.push((value, low, high), dt, limit);
            }
            let jac = DMatrix::from_fn(rows, n, |_, _| rng.uniform(-2.0, 2.0));
            let wanted = DVector::from_fn(rows, |_, _| rng.uniform(-20.0, 20.0));
            let weight = random_weight(&mut rng, rows, trial % 2 == 1);
            let barrier_rows = DMatrix::from_fn(trial % 3, n, |_, _| rng.uniform(-1.0, 1.0));
            let floors: Vec<f64> = (0..barrier_rows.nrows())
                .map(|_| -rng.uniform(0.0, 0.5))
                .collect();
            let goal = RateGoal {
                jac: &jac,
                weight: &weight,
                wanted: &wanted,
                barrier: (barrier_rows.nrows() > 0).then_some((&barrier_rows, floors.as_slice())),
            };
            for method in METHODS {
                let x = rates(method, 0.02, &goal, &bounds);
                for i in 0..n {
                    assert!(
                        bounds.step.lower[i] <= x[i] && x[i] <= bounds.step.upper[i],
                        "trial {trial} {method:?}: rate {i} = {} outside [{}, {}]",
                        x[i],
                        bounds.step.lower[i],
                        bounds.step.upper[i]
                    );
                    if let Some(limit) = limit {
                        assert!(x[i].abs() <= limit, "trial {trial} {method:?}");
                    }
                }
                let fit_inside_step = (0..n).all(|i| {
                    bounds.step.lower[i] <= bounds.fit.lower[i]
                        && bounds.fit.upper[i] <= bounds.step.upper[i]
                });
                // Where the fit's box reaches beyond the step's (a bound met within the step),
                // the last clip onto the step's box may cut into the barrier by that much.
                if fit_inside_step {
                    for (r, floor) in floors.iter().enumerate() {
                        let value = barrier_rows.row(r).dot(&x.transpose());
                        assert!(
                            value >= floor - 1e-9 * (1.0 + floor.abs()),
                            "trial {trial} {method:?}: barrier row {r}: {value} < {floor}"
                        );
                    }
                }
            }
        }
    }

    /// The rate limit slows the whole step, keeping its direction (clipping rate by rate
    /// would turn it): with the limit at half the largest unlimited rate every rate halves.
    #[test]
    fn a_rate_limit_scales_the_whole_step() {
        let mut rng = Rng(75);
        for trial in 0..60 {
            let n = 3 + trial % 4;
            let jac = DMatrix::from_fn(2, n, |_, _| rng.uniform(-2.0, 2.0));
            let wanted = DVector::from_fn(2, |_, _| rng.uniform(-5.0, 5.0));
            let (fit_lower, fit_upper) = random_box(&mut rng, n);
            let mut bounds = plain_box(vec![-1e3; n], vec![1e3; n]);
            bounds.fit.lower = fit_lower;
            bounds.fit.upper = fit_upper;
            let goal = RateGoal {
                jac: &jac,
                weight: &DMatrix::identity(2, 2),
                wanted: &wanted,
                barrier: None,
            };
            for method in METHODS {
                let free = rates(method, 0.0, &goal, &bounds);
                if free.amax() == 0.0 {
                    continue;
                }
                let mut limited = bounds.clone();
                let limit = 0.5 * free.amax();
                limited.limit = vec![limit; n];
                let slowed = rates(method, 0.0, &goal, &limited);
                assert!(
                    (&slowed - &free * 0.5).amax() < 1e-12 * free.amax(),
                    "trial {trial} {method:?}: {slowed} vs {free} / 2"
                );
                assert!(slowed.amax() <= limit * (1.0 + 1e-15));
            }
        }
    }

    /// At the target (`wanted = 0`) and without a drift, every method asks for no change.
    #[test]
    fn no_rate_at_the_target() {
        let mut rng = Rng(76);
        for trial in 0..30 {
            let n = 3 + trial % 4;
            let jac = DMatrix::from_fn(2, n, |_, _| rng.uniform(-2.0, 2.0));
            let (lower, upper) = random_box(&mut rng, n);
            let weight = random_weight(&mut rng, 2, trial % 2 == 0);
            let goal = RateGoal {
                jac: &jac,
                weight: &weight,
                wanted: &DVector::zeros(2),
                barrier: None,
            };
            for method in METHODS {
                let x = rates(
                    method,
                    0.02,
                    &goal,
                    &plain_box(lower.clone(), upper.clone()),
                );
                assert!(x.amax() == 0.0, "trial {trial} {method:?}: {x}");
            }
        }
    }

    /// A drift moves the rates only where the fit does not see it: inside the box, `J x` is
    /// that of the step without the drift, and the rates are no further from the drift.
    #[test]
    fn a_drift_stays_in_the_null_space() {
        let mut rng = Rng(77);
        for trial in 0..60 {
            let n = 4 + trial % 3;
            let jac = DMatrix::from_fn(2, n, |_, _| rng.uniform(-2.0, 2.0));
            let wanted = DVector::from_fn(2, |_, _| rng.uniform(-1.0, 1.0));
            let goal = RateGoal {
                jac: &jac,
                weight: &DMatrix::identity(2, 2),
                wanted: &wanted,
                barrier: None,
            };
            let plain = plain_box(vec![-50.0; n], vec![50.0; n]);
            let mut drifting = plain.clone();
            drifting.drift = DVector::from_fn(n, |_, _| rng.uniform(-1.0, 1.0));
            for method in METHODS {
                let without = rates(method, 0.02, &goal, &plain);
                let with = rates(method, 0.02, &goal, &drifting);
                assert!(
                    (&jac * &with - &jac * &without).amax() < 1e-9 * (1.0 + wanted.amax()),
                    "trial {trial} {method:?}"
                );
                assert!(
                    (&with - &drifting.drift).norm()
                        <= (&without - &drifting.drift).norm() * (1.0 + 1e-12),
                    "trial {trial} {method:?}"
                );
            }
        }
    }
}
