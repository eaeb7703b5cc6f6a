//! The loaded solve's working memory: the potential's derivatives at a point and the reduced
//! Newton system, in buffers that grow to an arm's size once and are reused (a batch chunk
//! keeps one in its pose), so Newton's iterations do not allocate; and the small dense
//! Cholesky factorisation they need.

use nalgebra::{DMatrix, DVector, Matrix3, Matrix3xX, Vector3};

use super::problem::{Coordinates, Evaluation, Loads, Mode};
use crate::error::{Error, Result};
use crate::jet::FrameJets;

/// The potential and its derivatives at one point, and the point itself (coordinates, loads,
/// whether the frames were evaluated), so a later request for the same point reuses it.
#[derive(Debug, Clone, Default)]
pub(super) struct Point {
    pub(super) potential: f64,
    pub(super) energy: f64,
    pub(super) least_slope: f64,
    pub(super) gradient: Vec<f64>,
    /// `total x total`, column-major.
    pub(super) hessian: Vec<f64>,
    /// The loads' part of `gradient` and `hessian` (zero without frames).
    pub(super) load_gradient: Vec<f64>,
    pub(super) load_hessian: Vec<f64>,
    /// The number of coordinates.
    pub(super) total: usize,
    /// `dP_tip/dz`, `3 x total` column-major (with frames).
    pub(super) tip_jacobian: Vec<f64>,
    /// The end effector, mm (with frames).
    pub(super) tip: Vector3<f64>,
    coordinates: Vec<Coordinates>,
    /// `None` until evaluated.
    loads: Option<Loads>,
    frames: bool,
}

/// `buffer` as `len` zeros, in the memory it already has where that suffices.
fn zeroed(buffer: &mut Vec<f64>, len: usize) {
    buffer.clear();
    buffer.resize(len, 0.0);
}

impl Point {
    /// Ready to be written at `coordinates` (`total` of them) under `loads`.
    pub(super) fn reset(
        &mut self,
        coordinates: &[Coordinates],
        loads: Loads,
        frames: bool,
        total: usize,
    ) {
        self.total = total;
        zeroed(&mut self.gradient, total);
        zeroed(&mut self.hessian, total * total);
        let loaded = if frames { total } else { 0 };
        zeroed(&mut self.load_gradient, loaded);
        zeroed(&mut self.load_hessian, loaded * loaded);
        zeroed(&mut self.tip_jacobian, 3 * loaded);
        self.tip = Vector3::zeros();
        self.coordinates.clear();
        self.coordinates.extend_from_slice(coordinates);
        self.loads = Some(loads);
        self.frames = frames;
    }

    /// What the point was evaluated at: its coordinates, loads and whether with the frames.
    fn identity(&self) -> (&[Coordinates], Option<Loads>, bool) {
        (&self.coordinates, self.loads, self.frames)
    }

    /// Forget the point (another configuration's problem is next).
    pub(super) fn forget(&mut self) {
        self.loads = None;
    }

    /// Whether this is the point at `coordinates` under `loads`, with the frames if asked
    /// (of the same configuration: [`Point::forget`] between configurations).
    pub(super) fn is_at(&self, coordinates: &[Coordinates], loads: Loads, frames: bool) -> bool {
        self.loads == Some(loads)
            && (self.frames || !frames)
            && self.coordinates.as_slice() == coordinates
    }

    /// As the owned [`Evaluation`] an equilibrium keeps (evaluated with the frames).
    pub(super) fn to_evaluation(&self) -> Evaluation {
        debug_assert!(self.frames, "an equilibrium keeps the tip's Jacobian");
        let total = self.total;
        Evaluation {
            gradient: DVector::from_column_slice(&self.gradient),
            hessian: DMatrix::from_column_slice(total, total, &self.hessian),
            tip_jacobian: Matrix3xX::from_column_slice(&self.tip_jacobian),
        }
    }
}

/// The frames of one evaluation: each segment's jets, the composed frames and the loads'
/// moments, and each segment's first coordinate.
#[derive(Default)]
pub(super) struct Chain {
    pub(super) frames: Vec<FrameJets>,
    pub(super) rotations: Vec<Matrix3<f64>>,
    pub(super) origins: Vec<Vector3<f64>>,
    pub(super) moments: Vec<[Vector3<f64>; 3]>,
    pub(super) offsets: Vec<usize>,
}

