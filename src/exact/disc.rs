//! The energy minimum of one segment on its plate-collision disc `|s| <= sigma(d)` (Eq. 3) at a
//! fixed length, and the optimality system that differentiates it (`workspace='exact'`).
//!
//! At a fixed length `d` with `u = l0 - d`, Eq. 13 is the quadratic
//! `E(s) = 1/2 s^T H s + g^T s + 1/2 K u^2` with `H = 4 R^2 A`, `g = 2 R u b`.

use nalgebra::{Matrix2, Vector2};

use crate::model::SegmentGeometry;
use crate::paper::RingSums;

/// The minimiser of Eq. 13 over the disc `|s| <= radius` at length `d`, and the disc's
/// multiplier `mu >= 0` (`(H + mu I) s = -g`; 0 when the free minimum lies inside).
/// A 2x2 trust-region problem: the closed form, or a Newton solve of the secular equation
/// `|(H + mu I)^-1 g| = radius` on the eigenbasis of `A`.
///
/// ```
/// use stiffarm::exact::disc_minimum;
/// use stiffarm::paper::{RingSums, SegmentPose};
/// use stiffarm::ArmGeometry;
///
/// let arm = ArmGeometry::new(6, &[31.0], &[25.0], &[63.0]).unwrap();
/// let (geometry, directions) = (&arm.segments()[0], arm.directions(0));
/// let stiffness = [2.0, 0.5, 0.5, 0.5, 0.5, 0.5];
/// let sums = RingSums::new(&stiffness, directions);
/// let length = 20.0;
/// // Inside the disc the closed form (Eq. 14) is the minimum.
/// let free = sums.free_bending(geometry, length);
/// assert_eq!(disc_minimum(&sums, geometry, length, 1.0), (free, 0.0));
/// // A smaller disc holds it on its boundary, below the energy (Eq. 13) of the radial
/// // projection the paper uses (Sec. III-A).
/// let radius = 0.5 * free.norm();
/// let (s, mu) = disc_minimum(&sums, geometry, length, radius);
/// assert!((s.norm() - radius).abs() < 1e-15 && mu > 0.0);
/// let energy = |s| SegmentPose { length, s, at_limit: true }.energy(geometry, &stiffness, directions);
/// assert!(energy(s) <= energy(free * 0.5));
/// ```
pub fn disc_minimum(
    sums: &RingSums,
    geometry: &SegmentGeometry,
    length: f64,
    radius: f64,
) -> (Vector2<f64>, f64) {
    let r = geometry.spring_radius;
    let u = geometry.rest_length - length;
    let free = sums.free_bending(geometry, length);
    if crate::model::length_2d(free.x, free.y) <= radius {
        return (free, 0.0);
    }
    if radius <= 0.0 {
        return (Vector2::zeros(), f64::INFINITY);
    }
    let (eigenvalues, eigenvectors) = symmetric_eigen_2x2(&sums.a);
    let h = eigenvalues * (4.0 * r * r);
    let g = eigenvectors.transpose() * (sums.b * (2.0 * r * u));
    let norm_at = |mu: f64| -> (f64, f64) {
        let (a, b) = (g[0] / (h[0] + mu), g[1] / (h[1] + mu));
        let q = (a * a + b * b).sqrt();
        // d|s|/dmu = -(sum g_i^2 / (h_i + mu)^3) / |s|
        let dq = -(a * a / (h[0] + mu) + b * b / (h[1] + mu)) / q;
        (q, dq)
    };
    // Newton on phi(mu) = 1/radius - 1/|s(mu)|, nearly linear in mu: from below the root (mu = 0
    // has |s| > radius) the iterates increase monotonically to it. Started at a lower bound:
    // |s(mu)|^2 = sum g_i^2 / (h_i + mu)^2 is at least each of its terms and at least
    // |g|^2 / (h_max + mu)^2, so at the root mu >= |g_i| / radius - h_i and
    // mu >= |g| / radius - h_max.
    let h_max = h[0].max(h[1]);
    // |g| without overflow in its squares (a plain norm turned mu into inf for |g| > 1e154).
    let mut mu = (crate::model::length_2d(g[0], g[1]) / radius - h_max)
        .max(g[0].abs() / radius - h[0])
        .max(g[1].abs() / radius - h[1])
        .max(0.0);
    // Near the root the steps shrink quadratically down to rounding noise of about
    // eps (h_max + mu), which a tolerance relative to mu alone may never meet (that ran all 100
    // iterations for about 1 in 15 calls of the force search): stop at either, or where a
    // small step no longer shrinks (the noise cycling).
    let mut previous_step = f64::INFINITY;
    for _ in 0..100 {
        let (q, dq) = norm_at(mu);
        let phi = 1.0 / radius - 1.0 / q;
        let step = phi / (dq / (q * q));
        if step.abs() >= previous_step.abs() && step.abs() <= 1e-12 * mu.abs() {
            break;
        }
        mu -= step;
        previous_step = step;
        let noise = 4.0 * f64::EPSILON * (h_max + mu.abs());
        if step.abs() <= (1e-15 * mu.abs()).max(noise).max(f64::MIN_POSITIVE) {
            break;
        }
    }
    // A NaN stays NaN (and the pose's finiteness check reports it) rather than reading as 0.
    let mu = if mu.is_nan() { mu } else { mu.max(0.0) };
    // Componentwise: h_i + mu > 0 since A is positive definite (its conditioning is checked
    // before any solve); a non-finite result is caught by the forward solve's final check.
    let solved = Vector2::new(-g[0] / (h[0] + mu), -g[1] / (h[1] + mu));
    let s = eigenvectors * solved;
    // Land exactly on the boundary.
    (s * (radius / s.norm()), mu)
}

