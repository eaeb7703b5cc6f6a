//! Exact physics where the paper approximates (DESIGN.md "Physics"):
//!
//! - the bending that minimises the segment energy (Eq. 13) on the collision disc
//!   `|s| <= sigma(d) = min(d / (2 R_o), 1)` (Eq. 3), instead of the radial projection;
//! - the segment lengths that minimise the whole arm's energy under the tendon, instead of
//!   springs in series with `K_eq = sum k` (Eq. 17-18).
//!
//! At a fixed length `d` with `u = l0 - d`, Eq. 13 is the quadratic
//! `E(s) = 1/2 s^T H s + g^T s + 1/2 K u^2` with `H = 4 R^2 A`, `g = 2 R u b`.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};

use crate::error::{Error, Result};
use crate::geometry::SegmentGeometry;
use crate::segment::{RingSums, SegmentPose};
use crate::tension::radius_slope;

/// The minimiser of Eq. 13 over the disc `|s| <= radius` at length `d`, and the disc's
/// multiplier `mu >= 0` (`(H + mu I) s = -g`; 0 when the free minimum lies inside).
/// A 2x2 trust-region problem: the closed form, or a Newton solve of the secular equation
/// `|(H + mu I)^-1 g| = radius` on the eigenbasis of `A`.
pub fn disc_minimum(
    sums: &RingSums,
    geometry: &SegmentGeometry,
    length: f64,
    radius: f64,
) -> (Vector2<f64>, f64) {
    let r = geometry.spring_radius;
    let u = geometry.rest_length - length;
    let free = -(u / (2.0 * r)) * sums.a_inverse_b();
    if free.norm() <= radius {
        return (free, 0.0);
    }
    if radius <= 0.0 {
        return (Vector2::zeros(), f64::INFINITY);
    }
    let eigen = sums.a.symmetric_eigen();
    let h = eigen.eigenvalues * (4.0 * r * r);
    let g = eigen.eigenvectors.transpose() * (sums.b * (2.0 * r * u));
    let norm_at = |mu: f64| -> (f64, f64) {
        let (a, b) = (g[0] / (h[0] + mu), g[1] / (h[1] + mu));
        let q = (a * a + b * b).sqrt();
        // d|s|/dmu = -(sum g_i^2 / (h_i + mu)^3) / |s|
        let dq = -(a * a / (h[0] + mu) + b * b / (h[1] + mu)) / q;
        (q, dq)
    };
    // Newton on phi(mu) = 1/radius - 1/|s(mu)|, nearly linear in mu: from mu = 0 (where
    // |s| > radius) the iterates increase monotonically to the root.
    let mut mu = 0.0;
    for _ in 0..100 {
        let (q, dq) = norm_at(mu);
        let phi = 1.0 / radius - 1.0 / q;
        let step = phi / (dq / (q * q));
        mu -= step;
        if step.abs() <= 1e-15 * mu.abs().max(f64::MIN_POSITIVE) {
            break;
        }
    }
    let mu = mu.max(0.0);
    // Componentwise: h_i + mu > 0 since A is positive definite (its conditioning is checked
    // before any solve); a non-finite result is caught by the forward solve's final check.
    let solved = Vector2::new(-g[0] / (h[0] + mu), -g[1] / (h[1] + mu));
    let s = eigen.eigenvectors * solved;
    // Land exactly on the boundary.
    (s * (radius / s.norm()), mu)
}

/// The optimality system of the disc minimum on its boundary, `(H + mu I) s = -g`,
/// `s . s = sigma^2`, linearised: `[H + mu I, s; s^T, 0] [ds; dmu] = [top; bottom]`.
pub struct DiscKkt {
    lu: nalgebra::LU<f64, nalgebra::U3, nalgebra::U3>,
    /// The disc multiplier `mu >= 0`.
    pub mu: f64,
}