/// The Newton system restricted to the moves a taut tendon allows (`Z^T H Z`, `Z^T g`; `Z`
/// eliminates the last open segment's length, `LoadedProblem::null_space`), built from a
/// [`Point`] by index without forming `Z`, and its Cholesky factor.
#[derive(Debug, Clone, Default)]
pub(super) struct Reduced {
    /// The full row of each reduced coordinate.
    rows: Vec<usize>,
    /// Whether each reduced coordinate is a length that the eliminated one balances.
    balances: Vec<bool>,
    /// The eliminated row (a taut tendon's last open length).
    eliminated: Option<usize>,
    /// `m x m`, column-major, its lower triangle written (all the factor and the
    /// eigen-decompositions read).
    pub(super) hessian: Vec<f64>,
    pub(super) gradient: Vec<f64>,
    factor: Vec<f64>,
    /// The factor's diagonal's reciprocals.
    inverse: Vec<f64>,
    /// The eliminated row's column.
    across: Vec<f64>,
    /// What the system was last built and factored from, and whether the factor exists: the
    /// same request again (the final checks at Newton's last point) reuses it.
    built_from: Option<Built>,
}

/// The inputs of a [`Reduced`] system and its factorisation's outcome.
#[derive(Debug, Clone, Default, PartialEq)]
struct Built {
    coordinates: Vec<Coordinates>,
    taut: bool,
    loads: Option<Loads>,
    frames: bool,
    load_factor: f64,
    definite: bool,
}

impl Reduced {
    /// The reduced coordinates of `coordinates` (a taut tendon or not).
    fn rows_of(&mut self, coordinates: &[Coordinates], taut: bool) {
        self.rows.clear();
        self.balances.clear();
        let mut last_length = None;
        let mut row = 0;
        for c in coordinates {
            if c.mode != Mode::Closed {
                last_length = Some(row);
            }
            row += c.dim();
        }
        self.eliminated = last_length.filter(|_| taut);
        let mut row = 0;
        for c in coordinates {
            for a in 0..c.dim() {
                if Some(row + a) != self.eliminated {
                    self.rows.push(row + a);
                    self.balances.push(a == 0 && self.eliminated.is_some());
                }
            }
            row += c.dim();
        }
    }

    /// The number of reduced coordinates.
    pub(super) fn dim(&self) -> usize {
        self.rows.len()
    }

    /// [`Reduced::build`] then [`Reduced::factor`] (whether the reduced Hessian is positive
    /// definite), unless the system is already that of these inputs.
    pub(super) fn prepare(
        &mut self,
        coordinates: &[Coordinates],
        taut: bool,
        point: &Point,
        load_factor: f64,
    ) -> bool {
        let (at, loads, frames) = point.identity();
        if let Some(built) = &self.built_from {
            if built.coordinates == coordinates
                && at == coordinates
                && built.taut == taut
                && built.loads == loads
                && loads.is_some()
                && built.frames == frames
                && built.load_factor == load_factor
            {
                return built.definite;
            }
        }
        self.build(coordinates, taut, point, load_factor);
        let definite = self.factor();
        let built = self.built_from.get_or_insert_with(Built::default);
        built.coordinates.clear();
        built.coordinates.extend_from_slice(coordinates);
        (built.taut, built.loads, built.frames) = (taut, loads, frames);
        (built.load_factor, built.definite) = (load_factor, definite);
        definite
    }

    /// Forget the system (another configuration's problem is next).
    pub(super) fn forget(&mut self) {
        if let Some(built) = &mut self.built_from {
            built.loads = None;
        }
    }

    /// `Z^T (H_springs + load_factor H_loads) Z` (its lower triangle) and `Z^T g` at `point`
    /// (`point.hessian` is `H_springs + H_loads`; `load_factor = 1` is the point's own problem).
    fn build(&mut self, coordinates: &[Coordinates], taut: bool, point: &Point, load_factor: f64) {
        self.rows_of(coordinates, taut);
        let (m, total) = (self.dim(), point.total);
        let shift = load_factor - 1.0;
        let full = |r: usize, c: usize| {
            let at = r + c * total;
            if shift == 0.0 {
                point.hessian[at]
            } else {
                point.hessian[at] + shift * point.load_hessian[at]
            }
        };
        zeroed(&mut self.hessian, m * m);
        for (j, &cj) in self.rows.iter().enumerate() {
            let column = &mut self.hessian[j * m + j..(j + 1) * m];
            let rows = &self.rows[j..];
            let springs = &point.hessian[cj * total..(cj + 1) * total];
            if shift == 0.0 {
                for (slot, &ri) in column.iter_mut().zip(rows) {
                    *slot = springs[ri];
                }
            } else {
                let loads = &point.load_hessian[cj * total..(cj + 1) * total];
                for (slot, &ri) in column.iter_mut().zip(rows) {
                    *slot = springs[ri] + shift * loads[ri];
                }
            }
        }
        if let Some(l) = self.eliminated {
            // Z e_j = e_(row j) - w_j e_l (w_j = 1 for a balancing length):
            // (Z^T H Z)_ij = H_ij - w_i H_lj - w_j H_il + w_i w_j H_ll, which moves only the
            // rows and columns of the balancing lengths.
            let corner = full(l, l);
            self.across.clear();
            self.across.extend(self.rows.iter().map(|&r| full(r, l)));
            for j in 0..m {
                let (bj, lj) = (self.balances[j], self.across[j]);
                for i in j..m {
                    let (bi, li) = (self.balances[i], self.across[i]);
                    let slot = &mut self.hessian[i + j * m];
                    match (bi, bj) {
                        (true, true) => *slot += corner - lj - li,
                        (true, false) => *slot -= lj,
                        (false, true) => *slot -= li,
                        (false, false) => {}
                    }
                }
            }
        }
        self.gradient.clear();
        for i in 0..m {
            self.gradient.push(self.reduce(&point.gradient, i));
        }
    }