/// Eigenvalues (largest first) and eigenvectors (columns) of a symmetric positive definite
/// 2x2 matrix in closed form: the force search calls the disc minimum a hundred times per
/// configuration, and nalgebra's general iteration cost a third of it. Written without
/// cancellation: `lambda_1 = m + r` with `r >= |a - c| / 2`, `lambda_2 = det / lambda_1`, and
/// the eigenvector of `lambda_1` from the row whose diagonal is the larger.
fn symmetric_eigen_2x2(a: &Matrix2<f64>) -> (Vector2<f64>, Matrix2<f64>) {
    let (p, q, c) = (a[(0, 0)], a[(0, 1)], a[(1, 1)]);
    let half_gap = 0.5 * (p - c);
    let radius = crate::model::length_2d(half_gap, q);
    let largest = 0.5 * (p + c) + radius;
    let smallest = if largest > 0.0 {
        (p * c - q * q) / largest
    } else {
        0.5 * (p + c) - radius
    };
    let (x, y) = if p >= c {
        (half_gap + radius, q)
    } else {
        (q, -half_gap + radius)
    };
    let norm = crate::model::length_2d(x, y);
    let (x, y) = if norm > 0.0 {
        (x / norm, y / norm)
    } else {
        // A multiple of the identity: any basis.
        (1.0, 0.0)
    };
    (Vector2::new(largest, smallest), Matrix2::new(x, -y, y, x))
}

/// The optimality system of the disc minimum on its boundary, `(H + mu I) s = -g`,
/// `s . s = sigma^2`, linearised: `[H + mu I, s; s^T, 0] [ds; dmu] = [top; bottom]`.
pub struct DiscKkt {
    lu: Lu3,
    /// The disc multiplier `mu >= 0`.
    pub mu: f64,
}