impl DiscKkt {
    pub fn new(sums: &RingSums, geometry: &SegmentGeometry, pose: &SegmentPose) -> Self {
        let r = geometry.spring_radius;
        let s = pose.s;
        let h = sums.a * (4.0 * r * r);
        let g = sums.b * (2.0 * r * (geometry.rest_length - pose.length));
        let mu = (-s.dot(&(h * s + g)) / s.norm_squared()).max(0.0);
        let shifted = h + Matrix2::identity() * mu;
        let system = Matrix3::new(
            shifted[(0, 0)],
            shifted[(0, 1)],
            s.x,
            shifted[(1, 0)],
            shifted[(1, 1)],
            s.y,
            s.x,
            s.y,
            0.0,
        );
        DiscKkt {
            lu: system.lu(),
            mu,
        }
    }

    /// `(ds, dmu)` for a perturbation with right-hand side `[top; bottom]`.
    pub fn solve(&self, top: Vector2<f64>, bottom: f64) -> (Vector2<f64>, f64) {
        // Regular whenever s != 0 and H + mu I is positive definite; otherwise NaN, which the
        // Jacobian's final finiteness check turns into an error.
        match self.lu.solve(&Vector3::new(top.x, top.y, bottom)) {
            Some(x) => (Vector2::new(x.x, x.y), x.z),
            None => (Vector2::repeat(f64::NAN), f64::NAN),
        }
    }

    /// `(ds/dd, dmu/dd)`: `dg/dd = -2R b`, `dsigma/dd = 1/(2 R_o)` below the cap.
    pub fn by_length(
        &self,
        sums: &RingSums,
        geometry: &SegmentGeometry,
        pose: &SegmentPose,
    ) -> (Vector2<f64>, f64) {
        let sigma = pose.s.norm();
        self.solve(
            sums.b * (2.0 * geometry.spring_radius),
            sigma * radius_slope(geometry, pose.length),
        )
    }
}

/// One segment's energy minimised over its bending at length `d`, `e(d)`, differentiated:
/// `(e'(d), e''(d), pose)`. With the disc (`cone`): `e' = -(K u + 2R b.s) - mu sigma sigma'`,
/// `e'' = K - 2R b.ds/dd - sigma' (sigma dmu/dd + mu sigma')`; free: `e' = -K_eff u`,
/// `e'' = K_eff`. `e` is convex, so `e'` increases with `d`.
fn reduced_energy_slope(
    sums: &RingSums,
    geometry: &SegmentGeometry,
    length: f64,
    cone: bool,
) -> (f64, f64, SegmentPose) {
    let u = geometry.rest_length - length;
    let radius = if cone {
        geometry.max_inclination_sine(length)
    } else {
        f64::INFINITY
    };
    let (s, mu) = disc_minimum(sums, geometry, length, radius);
    let pose = SegmentPose {
        length,
        s,
        at_limit: mu > 0.0,
    };
    if mu == 0.0 {
        let k_eff = effective_axial_stiffness(sums);
        return (-k_eff * u, k_eff, pose);
    }
    let r = geometry.spring_radius;
    let sigma = s.norm();
    let slope = radius_slope(geometry, length);
    let first = -(sums.total * u + 2.0 * r * sums.b.dot(&s)) - mu * sigma * slope;
    let kkt = DiscKkt::new(sums, geometry, &pose);
    let (ds, dmu) = kkt.by_length(sums, geometry, &pose);
    let second = sums.total - 2.0 * r * sums.b.dot(&ds) - slope * (sigma * dmu + kkt.mu * slope);
    (first, second, pose)
}

/// The length `d in [0, l0]` where `e'(d) = -F` (a segment pulled by force `F`), by Newton's
/// method kept inside a shrinking bracket; `0` when even a closed segment pushes back less.
fn length_under_force(
    sums: &RingSums,
    geometry: &SegmentGeometry,
    force: f64,
    cone: bool,
    guess: f64,
) -> (f64, f64, SegmentPose) {
    let l0 = geometry.rest_length;
    let floor = 1e-12 * l0;
    let (slope_at_floor, curvature_floor, _) = reduced_energy_slope(sums, geometry, floor, cone);
    if slope_at_floor + force >= 0.0 {
        return (
            0.0,
            curvature_floor,
            // Closed: the plates lie flat on each other (the disc has radius 0).
            SegmentPose {
                length: 0.0,
                s: Vector2::zeros(),
                at_limit: cone,
            },
        );
    }
    let (mut lo, mut hi) = (floor, l0);
    let mut d = guess.clamp(floor, l0);
    let mut last = reduced_energy_slope(sums, geometry, d, cone);
    for _ in 0..200 {
        let (slope, curvature, _) = last;
        let residual = slope + force;
        if residual > 0.0 {
            hi = d;
        } else {
            lo = d;
        }
        let newton = d - residual / curvature;
        let next = if curvature > 0.0 && newton > lo && newton < hi {
            newton
        } else {
            0.5 * (lo + hi)
        };
        if (next - d).abs() <= 1e-15 * l0 || hi - lo <= 1e-15 * l0 {
            d = next;
            last = reduced_energy_slope(sums, geometry, d, cone);
            break;
        }
        d = next;
        last = reduced_energy_slope(sums, geometry, d, cone);
    }
    (d, last.1, last.2)
}

