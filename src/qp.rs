//! Small dense quadratic programs solved by clarabel: the controller's bounded least squares
//! (Eq. 21) and the direct stiffness solve.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{DMatrix, DVector};

use crate::error::{Error, Result};

/// `min 1/2 x^T H x + f^T x` subject to `E x = 0` (if `equality` has rows) and
/// `lower <= x <= upper`. `H` must be symmetric positive semidefinite.
pub struct BoxQp<'a> {
    pub hessian: &'a DMatrix<f64>,
    pub linear: &'a DVector<f64>,
    pub equality: Option<&'a DMatrix<f64>>,
    pub lower: &'a [f64],
    pub upper: &'a [f64],
}

/// Outcome of a QP that may legitimately have no solution.
pub enum QpOutcome {
    Solved(Vec<f64>),
    Infeasible,
}

/// Column-compressed copy of the upper triangle (`upper_only`) or all of a dense matrix,
/// dropping exact zeros.
fn to_csc(matrix: &DMatrix<f64>, upper_only: bool) -> CscMatrix<f64> {
    let (rows, cols) = matrix.shape();
    let mut colptr = Vec::with_capacity(cols + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    for c in 0..cols {
        let last = if upper_only { (c + 1).min(rows) } else { rows };
        for r in 0..last {
            let v = matrix[(r, c)];
            if v != 0.0 {
                rowval.push(r);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(rows, cols, colptr, rowval, nzval)
}

impl BoxQp<'_> {
    pub fn solve(&self) -> Result<QpOutcome> {
        self.solve_with(settings(true)?)
    }

    fn solve_with(&self, settings: clarabel::solver::DefaultSettings<f64>) -> Result<QpOutcome> {
        let n = self.linear.len();
        let n_eq = self.equality.map_or(0, |e| e.nrows());
        // Constraint rows: [E; I; -I] x + s = [0; upper; -lower], s in {0} x R+^(2n).
        let mut a = DMatrix::<f64>::zeros(n_eq + 2 * n, n);
        let mut b = vec![0.0; n_eq + 2 * n];
        if let Some(e) = self.equality {
            a.view_mut((0, 0), (n_eq, n)).copy_from(e);
        }
        for i in 0..n {
            a[(n_eq + i, i)] = 1.0;
            b[n_eq + i] = self.upper[i];
            a[(n_eq + n + i, i)] = -1.0;
            b[n_eq + n + i] = -self.lower[i];
        }
        let mut cones = Vec::with_capacity(2);
        if n_eq > 0 {
            cones.push(SupportedConeT::ZeroConeT(n_eq));
        }
        cones.push(SupportedConeT::NonnegativeConeT(2 * n));
        let mut solver = DefaultSolver::new(
            &to_csc(self.hessian, true),
            self.linear.as_slice(),
            &to_csc(&a, false),
            &b,
            &cones,
            settings,
        )
        .map_err(|e| Error::Solver(format!("clarabel setup: {e}")))?;
        solver.solve();
        finish(
            &solver.solution.status,
            &solver.solution.x,
            self.lower,
            self.upper,
        )
    }
}

/// A box-constrained QP `min 1/2 x^T H x + f^T x`, `lower <= x <= upper`, `H` positive
/// definite, solved again and again with new data of the same size (the controller's every
/// step). When the unconstrained minimiser `-H^-1 f` lies in the box it is the answer (a convex
/// QP's minimiser is its constrained one when feasible) and no iterative solver runs.
/// Otherwise one kept clarabel solver gets the new data (`update_P`, `update_q`, `update_b`,
/// presolve off), which skips the setup of a fresh solver.
#[derive(Default)]
pub struct RepeatedBoxQp {
    solver: Option<(usize, DefaultSolver<f64>)>,
    hessian_values: Vec<f64>,
    linear_values: Vec<f64>,
    bounds: Vec<f64>,
    /// How many solves needed clarabel (an active bound), and how many in all.
    pub iterative_solves: usize,
    pub solves: usize,
}

impl RepeatedBoxQp {
    fn dense_upper(matrix: &DMatrix<f64>, values: &mut Vec<f64>) {
        values.clear();
        for c in 0..matrix.ncols() {
            for r in 0..=c {
                values.push(matrix[(r, c)]);
            }
        }
    }

    pub fn solve(
        &mut self,
        hessian: &DMatrix<f64>,
        linear: &DVector<f64>,
        lower: &[f64],
        upper: &[f64],
    ) -> Result<QpOutcome> {
        self.solves += 1;
        if let Some(cholesky) = hessian.clone().cholesky() {
            let free = -cholesky.solve(linear);
            if free
                .iter()
                .zip(lower.iter().zip(upper))
                .all(|(v, (&lo, &hi))| lo <= *v && *v <= hi)
            {
                return Ok(QpOutcome::Solved(free.as_slice().to_vec()));
            }
        }
        self.iterative_solves += 1;
        let n = linear.len();
        Self::dense_upper(hessian, &mut self.hessian_values);
        self.linear_values.clear();
        self.linear_values.extend_from_slice(linear.as_slice());
        self.bounds.clear();
        self.bounds.extend_from_slice(upper);
        self.bounds.extend(lower.iter().map(|v| -v));
        let reuse = matches!(&self.solver, Some((size, _)) if *size == n);
        if reuse {
            let (_, solver) = self.solver.as_mut().expect("checked");
            solver
                .update_P(&self.hessian_values)
                .and_then(|_| solver.update_q(&self.linear_values))
                .and_then(|_| solver.update_b(&self.bounds))
                .map_err(|e| Error::Solver(format!("clarabel update: {e}")))?;
        } else {
            // Every upper-triangle entry stored, zeros included, so later updates keep the
            // sparsity pattern.
            let mut colptr = vec![0];
            let mut rowval = Vec::new();
            for c in 0..n {
                rowval.extend(0..=c);
                colptr.push(rowval.len());
            }
            let p = CscMatrix::new(n, n, colptr, rowval, self.hessian_values.clone());
            let mut a = DMatrix::<f64>::zeros(2 * n, n);
            for i in 0..n {
                a[(i, i)] = 1.0;
                a[(n + i, i)] = -1.0;
            }
            let solver = DefaultSolver::new(
                &p,
                &self.linear_values,
                &to_csc(&a, false),
                &self.bounds,
                &[SupportedConeT::NonnegativeConeT(2 * n)],
                settings(false)?,
            )
            .map_err(|e| Error::Solver(format!("clarabel setup: {e}")))?;
            self.solver = Some((n, solver));
        }
        let (_, solver) = self.solver.as_mut().expect("set above");
        solver.solve();
        match finish(&solver.solution.status, &solver.solution.x, lower, upper) {
            Err(Error::Solver(first)) => {
                // Ill-conditioned steps (tiny regularisation against large gradients) can stall
                // the tight, unequilibrated repeated solve; retry once fresh, with presolve and
                // clarabel's default tolerances, before giving up.
                self.solver = None;
                BoxQp {
                    hessian,
                    linear,
                    equality: None,
                    lower,
                    upper,
                }
                .solve_with(settings_default_tolerance()?)
                .map_err(|e| Error::Solver(format!("{first}; retry: {e}")))
            }
            other => other,
        }
    }
}

/// Quiet clarabel settings with its default tolerances.
fn settings_default_tolerance() -> Result<clarabel::solver::DefaultSettings<f64>> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .map_err(|e| Error::Solver(format!("clarabel settings: {e}")))
}

/// Quiet, tight clarabel settings; `presolve` off for solvers whose data is updated.
fn settings(presolve: bool) -> Result<clarabel::solver::DefaultSettings<f64>> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(presolve)
        .tol_gap_abs(1e-10)
        .tol_gap_rel(1e-10)
        .tol_feas(1e-10)
        .build()
        .map_err(|e| Error::Solver(format!("clarabel settings: {e}")))
}

/// The solution of a solved QP, landed inside its box; infeasibility; or an error.
fn finish(status: &SolverStatus, x: &[f64], lower: &[f64], upper: &[f64]) -> Result<QpOutcome> {
    match status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            // Interior-point iterates sit within tolerance of the box: land them inside.
            Ok(QpOutcome::Solved(
                x.iter()
                    .zip(lower.iter().zip(upper))
                    .map(|(v, (&lo, &hi))| v.clamp(lo, hi))
                    .collect(),
            ))
        }
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            Ok(QpOutcome::Infeasible)
        }
        other => Err(Error::Solver(format!(
            "clarabel stopped with status {other:?}"
        ))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_constrained_least_squares() {
        // min (x0 - 2)^2 + (x1 + 3)^2 with -1 <= x <= 1: the corner (1, -1).
        let h = DMatrix::from_diagonal(&DVector::from_vec(vec![2.0, 2.0]));
        let f = DVector::from_vec(vec![-4.0, 6.0]);
        let qp = BoxQp {
            hessian: &h,
            linear: &f,
            equality: None,
            lower: &[-1.0, -1.0],
            upper: &[1.0, 1.0],
        };
        let QpOutcome::Solved(x) = qp.solve().unwrap() else {
            panic!("infeasible")
        };
        assert!((x[0] - 1.0).abs() < 1e-9 && (x[1] + 1.0).abs() < 1e-9);
    }

    #[test]
    fn repeated_solves_match_fresh_ones() {
        let mut repeated = RepeatedBoxQp::default();
        for shift in [0.0f64, 1.5, -3.0, 0.2, 0.0] {
            let h = DMatrix::from_row_slice(
                3,
                3,
                &[4.0, 1.0, 0.0, 1.0, 3.0, 0.5, 0.0, 0.5, 2.0 + shift.abs()],
            );
            let f = DVector::from_vec(vec![-1.0 + shift, 2.0, -0.5 * shift]);
            let (lo, hi) = ([-0.3, -1.0, -0.2 + 0.01 * shift], [0.4, 0.1, 1.0]);
            let QpOutcome::Solved(a) = repeated.solve(&h, &f, &lo, &hi).unwrap() else {
                panic!()
            };
            let fresh = BoxQp {
                hessian: &h,
                linear: &f,
                equality: None,
                lower: &lo,
                upper: &hi,
            };
            let QpOutcome::Solved(b) = fresh.solve().unwrap() else {
                panic!()
            };
            for (x, y) in a.iter().zip(&b) {
                assert!((x - y).abs() < 1e-7, "{a:?} vs {b:?}");
            }
        }
        // Some of these have an active bound (clarabel), some not (the closed form).
        assert!(repeated.iterative_solves > 0 && repeated.iterative_solves < repeated.solves);
    }

    #[test]
    fn equality_and_infeasibility() {
        // min |x|^2 s.t. x0 + x1 = 0 (as E x = 0 with a shifted box) and 1 <= x <= 2: infeasible.
        let h = DMatrix::identity(2, 2);
        let f = DVector::zeros(2);
        let e = DMatrix::from_row_slice(1, 2, &[1.0, 1.0]);
        let qp = BoxQp {
            hessian: &h,
            linear: &f,
            equality: Some(&e),
            lower: &[1.0, 1.0],
            upper: &[2.0, 2.0],
        };
        assert!(matches!(qp.solve().unwrap(), QpOutcome::Infeasible));
        let qp = BoxQp {
            hessian: &h,
            linear: &f,
            equality: Some(&e),
            lower: &[-2.0, -2.0],
            upper: &[2.0, 2.0],
        };
        let QpOutcome::Solved(x) = qp.solve().unwrap() else {
            panic!()
        };
        assert!((x[0] + x[1]).abs() < 1e-9);
    }
}