impl DiscKkt {
    /// The system at a boundary optimum `s` (`|s| = sigma(d)`) of the segment at length `d`.
    pub fn new(sums: &RingSums, geometry: &SegmentGeometry, length: f64, s: Vector2<f64>) -> Self {
        let r = geometry.spring_radius;
        let h = sums.a * (4.0 * r * r);
        let g = sums.b * (2.0 * r * (geometry.rest_length - length));
        let mu = (-s.dot(&(h * s + g)) / s.norm_squared()).max(0.0);
        let shifted = h + Matrix2::identity() * mu;
        let system = [
            [shifted[(0, 0)], shifted[(0, 1)], s.x],
            [shifted[(1, 0)], shifted[(1, 1)], s.y],
            [s.x, s.y, 0.0],
        ];
        DiscKkt {
            lu: Lu3::new(system),
            mu,
        }
    }

    /// `(ds, dmu)` for a perturbation with right-hand side `[top; bottom]`.
    pub fn solve(&self, top: Vector2<f64>, bottom: f64) -> (Vector2<f64>, f64) {
        // Regular whenever s != 0 and H + mu I is positive definite; otherwise NaN, which the
        // Jacobian's final finiteness check turns into an error.
        match self.lu.solve([top.x, top.y, bottom]) {
            Some([x, y, z]) => (Vector2::new(x, y), z),
            None => (Vector2::repeat(f64::NAN), f64::NAN),
        }
    }

    /// `(ds/dd, dmu/dd)`: `dg/dd = -2R b`, `dsigma/dd = 1/(2 R_o)` below the cap.
    pub fn by_length(
        &self,
        sums: &RingSums,
        geometry: &SegmentGeometry,
        length: f64,
        s: Vector2<f64>,
    ) -> (Vector2<f64>, f64) {
        self.solve(
            sums.b * (2.0 * geometry.spring_radius),
            s.norm() * geometry.max_inclination_slope(length),
        )
    }
}

/// `P A = L U` of a 3x3 matrix with partial (row) pivoting (the pivoting of nalgebra's `LU`,
/// which it replaces in a quarter of the instructions): the force search factors one per
/// segment and force.
struct Lu3 {
    /// `L` below the diagonal (unit diagonal implied), `U` on and above it.
    factors: [[f64; 3]; 3],
    /// Row `i` of `P A` is row `rows[i]` of `A`.
    rows: [usize; 3],
}

impl Lu3 {
    fn new(mut a: [[f64; 3]; 3]) -> Self {
        let mut rows = [0, 1, 2];
        for k in 0..3 {
            let pivot = (k..3).fold(k, |best, i| {
                if a[i][k].abs() > a[best][k].abs() {
                    i
                } else {
                    best
                }
            });
            a.swap(k, pivot);
            rows.swap(k, pivot);
            if a[k][k] == 0.0 {
                continue;
            }
            for i in k + 1..3 {
                a[i][k] /= a[k][k];
                for j in k + 1..3 {
                    a[i][j] -= a[i][k] * a[k][j];
                }
            }
        }
        Lu3 { factors: a, rows }
    }