/// The whole arm's energy minimum under the tendon (`lengths='exact'`) by a monotone 1-D
/// search on the tendon force: each segment's length `d_i(F)` solves `e_i'(d) = -F`, and
/// `sum_i d_i(F)` decreases with `F`, so safeguarded Newton on `F` finds `sum d_i = l_t`.
/// Exact to rounding, with the collision discs (`cone`) and `d_i >= 0`. Writes the lengths and
/// bending; returns `F` (N). `start` is a first guess of `F` (the closed form's).
pub fn solve_by_force_search(
    sums: &[RingSums],
    geometries: &[SegmentGeometry],
    cone: bool,
    tendon_length: f64,
    start: f64,
    lengths: &mut [f64],
    bending: &mut [Vector2<f64>],
) -> f64 {
    let n = sums.len();
    // Beyond the largest closed-segment push-back every length is 0.
    let mut hi = (0..n)
        .map(|i| {
            -reduced_energy_slope(
                &sums[i],
                &geometries[i],
                1e-12 * geometries[i].rest_length,
                cone,
            )
            .0
        })
        .fold(0.0, f64::max);
    let mut lo = 0.0;
    let mut force = if start > lo && start < hi {
        start
    } else {
        0.5 * hi
    };
    for (i, d) in lengths.iter_mut().enumerate() {
        *d = (geometries[i].rest_length - force / sums[i].total.max(f64::MIN_POSITIVE))
            .clamp(0.0, geometries[i].rest_length);
    }
    for _ in 0..200 {
        let mut total = 0.0;
        let mut rate = 0.0; // d(sum d_i)/dF = -sum 1/e_i''
        for i in 0..n {
            let (d, curvature, pose) =
                length_under_force(&sums[i], &geometries[i], force, cone, lengths[i]);
            lengths[i] = d;
            bending[i] = pose.s;
            total += d;
            if d > 0.0 {
                rate -= 1.0 / curvature;
            }
        }
        let residual = total - tendon_length;
        if residual > 0.0 {
            lo = force;
        } else {
            hi = force;
        }
        if residual.abs() <= 1e-14 * tendon_length || hi - lo <= 1e-15 * hi {
            break;
        }
        let newton = force - residual / rate;
        force = if rate < 0.0 && newton > lo && newton < hi {
            newton
        } else {
            0.5 * (lo + hi)
        };
    }
    force
}

/// The axial stiffness of a segment whose bending relaxes freely, `K_eff = K - b^T A^-1 b`
/// (the Schur complement: minimising Eq. 13 over `s` leaves `1/2 K_eff (l0 - d)^2`), N/mm.
/// Positive for positive stiffness on `>= 3` springs. Equal to `K_eq` for `b = 0`.
pub fn effective_axial_stiffness(sums: &RingSums) -> f64 {
    sums.total - sums.b.dot(&sums.a_inverse_b())
}

/// Inputs of the whole-arm program for one segment.
pub struct SegmentProblem<'a> {
    pub geometry: &'a SegmentGeometry,
    pub stiffness: &'a [f64],
    /// The ring's spring directions.
    pub directions: &'a [[f64; 2]],
    /// Whether the collision cone `|s| <= d / (2 R_o)` applies.
    pub cone: bool,
}

