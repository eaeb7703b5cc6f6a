//! The one adapter for clarabel: sparse matrices from triplets, the solver settings, and the
//! convex programs the library solves with it: the controller's bounded least squares
//! (Eq. 21), the direct stiffness solve, and the whole-arm energy SOCP of `lengths='exact'`
//! (kept as the oracle of the exact force search).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{DMatrix, DVector, Vector2};

use crate::error::{Error, Result};
use crate::model::SegmentGeometry;

/// Entries of a sparse matrix in any order; repeated entries add up.
#[derive(Default)]
struct Triplets {
    rows: Vec<usize>,
    columns: Vec<usize>,
    values: Vec<f64>,
}

impl Triplets {
    /// Add an entry, skipping exact zeros.
    fn push(&mut self, row: usize, column: usize, value: f64) {
        if value != 0.0 {
            self.push_kept(row, column, value);
        }
    }

    /// Add an entry even when it is zero (a pattern that later updates fill).
    fn push_kept(&mut self, row: usize, column: usize, value: f64) {
        self.rows.push(row);
        self.columns.push(column);
        self.values.push(value);
    }

    fn into_csc(self, rows: usize, columns: usize) -> CscMatrix<f64> {
        CscMatrix::new_from_triplets(rows, columns, self.rows, self.columns, self.values)
    }
}

/// The accuracy a program is solved to.
#[derive(Clone, Copy)]
enum Tolerance {
    /// clarabel's defaults (the retry of a stalled tight solve).
    Default,
    /// 1e-10: the QPs.
    Tight,
    /// 1e-13, more iterations: the whole-arm SOCP oracle.
    Program,
}

/// Quiet clarabel settings (its default prints to stdout); `presolve` off for solvers whose
/// data is updated in place.
fn settings(tolerance: Tolerance, presolve: bool) -> Result<DefaultSettings<f64>> {
    let mut builder = DefaultSettingsBuilder::default();
    builder.verbose(false).presolve_enable(presolve);
    match tolerance {
        Tolerance::Default => {}
        Tolerance::Tight => {
            builder
                .tol_gap_abs(1e-10)
                .tol_gap_rel(1e-10)
                .tol_feas(1e-10);
        }
        Tolerance::Program => {
            builder
                .tol_gap_abs(1e-13)
                .tol_gap_rel(1e-13)
                .tol_feas(1e-13)
                .tol_ktratio(1e-10)
                .max_iter(400);
        }
    }
    builder
        .build()
        .map_err(|e| Error::Solver(format!("clarabel settings: {e}")))
}

/// `min 1/2 x^T H x + f^T x` subject to `E x = 0` (if `equality` has rows), `G x <= h` (if
/// `inequality` is given) and `lower <= x <= upper`. `H` must be symmetric positive
/// semidefinite.
pub struct BoxQp<'a> {
    /// `H`, symmetric positive semidefinite.
    pub hessian: &'a DMatrix<f64>,
    /// `f`.
    pub linear: &'a DVector<f64>,
    /// `E` of the equality `E x = 0`, if any.
    pub equality: Option<&'a DMatrix<f64>>,
    /// `(G, h)` of the inequality `G x <= h`, if any.
    pub inequality: Option<(&'a DMatrix<f64>, &'a [f64])>,
    /// Lower bounds of `x`.
    pub lower: &'a [f64],
    /// Upper bounds of `x`.
    pub upper: &'a [f64],
}

/// Outcome of a QP that may legitimately have no solution.
pub enum QpOutcome {
    /// The minimiser.
    Solved(Vec<f64>),
    /// No point satisfies the constraints.
    Infeasible,
}

/// Column-compressed copy of the upper triangle (`upper_only`) or all of a dense matrix,
/// dropping exact zeros.
fn to_csc(matrix: &DMatrix<f64>, upper_only: bool) -> CscMatrix<f64> {
    let mut triplets = Triplets::default();
    for c in 0..matrix.ncols() {
        let last = if upper_only {
            (c + 1).min(matrix.nrows())
        } else {
            matrix.nrows()
        };
        for r in 0..last {
            triplets.push(r, c, matrix[(r, c)]);
        }
    }
    triplets.into_csc(matrix.nrows(), matrix.ncols())
}

