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
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .tol_gap_abs(1e-10)
            .tol_gap_rel(1e-10)
            .tol_feas(1e-10)
            .build()
            .map_err(|e| Error::Solver(format!("clarabel settings: {e}")))?;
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
        match solver.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {
                let mut x = solver.solution.x.clone();
                // Interior-point iterates sit within tolerance of the box: land them inside.
                for ((value, &lo), &hi) in x.iter_mut().zip(self.lower).zip(self.upper) {
                    *value = value.clamp(lo, hi);
                }
                Ok(QpOutcome::Solved(x))
            }
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                Ok(QpOutcome::Infeasible)
            }
            other => Err(Error::Solver(format!(
                "clarabel stopped with status {other:?}"
            ))),
        }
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