/// The whole arm's energy minimum under the tendon with the collision cones and `d_i >= 0`
/// (DESIGN.md): `min sum_i E_i(d_i, s_i)` s.t. `sum d_i = l_t`, `|s_i| <= d_i / (2 R_o)`,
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
    let mut colptr = vec![0];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for col in 0..size {
        let block = col / 3;
        for (row, values) in p_dense.iter().enumerate().take(col + 1).skip(3 * block) {
            rowval.push(row);
            nzval.push(values[col % 3] * scale);
        }
        colptr.push(rowval.len());
    }
    let p = CscMatrix::new(size, size, colptr, rowval, nzval);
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
    let m = rows.len();
    let mut columns: Vec<Vec<(usize, f64)>> = vec![Vec::new(); size];
    let mut b = Vec::with_capacity(m);
    for (r, (entries, rhs)) in rows.iter().enumerate() {
        for &(c, v) in entries {
            columns[c].push((r, v));
        }
        b.push(*rhs);
    }
    let mut colptr = vec![0];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for column in &columns {
        for &(r, v) in column {
            rowval.push(r);
            nzval.push(v);
        }
        colptr.push(rowval.len());
    }
    let a = CscMatrix::new(m, size, colptr, rowval, nzval);
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-13)
        .tol_gap_rel(1e-13)
        .tol_feas(1e-13)
        .tol_ktratio(1e-10)
        .max_iter(400)
        .build()
        .map_err(|e| Error::Solver(format!("clarabel settings: {e}")))?;
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings)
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
    use crate::geometry::ArmGeometry;

    fn energy(
        geometry: &SegmentGeometry,
        k: &[f64],
        dirs: &[[f64; 2]],
        d: f64,
        s: Vector2<f64>,
    ) -> f64 {
        crate::segment::SegmentPose {
            length: d,
            s,
            at_limit: false,
        }
        .energy(geometry, k, dirs)
    }

    #[test]
    fn disc_minimum_beats_every_boundary_point_and_the_projection() {
        let arm = ArmGeometry::new(6, &[31.0], &[25.0], &[63.0]).unwrap();
        let k = [1.93, 0.83, 0.62, 0.50, 0.60, 0.60];
        let geometry = &arm.segments()[0];
        let sums = RingSums::new(&k, arm.directions(0));
        for d in [11.0, 13.0, 15.0] {
            let radius = geometry.max_inclination_sine(d);
            let (s, mu) = disc_minimum(&sums, geometry, d, radius);
            assert!(mu > 0.0 && (s.norm() - radius).abs() < 1e-15);
            let best = energy(geometry, &k, arm.directions(0), d, s);
            for step in 0..3600 {
                let angle = step as f64 * std::f64::consts::TAU / 3600.0;
                let other = Vector2::new(angle.cos(), angle.sin()) * radius;
                assert!(energy(geometry, &k, arm.directions(0), d, other) >= best - 1e-9);
            }
            // KKT: the gradient H s + g = -mu s points into the disc.
            let h = sums.a * (4.0 * 625.0);
            let g = sums.b * (2.0 * 25.0 * (31.0 - d));
            assert!((h * s + g + s * mu).norm() < 1e-9 * g.norm());
        }
    }

    #[test]
    fn effective_stiffness_is_the_schur_complement() {
        let arm = ArmGeometry::new(6, &[31.0], &[25.0], &[63.0]).unwrap();
        let k = [1.62, 1.60, 1.60, 0.58, 0.52, 0.52];
        let sums = RingSums::new(&k, arm.directions(0));
        let k_eff = effective_axial_stiffness(&sums);
        assert!(k_eff > 0.0 && k_eff < sums.total);
        // Minimised over s, Eq. 13 is 1/2 K_eff (l0 - d)^2.
        let geometry = &arm.segments()[0];
        let (s, _) = disc_minimum(&sums, geometry, 20.0, f64::INFINITY);
        let e = energy(geometry, &k, arm.directions(0), 20.0, s);
        assert!((e - 0.5 * k_eff * 121.0).abs() < 1e-9 * e);
        let uniform = RingSums::new(&[1.0; 6], arm.directions(0));
        assert!((effective_axial_stiffness(&uniform) - 6.0).abs() < 1e-12);
    }
}