/// A diagonal change of variables `x = D y` with `D_i` the size of variable `i`'s box, and the
/// objective divided by its largest curvature: clarabel then sees O(1) data whatever the units
/// (stiffness bounds of 1e-100 or 1e100 N/mm included).
struct Scaling {
    column: Vec<f64>,
    objective: f64,
}

impl Scaling {
    fn new(hessian: &DMatrix<f64>, linear: &DVector<f64>, lower: &[f64], upper: &[f64]) -> Self {
        let column: Vec<f64> = lower
            .iter()
            .zip(upper)
            .map(|(lo, hi)| {
                let size = lo.abs().max(hi.abs());
                if size.is_finite() && size > 0.0 {
                    size
                } else {
                    1.0
                }
            })
            .collect();
        // The larger of the curvature and the slope over the unit box: an objective that is
        // nearly linear there (a tiny box) stays O(1) too.
        let size = (0..column.len())
            .map(|i| (hessian[(i, i)] * column[i] * column[i]).max((linear[i] * column[i]).abs()))
            .fold(0.0, f64::max);
        let objective = if size.is_finite() && size > 0.0 {
            size
        } else {
            1.0
        };
        Scaling { column, objective }
    }

    fn hessian(&self, hessian: &DMatrix<f64>) -> DMatrix<f64> {
        DMatrix::from_fn(hessian.nrows(), hessian.ncols(), |r, c| {
            hessian[(r, c)] * self.column[r] * self.column[c] / self.objective
        })
    }

    fn linear(&self, linear: &DVector<f64>) -> DVector<f64> {
        DVector::from_fn(linear.len(), |i, _| {
            linear[i] * self.column[i] / self.objective
        })
    }

    /// An equality `E x = 0` in the scaled variables, each row of unit length (its right-hand
    /// side is 0, so rows scale freely).
    fn equality(&self, matrix: &DMatrix<f64>) -> DMatrix<f64> {
        let mut scaled = DMatrix::from_fn(matrix.nrows(), matrix.ncols(), |r, c| {
            matrix[(r, c)] * self.column[c]
        });
        for mut row in scaled.row_iter_mut() {
            let norm = row.norm();
            if norm > 0.0 && norm.is_finite() {
                row /= norm;
            }
        }
        scaled
    }

    /// An inequality `G x <= h` in the scaled variables, each row (and its bound) divided by
    /// its length.
    fn inequality(&self, matrix: &DMatrix<f64>, bound: &[f64]) -> (DMatrix<f64>, Vec<f64>) {
        let mut scaled = DMatrix::from_fn(matrix.nrows(), matrix.ncols(), |r, c| {
            matrix[(r, c)] * self.column[c]
        });
        let mut bound = bound.to_vec();
        for (mut row, bound) in scaled.row_iter_mut().zip(bound.iter_mut()) {
            let norm = row.norm();
            if norm > 0.0 && norm.is_finite() {
                row /= norm;
                *bound /= norm;
            }
        }
        (scaled, bound)
    }

    fn bound(&self, bound: &[f64]) -> Vec<f64> {
        bound.iter().zip(&self.column).map(|(b, c)| b / c).collect()
    }

    /// The solution in the original variables, landed inside the original box.
    fn undo(&self, outcome: QpOutcome, lower: &[f64], upper: &[f64]) -> QpOutcome {
        match outcome {
            QpOutcome::Solved(y) => QpOutcome::Solved(
                y.iter()
                    .zip(&self.column)
                    .zip(lower.iter().zip(upper))
                    .map(|((y, c), (&lo, &hi))| (y * c).clamp(lo, hi))
                    .collect(),
            ),
            QpOutcome::Infeasible => QpOutcome::Infeasible,
        }
    }
}