    /// Reduced coordinate `i` of `Z^T v`.
    fn reduce(&self, full: &[f64], i: usize) -> f64 {
        match self.eliminated {
            Some(l) if self.balances[i] => full[self.rows[i]] - full[l],
            _ => full[self.rows[i]],
        }
    }

    /// `Z^T v` into `out`.
    pub(super) fn reduce_into(&self, full: &[f64], out: &mut Vec<f64>) {
        out.clear();
        for i in 0..self.dim() {
            out.push(self.reduce(full, i));
        }
    }

    /// `Z y` (a move in every coordinate, `total` of them) into `out`.
    pub(super) fn expand_into(&self, reduced: &[f64], total: usize, out: &mut Vec<f64>) {
        zeroed(out, total);
        for (i, &value) in reduced.iter().enumerate() {
            out[self.rows[i]] = value;
            if let (Some(l), true) = (self.eliminated, self.balances[i]) {
                out[l] -= value;
            }
        }
    }

    /// Factor the reduced Hessian; false where it is not positive definite.
    fn factor(&mut self) -> bool {
        let m = self.dim();
        self.factor.clone_from(&self.hessian);
        cholesky_in_place(&mut self.factor, m, &mut self.inverse)
    }

    /// `x <- S^-1 x` with the factor of [`Reduced::factor`].
    pub(super) fn solve_in_place(&self, x: &mut [f64]) {
        cholesky_solve(&self.factor, &self.inverse, self.dim(), x);
    }

    /// The reduced Hessian (its upper triangle mirrored from the lower) and gradient as
    /// nalgebra's (for the rare eigen-decompositions).
    pub(super) fn to_matrices(&self) -> (DMatrix<f64>, DVector<f64>) {
        let m = self.dim();
        let lower = DMatrix::from_column_slice(m, m, &self.hessian);
        (
            DMatrix::from_fn(m, m, |i, j| lower[(i.max(j), i.min(j))]),
            DVector::from_column_slice(&self.gradient),
        )
    }
}

/// The lower Cholesky factor of the symmetric `a` (`m x m`, column-major; its lower triangle
/// is read), in place, column by column, with its diagonal's reciprocals into `inverse`;
/// false where `a` is not positive definite.
fn cholesky_in_place(a: &mut [f64], m: usize, inverse: &mut Vec<f64>) -> bool {
    inverse.clear();
    for j in 0..m {
        let (done, rest) = a.split_at_mut(j * m);
        let column = &mut rest[..m];
        // column[j..] -= L[j.., k] L[j, k] over the columns k < j already factored.
        for k in 0..j {
            let factored = &done[k * m..(k + 1) * m];
            let weight = factored[j];
            for (value, &l) in column[j..].iter_mut().zip(&factored[j..]) {
                *value -= l * weight;
            }
        }
        let diagonal = column[j];
        if diagonal.is_nan() || diagonal <= 0.0 {
            return false;
        }
        let reciprocal = 1.0 / diagonal.sqrt();
        for value in &mut column[j..] {
            *value *= reciprocal;
        }
        inverse.push(reciprocal);
    }
    true
}

