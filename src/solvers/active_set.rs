//! An exact primal active-set solver for the controller's small dense QPs (Nocedal & Wright,
//! Algorithm 16.3), a second way to solve a [`BoxQp`]: `min 1/2 x^T H x + f^T x` subject to
//! `E x = 0`, `G x <= h` and `lower <= x <= upper`, with `H` positive definite and `x = 0`
//! feasible (the controller's
//! problems always are: standing still is always allowed).
//!
//! It starts at `x = 0` and moves along equality-constrained Newton steps, adding the first
//! constraint each step meets and dropping the one with the most negative multiplier when the
//! step vanishes, so it ends at a vertex-exact KKT point (to rounding), where clarabel's
//! interior point stops within 1e-10 of the bounds. A few microseconds for 20 variables
//! against ~100 us for a clarabel setup and solve. It gives up (`None`) on a singular working
//! set or too many iterations; callers then fall back to clarabel.

use nalgebra::{DMatrix, DVector};

use super::convex::BoxQp;

/// Whether a bound holds a variable in the working set.
#[derive(Clone, Copy, PartialEq)]
enum Held {
    Free,
    Lower,
    Upper,
}

impl BoxQp<'_> {
    /// The minimiser by the active-set method, or `None` when it cannot finish (see the
    /// module documentation). Needs `H` positive definite and `x = 0` feasible.
    pub fn solve_active_set(&self) -> Option<DVector<f64>> {
        let n = self.linear.len();
        let empty = DMatrix::zeros(0, n);
        let equality = self.equality.unwrap_or(&empty);
        let (rows, bounds): (&DMatrix<f64>, &[f64]) = self.inequality.unwrap_or((&empty, &[]));
        let feasible_start = (0..n).all(|i| self.lower[i] <= 0.0 && 0.0 <= self.upper[i])
            && bounds.iter().all(|&b| b >= 0.0);
        if !feasible_start {
            return None;
        }
        let mut x = DVector::zeros(n);
        let mut held = vec![Held::Free; n];
        let mut working: Vec<usize> = Vec::new(); // active rows of G
                                                  // After a full Newton step x is the working set's minimiser: the next step is zero but
                                                  // for rounding (of the KKT system's condition number times eps, far above eps).
        let mut at_minimiser = false;
        for _ in 0..(10 * (n + rows.nrows()) + 20) {
            let gradient = self.hessian * &x + self.linear;
            let free: Vec<usize> = (0..n).filter(|&i| held[i] == Held::Free).collect();
            let (step, multipliers) =
                self.newton_step(&free, &gradient, equality, rows, &working)?;
            // Zero to rounding in every component of its own size; a step of pure rounding
            // noise is taken and flags the minimiser, so this only saves an iteration.
            let negligible = (0..n).all(|i| step[i].abs() <= 1e-15 * x[i].abs());
            if at_minimiser || negligible {
                at_minimiser = false;
                // A KKT point of the working set: drop the most negative multiplier, if any.
                // Bounds' multipliers come from the Lagrangian's gradient on the held variables.
                let mut lagrangian = gradient.clone();
                let e_count = equality.nrows();
                for r in 0..e_count {
                    lagrangian += equality.row(r).transpose() * multipliers[r];
                }
                for (slot, &r) in working.iter().enumerate() {
                    lagrangian += rows.row(r).transpose() * multipliers[e_count + slot];
                }
                let size = lagrangian.amax().max(gradient.amax()).max(1e-300);
                let mut worst: Option<(f64, Result<usize, usize>)> = None;
                for i in 0..n {
                    let multiplier = match held[i] {
                        Held::Free => continue,
                        Held::Upper => -lagrangian[i],
                        Held::Lower => lagrangian[i],
                    };
                    if multiplier < worst.map_or(-1e-12 * size, |w| w.0) {
                        worst = Some((multiplier, Ok(i)));
                    }
                }
                for (slot, _) in working.iter().enumerate() {
                    let multiplier = multipliers[e_count + slot];
                    if multiplier < worst.map_or(-1e-12 * size, |w| w.0) {
                        worst = Some((multiplier, Err(slot)));
                    }
                }
                match worst {
                    None => return Some(x),
                    Some((_, Ok(i))) => held[i] = Held::Free,
                    Some((_, Err(slot))) => {
                        working.remove(slot);
                    }
                }
                continue;
            }
            // The longest part of the step that keeps every constraint.
            let mut length = 1.0;
            let mut blocking: Option<Result<(usize, Held), usize>> = None;
            for &i in &free {
                let (limit, side) = if step[i] > 0.0 {
                    (self.upper[i], Held::Upper)
                } else if step[i] < 0.0 {
                    (self.lower[i], Held::Lower)
                } else {
                    continue;
                };
                let reach = ((limit - x[i]) / step[i]).max(0.0);
                if reach < length {
                    length = reach;
                    blocking = Some(Ok((i, side)));
                }
            }
            for (r, &bound) in bounds.iter().enumerate() {
                if working.contains(&r) {
                    continue;
                }
                let slope = rows.row(r).dot(&step.transpose());
                if slope > 0.0 {
                    let reach = ((bound - rows.row(r).dot(&x.transpose())) / slope).max(0.0);
                    if reach < length {
                        length = reach;
                        blocking = Some(Err(r));
                    }
                }
            }
            x += &step * length;
            at_minimiser = blocking.is_none();
            match blocking {
                Some(Ok((i, side))) => {
                    held[i] = side;
                    x[i] = if side == Held::Upper {
                        self.upper[i]
                    } else {
                        self.lower[i]
                    };
                }
                Some(Err(r)) => working.push(r),
                None => {}
            }
        }
        None
    }

    /// The Newton step of the working set on the free variables, and the multipliers of the
    /// equality rows then the working rows: the KKT system
    /// `[H_FF A_F^T; A_F 0] [p_F; mu] = [-g_F; 0]`.
    fn newton_step(
        &self,
        free: &[usize],
        gradient: &DVector<f64>,
        equality: &DMatrix<f64>,
        rows: &DMatrix<f64>,
        working: &[usize],
    ) -> Option<(DVector<f64>, DVector<f64>)> {
        let n = self.linear.len();
        let (f, e, w) = (free.len(), equality.nrows(), working.len());
        let size = f + e + w;
        if f == 0 {
            // Every variable on a bound: nothing moves, and the rows' multipliers are 0.
            return Some((DVector::zeros(n), DVector::zeros(e + w)));
        }
        let mut kkt = DMatrix::zeros(size, size);
        let mut right = DVector::zeros(size);
        for (a, &i) in free.iter().enumerate() {
            for (b, &j) in free.iter().enumerate() {
                kkt[(a, b)] = self.hessian[(i, j)];
            }
            right[a] = -gradient[i];
        }
        let constraint = |c: usize, i: usize| {
            if c < e {
                equality[(c, i)]
            } else {
                rows[(working[c - e], i)]
            }
        };
        for c in 0..e + w {
            for (a, &i) in free.iter().enumerate() {
                let value = constraint(c, i);
                kkt[(f + c, a)] = value;
                kkt[(a, f + c)] = value;
            }
        }
        let solution = kkt.lu().solve(&right)?;
        if !solution.iter().all(|v| v.is_finite()) {
            return None;
        }
        let mut step = DVector::zeros(n);
        for (a, &i) in free.iter().enumerate() {
            step[i] = solution[a];
        }
        Some((step, solution.rows(f, e + w).into_owned()))
    }
}