impl BoxQp<'_> {
    /// Solve with tight tolerances, in scaled variables.
    ///
    /// ```
    /// use nalgebra::{DMatrix, DVector};
    /// use stiffarm::solvers::{BoxQp, QpOutcome};
    /// // min 1/2 |x|^2 - (2, 0.5) . x on the box [-1, 1]^2: (2, 0.5) clipped, (1, 0.5).
    /// let (hessian, linear) = (DMatrix::identity(2, 2), DVector::from_vec(vec![-2.0, -0.5]));
    /// let problem = BoxQp {
    ///     hessian: &hessian,
    ///     linear: &linear,
    ///     equality: None,
    ///     inequality: None,
    ///     lower: &[-1.0, -1.0],
    ///     upper: &[1.0, 1.0],
    /// };
    /// let QpOutcome::Solved(x) = problem.solve().unwrap() else { panic!("feasible") };
    /// assert!((x[0] - 1.0).abs() < 1e-8 && (x[1] - 0.5).abs() < 1e-8);
    /// // With x1 + x2 <= 1 as well: the closest point of that edge, (1, 0).
    /// let (rows, bound) = (DMatrix::from_row_slice(1, 2, &[1.0, 1.0]), [1.0]);
    /// let cut = BoxQp { inequality: Some((&rows, &bound[..])), ..problem };
    /// let QpOutcome::Solved(x) = cut.solve().unwrap() else { panic!("feasible") };
    /// assert!((x[0] - 1.0).abs() < 1e-8 && x[1].abs() < 1e-8);
    /// ```
    pub fn solve(&self) -> Result<QpOutcome> {
        self.solve_scaled(Tolerance::Tight)
    }

    /// A small problem (the controller's) with `H` positive definite and `x = 0` feasible:
    /// exactly, by the dense active-set method, falling back to [`BoxQp::solve`] when that
    /// does not finish.
    ///
    /// ```
    /// use nalgebra::{DMatrix, DVector};
    /// use stiffarm::solvers::{BoxQp, QpOutcome};
    /// let (hessian, linear) = (DMatrix::identity(2, 2), DVector::from_vec(vec![-2.0, -0.5]));
    /// let problem = BoxQp {
    ///     hessian: &hessian,
    ///     linear: &linear,
    ///     equality: None,
    ///     inequality: None,
    ///     lower: &[-1.0, -1.0],
    ///     upper: &[1.0, 1.0],
    /// };
    /// // On the bound exactly, where an interior point stops just inside it.
    /// let QpOutcome::Solved(x) = problem.solve_small().unwrap() else { panic!("feasible") };
    /// assert_eq!(x, [1.0, 0.5]);
    /// ```
    pub fn solve_small(&self) -> Result<QpOutcome> {
        match self.solve_active_set() {
            Some(x) => Ok(QpOutcome::Solved(x.as_slice().to_vec())),
            None => self.solve(),
        }
    }

    fn solve_scaled(&self, tolerance: Tolerance) -> Result<QpOutcome> {
        let scaling = Scaling::new(self.hessian, self.linear, self.lower, self.upper);
        let (hessian, linear) = (scaling.hessian(self.hessian), scaling.linear(self.linear));
        let equality = self.equality.map(|e| scaling.equality(e));
        let inequality = self.inequality.map(|(g, h)| scaling.inequality(g, h));
        let (lower, upper) = (scaling.bound(self.lower), scaling.bound(self.upper));
        let scaled = BoxQp {
            hessian: &hessian,
            linear: &linear,
            equality: equality.as_ref(),
            inequality: inequality.as_ref().map(|(g, h)| (g, h.as_slice())),
            lower: &lower,
            upper: &upper,
        };
        let outcome = scaled.solve_with(settings(tolerance, true)?)?;
        Ok(scaling.undo(outcome, self.lower, self.upper))
    }

    fn solve_with(&self, settings: clarabel::solver::DefaultSettings<f64>) -> Result<QpOutcome> {
        let n = self.linear.len();
        let n_eq = self.equality.map_or(0, |e| e.nrows());
        let n_in = self.inequality.map_or(0, |(g, _)| g.nrows());
        // Constraint rows: [E; G; I; -I] x + s = [0; h; upper; -lower],
        // s in {0} x R+^(n_in + 2n).
        let mut a = DMatrix::<f64>::zeros(n_eq + n_in + 2 * n, n);
        let mut b = vec![0.0; n_eq + n_in + 2 * n];
        if let Some(e) = self.equality {
            a.view_mut((0, 0), (n_eq, n)).copy_from(e);
        }
        if let Some((g, h)) = self.inequality {
            a.view_mut((n_eq, 0), (n_in, n)).copy_from(g);
            b[n_eq..n_eq + n_in].copy_from_slice(h);
        }
        let boxed = n_eq + n_in;
        for i in 0..n {
            a[(boxed + i, i)] = 1.0;
            b[boxed + i] = self.upper[i];
            a[(boxed + n + i, i)] = -1.0;
            b[boxed + n + i] = -self.lower[i];
        }
        let mut cones = Vec::with_capacity(2);
        if n_eq > 0 {
            cones.push(SupportedConeT::ZeroConeT(n_eq));
        }
        cones.push(SupportedConeT::NonnegativeConeT(n_in + 2 * n));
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
    /// Solves in all.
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

    /// Solve `min 1/2 x^T H x + f^T x` within `[lower, upper]`, reusing the kept solver.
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
        let scaling = Scaling::new(hessian, linear, lower, upper);
        let (hessian_scaled, linear_scaled) = (scaling.hessian(hessian), scaling.linear(linear));
        let (lower_scaled, upper_scaled) = (scaling.bound(lower), scaling.bound(upper));
        let outcome = self.solve_iteratively(BoxQp {
            hessian: &hessian_scaled,
            linear: &linear_scaled,
            equality: None,
            inequality: None,
            lower: &lower_scaled,
            upper: &upper_scaled,
        })?;
        Ok(scaling.undo(outcome, lower, upper))
    }

    /// The clarabel part of [`RepeatedBoxQp::solve`], on scaled data (a box QP only).
    fn solve_iteratively(&mut self, problem: BoxQp<'_>) -> Result<QpOutcome> {
        let BoxQp {
            hessian,
            linear,
            lower,
            upper,
            ..
        } = problem;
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
            // sparsity pattern (the values come in the same column-major order).
            let mut triplets = Triplets::default();
            let mut values = self.hessian_values.iter();
            for c in 0..n {
                for r in 0..=c {
                    triplets.push_kept(r, c, *values.next().unwrap_or(&0.0));
                }
            }
            let p = triplets.into_csc(n, n);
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
                settings(Tolerance::Tight, false)?,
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
                problem
                    .solve_scaled(Tolerance::Default)
                    .map_err(|e| Error::Solver(format!("{first}; retry: {e}")))
            }
            other => other,
        }
    }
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