/// `x <- (L L^T)^-1 x` for the factor `l` of [`cholesky_in_place`] and its diagonal's
/// reciprocals.
fn cholesky_solve(l: &[f64], inverse: &[f64], m: usize, x: &mut [f64]) {
    for k in 0..m {
        let value = x[k] * inverse[k];
        x[k] = value;
        for (target, &entry) in x[k + 1..m].iter_mut().zip(&l[k * m + k + 1..(k + 1) * m]) {
            *target -= entry * value;
        }
    }
    for i in (0..m).rev() {
        let below: f64 = l[i * m + i + 1..(i + 1) * m]
            .iter()
            .zip(&x[i + 1..m])
            .map(|(a, b)| a * b)
            .sum();
        x[i] = (x[i] - below) * inverse[i];
    }
}

/// The active set and the coordinates.
#[derive(Debug, Clone, Default)]
pub(super) struct State {
    pub(super) coordinates: Vec<Coordinates>,
    pub(super) taut: bool,
}

/// What [`super::LoadedProblem::solve_in`] found, beside the coordinates in `state`.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Answer {
    pub(super) tendon_force: f64,
    pub(super) neutral: bool,
}

/// The working memory of [`super::LoadedProblem::solve_in`], reused from one configuration to
/// the next (it keeps no state between solves that changes an answer: every solve starts from
/// its own start). After a solve it holds the answer.
#[derive(Default)]
pub struct LoadedWorkspace {
    /// The point Newton stands on.
    pub(super) here: Point,
    /// The point last evaluated elsewhere (a line search's trial, a segment freed).
    pub(super) trial: Point,
    pub(super) chain: Chain,
    pub(super) reduced: Reduced,
    /// A move: the reduced direction, then in every coordinate.
    pub(super) direction: Vec<f64>,
    pub(super) step: Vec<f64>,
    pub(super) state: State,
    /// The state a continuation stage starts from.
    pub(super) saved: State,
    /// Coordinates being tried.
    pub(super) moved: Vec<Coordinates>,
    pub(super) answer: Answer,
}

impl Clone for LoadedWorkspace {
    /// A fresh workspace: its contents are scratch, and the frames' jets are not `Clone`.
    fn clone(&self) -> Self {
        LoadedWorkspace::default()
    }
}

impl std::fmt::Debug for LoadedWorkspace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LoadedWorkspace")
            .field("coordinates", &self.state.coordinates.len())
            .finish_non_exhaustive()
    }
}

impl LoadedWorkspace {
    /// Room for an arm of `n_segments` (at most `3 n` coordinates), asked for once:
    /// [`Error::OutOfMemory`] rather than an abort where the machine cannot give it.
    pub(super) fn reserve(&mut self, n_segments: usize) -> Result<()> {
        let total = 3 * n_segments;
        let square = total.saturating_mul(total);
        let out_of_memory = |_| Error::OutOfMemory {
            bytes: square.saturating_mul(std::mem::size_of::<f64>()),
        };
        for point in [&mut self.here, &mut self.trial] {
            for (buffer, len) in [
                (&mut point.gradient, total),
                (&mut point.load_gradient, total),
                (&mut point.hessian, square),
                (&mut point.load_hessian, square),
                (&mut point.tip_jacobian, 3 * total),
            ] {
                buffer
                    .try_reserve_exact(len.saturating_sub(buffer.len()))
                    .map_err(out_of_memory)?;
            }
        }
        for buffer in [
            &mut self.reduced.hessian,
            &mut self.reduced.factor,
            &mut self.reduced.gradient,
        ] {
            buffer.try_reserve_exact(square).map_err(out_of_memory)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::Rng;

    /// The in-place Cholesky solve against nalgebra's on random symmetric positive definite
    /// matrices, and an indefinite one refused.
    #[test]
    fn the_cholesky_solve_is_nalgebras() {
        let mut rng = Rng(71);
        for m in 1..10 {
            let a = DMatrix::from_fn(m, m, |_, _| rng.uniform(-1.0, 1.0));
            let spd = &a * a.transpose() + DMatrix::identity(m, m) * 0.1;
            let b = DVector::from_fn(m, |_, _| rng.uniform(-1.0, 1.0));
            let (mut factor, mut inverse) = (spd.as_slice().to_vec(), Vec::new());
            assert!(cholesky_in_place(&mut factor, m, &mut inverse));
            let mut x = b.as_slice().to_vec();
            cholesky_solve(&factor, &inverse, m, &mut x);
            let theirs = spd.clone().cholesky().unwrap().solve(&b);
            for (ours, theirs) in x.iter().zip(theirs.iter()) {
                assert!((ours - theirs).abs() < 1e-9 * theirs.abs().max(1.0));
            }
            let mut indefinite = (spd - DMatrix::identity(m, m) * 1e3).as_slice().to_vec();
            assert!(!cholesky_in_place(&mut indefinite, m, &mut inverse));
        }
    }
}