#[cfg(test)]
mod tests {
    use super::super::convex::QpOutcome;
    use super::*;
    use crate::test_support::Rng;

    /// A tolerance taken from the first step's size stopped this at
    /// (1, 1e-16); the answer is (1, 0.01).
    #[test]
    fn badly_scaled_components_are_solved_each_to_its_own_size() {
        let hessian = DMatrix::identity(2, 2);
        let linear = DVector::from_vec(vec![-1e14, -1e-2]);
        let x = BoxQp {
            hessian: &hessian,
            linear: &linear,
            equality: None,
            inequality: None,
            lower: &[-1.0, -1.0],
            upper: &[1.0, 1.0],
        }
        .solve_active_set()
        .unwrap();
        assert_eq!(x[0], 1.0);
        assert!((x[1] - 0.01).abs() < 1e-17, "{}", x[1]);
    }

    /// Random problems of the controller's shape (a rank-3 fit of 18-19 rates plus damping,
    /// box bounds around 0, a few inequality rows, now and then equality rows) against
    /// clarabel: feasible, an objective no worse than clarabel's (which stops at 1e-10 gaps,
    /// so it is the inexact one), and no feasible point downhill from it.
    #[test]
    fn matches_clarabel_on_random_problems() {
        let mut rng = Rng(3);
        let mut constrained = 0;
        for trial in 0..300 {
            let n = 18 + trial % 2;
            let jac = DMatrix::from_fn(3, n, |_, _| rng.uniform(-3.0, 3.0));
            let damping = 10f64.powf(rng.uniform(-6.0, 0.0));
            let hessian = (jac.transpose() * &jac + DMatrix::identity(n, n) * damping) * 2.0;
            let wanted = DVector::from_fn(3, |_, _| rng.uniform(-30.0, 30.0));
            let linear = -(jac.transpose() * wanted) * 2.0;
            let lower: Vec<f64> = (0..n)
                .map(|_| {
                    if rng.uniform(0.0, 1.0) < 0.1 {
                        0.0
                    } else {
                        rng.uniform(-3.0, 0.0)
                    }
                })
                .collect();
            let upper: Vec<f64> = (0..n)
                .map(|_| {
                    if rng.uniform(0.0, 1.0) < 0.1 {
                        0.0
                    } else {
                        rng.uniform(0.0, 3.0)
                    }
                })
                .collect();
            let rows = DMatrix::from_fn(trial % 4, n, |_, _| rng.uniform(-1.0, 1.0));
            let floors: Vec<f64> = (0..rows.nrows()).map(|_| rng.uniform(0.0, 0.5)).collect();
            let equality = DMatrix::from_fn(usize::from(trial % 5 == 0) * 2, n, |_, _| {
                rng.uniform(-1.0, 1.0)
            });
            let has_equality = equality.nrows() > 0;
            let problem = BoxQp {
                hessian: &hessian,
                linear: &linear,
                equality: has_equality.then_some(&equality),
                inequality: (rows.nrows() > 0).then_some((&rows, floors.as_slice())),
                lower: &lower,
                upper: &upper,
            };
            let dense = problem
                .solve_active_set()
                .unwrap_or_else(|| panic!("trial {trial}: the active set did not finish"));
            let reference = problem.solve().unwrap();
            let QpOutcome::Solved(reference) = reference else {
                panic!("clarabel: infeasible")
            };
            let reference = DVector::from_vec(reference);
            // Feasible to rounding, and never worse than clarabel's objective.
            let objective = |x: &DVector<f64>| 0.5 * x.dot(&(&hessian * x)) + linear.dot(x);
            let (mine, theirs) = (objective(&dense), objective(&reference));
            assert!(
                mine <= theirs + 1e-12 * theirs.abs(),
                "trial {trial}: {mine} > {theirs}"
            );
            // First-order optimality: no feasible point y is downhill from the solution,
            // g . (y - x) >= 0, checked towards clarabel's point, the origin and random
            // feasible points.
            let gradient = &hessian * &dense + &linear;
            let mut feasible = vec![reference.clone(), DVector::zeros(n)];
            for _ in 0..20 {
                let y = DVector::from_fn(n, |i, _| rng.uniform(lower[i], upper[i]));
                let keeps = (&rows * &y).iter().zip(&floors).all(|(v, h)| v <= h);
                if keeps && !has_equality {
                    feasible.push(y);
                }
            }
            for y in &feasible {
                let slope = gradient.dot(&(y - &dense));
                assert!(
                    slope >= -1e-9 * gradient.amax() * (y - &dense).amax().max(1e-12),
                    "trial {trial}: downhill towards a feasible point ({slope})"
                );
            }
            assert!((0..n).all(|i| lower[i] <= dense[i] && dense[i] <= upper[i]));
            assert!((&rows * &dense)
                .iter()
                .zip(&floors)
                .all(|(v, h)| *v <= h + 1e-12));
            if has_equality {
                assert!((&equality * &dense).amax() < 1e-10);
            }
            constrained +=
                usize::from((0..n).any(|i| dense[i] == lower[i] || dense[i] == upper[i]));
        }
        assert!(constrained > 100, "bounds active in {constrained} of 300");
    }
}