/// Inputs of the whole-arm program for one segment.
pub struct SegmentProblem<'a> {
    /// The segment's geometry.
    pub geometry: &'a SegmentGeometry,
    /// Its ring, N/mm.
    pub stiffness: &'a [f64],
    /// The ring's spring directions.
    pub directions: &'a [[f64; 2]],
    /// Whether the collision cone `|s| <= d / (2 R_o)` applies.
    pub cone: bool,
}

/// The whole arm's energy minimum under the tendon with the collision cones and `d_i >= 0`
/// `min sum_i E_i(d_i, s_i)` s.t. `sum d_i = l_t`, `|s_i| <= d_i / (2 R_o)`,
/// `|s_i| <= 1`, `d_i >= 0`, a convex SOCP solved by clarabel. Writes `(d_i, s_i)` and returns
/// the tendon force `F` (N), the multiplier of the tendon constraint.
pub fn solve_arm_program(
    segments: &[SegmentProblem<'_>],
    tendon_length: f64,
    lengths: &mut [f64],
    bending: &mut [Vector2<f64>],
) -> Result<f64> {
    let n = segments.len();
    let size = 3 * n;
    // Objective: E_i = 1/2 sum_v k_v (l0 + w_v . x_i)^2 with x_i = (d, s_x, s_y),
    // w_v = (-1, 2R cos, 2R sin): P_i = sum k w w^T, q_i = l0 sum k w.
    let mut p_dense = vec![[0.0; 3]; size];
    let mut q = vec![0.0; size];
    for (i, segment) in segments.iter().enumerate() {
        let r2 = 2.0 * segment.geometry.spring_radius;
        for (&k, &[c, s]) in segment.stiffness.iter().zip(segment.directions) {
            let w = [-1.0, r2 * c, r2 * s];
            for a in 0..3 {
                for b in 0..3 {
                    p_dense[3 * i + a][b] += k * w[a] * w[b];
                }
                q[3 * i + a] += segment.geometry.rest_length * k * w[a];
            }
        }
    }
    // Scale the objective to O(1) for the solver.
    let scale = 1.0
        / p_dense
            .iter()
            .map(|row| row[0])
            .fold(0.0, f64::max)
            .max(f64::MIN_POSITIVE);
    let mut objective = Triplets::default();
    for col in 0..size {
        let block = col / 3;
        for (row, values) in p_dense.iter().enumerate().take(col + 1).skip(3 * block) {
            objective.push(row, col, values[col % 3] * scale);
        }
    }
    let p = objective.into_csc(size, size);
    let q: Vec<f64> = q.iter().map(|v| v * scale).collect();

    // Constraints, as rows of A x + s = b:
    let mut rows: Vec<(Vec<(usize, f64)>, f64)> = Vec::new();
    let mut cones = Vec::new();
    rows.push(((0..n).map(|i| (3 * i, 1.0)).collect(), tendon_length));
    cones.push(SupportedConeT::ZeroConeT(1));
    for i in 0..n {
        rows.push((vec![(3 * i, -1.0)], 0.0)); // d_i >= 0
    }
    cones.push(SupportedConeT::NonnegativeConeT(n));
    for (i, segment) in segments.iter().enumerate() {
        if !segment.cone {
            continue;
        }
        // (d / (2 R_o), s_x, s_y) in the second-order cone.
        rows.push((
            vec![(3 * i, -1.0 / (2.0 * segment.geometry.plate_radius))],
            0.0,
        ));
        rows.push((vec![(3 * i + 1, -1.0)], 0.0));
        rows.push((vec![(3 * i + 2, -1.0)], 0.0));
        cones.push(SupportedConeT::SecondOrderConeT(3));
        if segment.geometry.rest_length >= 2.0 * segment.geometry.plate_radius {
            // |s| <= 1 where d may exceed 2 R_o.
            rows.push((vec![], 1.0));
            rows.push((vec![(3 * i + 1, -1.0)], 0.0));
            rows.push((vec![(3 * i + 2, -1.0)], 0.0));
            cones.push(SupportedConeT::SecondOrderConeT(3));
        }
    }
    let mut constraints = Triplets::default();
    let mut b = Vec::with_capacity(rows.len());
    for (r, (entries, rhs)) in rows.iter().enumerate() {
        for &(c, v) in entries {
            constraints.push(r, c, v);
        }
        b.push(*rhs);
    }
    let a = constraints.into_csc(rows.len(), size);
    let mut solver =
        DefaultSolver::new(&p, &q, &a, &b, &cones, settings(Tolerance::Program, true)?)
            .map_err(|e| Error::Solver(format!("clarabel setup: {e}")))?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {}
        other => {
            return Err(Error::Solver(format!(
                "the whole-arm energy program (lengths='exact') stopped with status {other:?}"
            )))
        }
    }
    let x = &solver.solution.x;
    for i in 0..n {
        lengths[i] = x[3 * i].max(0.0);
        bending[i] = Vector2::new(x[3 * i + 1], x[3 * i + 2]);
    }
    // Stationarity in d carries z_0 (the tendon row) with the objective's scale.
    Ok(solver.solution.z[0] / scale)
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
            inequality: None,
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
                inequality: None,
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
            inequality: None,
            lower: &[1.0, 1.0],
            upper: &[2.0, 2.0],
        };
        assert!(matches!(qp.solve().unwrap(), QpOutcome::Infeasible));
        let qp = BoxQp {
            hessian: &h,
            linear: &f,
            equality: Some(&e),
            inequality: None,
            lower: &[-2.0, -2.0],
            upper: &[2.0, 2.0],
        };
        let QpOutcome::Solved(x) = qp.solve().unwrap() else {
            panic!()
        };
        assert!((x[0] + x[1]).abs() < 1e-9);
    }
}