    /// `x` with `A x = b`, or `None` where `U` has a zero on its diagonal.
    fn solve(&self, b: [f64; 3]) -> Option<[f64; 3]> {
        let f = &self.factors;
        if (0..3).any(|k| f[k][k] == 0.0) {
            return None;
        }
        let mut x = self.rows.map(|row| b[row]);
        for i in 1..3 {
            for j in 0..i {
                x[i] -= f[i][j] * x[j];
            }
        }
        for i in (0..3).rev() {
            for j in i + 1..3 {
                x[i] -= f[i][j] * x[j];
            }
            x[i] /= f[i][i];
        }
        Some(x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::segment_energy as energy;
    use nalgebra::{Matrix3, Vector3};

    #[test]
    fn disc_minimum_beats_every_boundary_point_and_the_projection() {
        let (arm, k) = (
            crate::test_support::hardware_arm(1),
            crate::test_support::FIG3,
        );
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
    fn closed_form_eigenbasis_reconstructs_the_matrix() {
        let mut rng = crate::test_support::Rng(7);
        let mut cases: Vec<Matrix2<f64>> = (0..2000)
            .map(|_| {
                let (p, c) = (rng.uniform(1e-3, 10.0), rng.uniform(1e-3, 10.0));
                let q = rng.uniform(-1.0, 1.0) * (p * c).sqrt();
                Matrix2::new(p, q, q, c)
            })
            .collect();
        // Diagonal, a multiple of the identity, nearly one, and a condition number of 1e12.
        cases.extend([
            Matrix2::new(3.0, 0.0, 0.0, 1.0),
            Matrix2::new(1.0, 0.0, 0.0, 3.0),
            Matrix2::new(2.0, 0.0, 0.0, 2.0),
            Matrix2::new(2.0, 1e-17, 1e-17, 2.0),
            Matrix2::new(1.0, 0.0, 0.0, 1e-12),
        ]);
        for a in cases {
            let (values, vectors) = symmetric_eigen_2x2(&a);
            let rebuilt = vectors * Matrix2::from_diagonal(&values) * vectors.transpose();
            assert!((rebuilt - a).norm() <= 1e-14 * a.norm(), "{a}");
            assert!((vectors.transpose() * vectors - Matrix2::identity()).norm() < 1e-15);
            // The small eigenvalue to relative precision (from det / lambda_1).
            let reference = a.symmetric_eigen().eigenvalues.min();
            assert!(
                (values.min() - reference).abs()
                    <= 1e-12 * reference.max(1e-300) + 1e-15 * a.norm()
            );
        }
    }

    #[test]
    fn the_disc_minimum_is_the_same_at_any_scale() {
        // Eq. 13 scales as K L^2: the multiplier as K L^2, the bending not at all (a plain |g|
        // overflowed past 1e154 and returned the projection instead).
        let k = [0.013, 0.37, 1.0, 0.002];
        let reference = scaled_disc_minimum(&k, 1.0, 1.0);
        for (length, stiffness) in [(1e25, 1e100), (1e26, 1e100), (1e130, 1e-60), (1e-30, 1e-90)] {
            let (s, mu) = scaled_disc_minimum(&k, length, stiffness);
            let scale = stiffness * length * length;
            assert!(
                (s - reference.0).norm() <= 1e-12,
                "{length:e}: {s} {}",
                reference.0
            );
            assert!(
                (mu / scale - reference.1).abs() <= 1e-10 * reference.1,
                "{length:e}"
            );
        }
    }

    /// The disc minimum of a four-spring segment at length `10 L` (rest `30 L`, spring and
    /// plate radii `10 L`), the ring `stiffness * k`.
    fn scaled_disc_minimum(k: &[f64], length: f64, stiffness: f64) -> (Vector2<f64>, f64) {
        let arm =
            crate::model::ArmGeometry::new(4, &[30.0 * length], &[10.0 * length], &[10.0 * length])
                .unwrap();
        let ring: Vec<f64> = k.iter().map(|&v| v * stiffness).collect();
        let sums = RingSums::new(&ring, arm.directions(0));
        let geometry = &arm.segments()[0];
        let d = 10.0 * length;
        let (s, mu) = disc_minimum(&sums, geometry, d, geometry.max_inclination_sine(d));
        assert!(mu > 0.0, "the free minimum lies outside this disc");
        (s, mu)
    }

    #[test]
    fn newton_starts_below_the_root_and_stops_at_its_rounding() {
        // The start is a lower bound of the multiplier (tight when g lies along an
        // eigenvector), and the iteration ends on the boundary to rounding however small mu is
        // against H (where a tolerance relative to mu alone is never met).
        let arm = crate::test_support::hardware_arm(1);
        let geometry = &arm.segments()[0];
        let mut rng = crate::test_support::Rng(17);
        for case in 0..300usize {
            let ratio = 10f64.powi((case % 10) as i32);
            let k: Vec<f64> = (0..6)
                .map(|v| rng.uniform(0.5, 2.0) * if v == case % 6 { ratio } else { 1.0 })
                .collect();
            let sums = RingSums::new(&k, arm.directions(0));
            let d = rng.uniform(8.0, 30.0);
            let free = sums.free_bending(geometry, d).norm();
            // Radii from just inside the free minimum (mu tiny) to far inside it.
            let radius = free * [0.999999, 0.99, 0.5, 0.01][case % 4];
            let (s, mu) = disc_minimum(&sums, geometry, d, radius);
            assert!((s.norm() / radius - 1.0).abs() <= 1e-14, "{case}");
            // The stationarity (H + mu I) s = -g holds to rounding.
            let (r, u) = (geometry.spring_radius, geometry.rest_length - d);
            let h = sums.a * (4.0 * r * r);
            let g = sums.b * (2.0 * r * u);
            let residual = (h * s + s * mu + g).norm();
            assert!(
                residual <= 1e-11 * (h.norm() * s.norm() + g.norm()),
                "{case}: {residual}"
            );
        }
    }

    #[test]
    fn the_3x3_lu_solves_as_nalgebra_does() {
        let mut rng = crate::test_support::Rng(5);
        for case in 0..200 {
            let mut a: [[f64; 3]; 3] = std::array::from_fn(|_| {
                std::array::from_fn(|_| rng.uniform(-1.0, 1.0) * 10f64.powi(case % 7 - 3))
            });
            if case % 5 == 0 {
                a[2][2] = 0.0; // the KKT system's shape
            }
            let b = [
                rng.uniform(-1.0, 1.0),
                rng.uniform(-1.0, 1.0),
                rng.uniform(-1.0, 1.0),
            ];
            let ours = Lu3::new(a).solve(b).unwrap();
            let m = Matrix3::from_fn(|r, c| a[r][c]);
            let theirs = m.lu().solve(&Vector3::from(b)).unwrap();
            let residual = m * Vector3::from(ours) - Vector3::from(b);
            assert!(
                residual.norm() <= 1e-12 * (m.norm() * theirs.norm() + 1.0),
                "{case}"
            );
            for (x, y) in ours.iter().zip(theirs.iter()) {
                assert!(
                    (x - y).abs() <= 1e-9 * theirs.norm(),
                    "{case}: {ours:?} {theirs}"
                );
            }
        }
        assert!(
            Lu3::new([[1.0, 2.0, 0.0], [2.0, 4.0, 0.0], [0.0, 0.0, 0.0]])
                .solve([1.0, 1.0, 1.0])
                .is_none()
        );
    }

    #[test]
    fn kkt_solve_keeps_its_digits_for_a_dominant_spring() {
        // A Schur complement through an explicit (H + mu I)^-1 lost
        // eps * cond(H) (cond 2.6e9 here), 40-70% of the reduced curvature; the pivoted 3x3
        // solve keeps a backward error of rounding. Reference: the same system in the basis
        // (n, t) of the boundary, n = s/|s|, where it is triangular.
        let arm = crate::test_support::hardware_arm(1);
        let mut k = crate::test_support::FIG3;
        k[0] = 1.6e10;
        let geometry = &arm.segments()[0];
        let sums = RingSums::new(&k, arm.directions(0));
        let d = 13.0;
        let (s, _) = disc_minimum(&sums, geometry, d, geometry.max_inclination_sine(d));
        let kkt = DiscKkt::new(&sums, geometry, d, s);
        let m = sums.a * (4.0 * 625.0) + Matrix2::identity() * kkt.mu;
        let (top, bottom) = (Vector2::new(0.3, -1.7), 0.05);
        let (ds, dmu) = kkt.solve(top, bottom);
        let n = s / s.norm();
        let t = Vector2::new(-n.y, n.x);
        let alpha = bottom / s.norm();
        let beta = (t.dot(&top) - alpha * t.dot(&(m * n))) / t.dot(&(m * t));
        let reference = n * alpha + t * beta;
        let reference_mu = (n.dot(&top) - n.dot(&(m * reference))) / s.norm();
        assert!(
            (ds - reference).norm() <= 1e-12 * reference.norm(),
            "{ds} {reference}"
        );
        assert!((dmu - reference_mu).abs() <= 1e-6 * reference_mu.abs().max(1.0));
    }
}
