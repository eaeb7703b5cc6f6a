//! One ring's stiffness sums (Eq. 15-17) and what follows from them alone: the free bending of
//! Eq. 14, the relaxed axial stiffness, and the conditioning the solves need.

use nalgebra::{Matrix2, Vector2};

use super::real::Real;
use crate::error::{Error, Result};
use crate::model::SegmentGeometry;

/// Rings whose stiffest spring is more than this many times the softest are solved in the
/// stiffest spring's frame (see [`RingSums::new`]); below it the direct forms lose at most
/// about `1e4 * eps` relative, and cost one pass less.
pub(crate) const PIVOT_RATIO: f64 = 1e4;

/// Stiffness sums of one ring that every quantity of the segment is built from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RingSums {
    /// `A = sum_v k_v e_v e_v^T` (Eq. 15), N/mm.
    pub a: Matrix2<f64>,
    /// `b = sum_v k_v e_v`; the paper's `B` (Eq. 16) is `c b` with `c = d (l0 - d) / (2R)`. N/mm.
    pub b: Vector2<f64>,
    /// `K_eq = sum_v k_v` (Eq. 17), N/mm.
    pub total: f64,
    /// `A^-1 b`, dimensionless.
    bending: Vector2<f64>,
    /// `K_eff = K - b^T A^-1 b`, N/mm.
    relaxed: f64,
}

impl RingSums {
    /// Sums of one ring's stiffness (N/mm) over its spring directions.
    ///
    /// `A^-1 b` and `K_eff` are formed in the frame of the stiffest spring, where its share
    /// cancels analytically: with `K_eq - b^T A^-1 b` written directly, a ring with one spring
    /// 1e9 times stiffer than the rest loses every digit of `K_eff` (the two terms of size
    /// `k_max` cancel). `K_eff = sum_v k_v (1 - e_v . A^-1 b)^2` is a sum of non-negative terms,
    /// and the stiffest spring's `1 - e_p . A^-1 b` is computed without the cancellation.
    // The sums and the direct forms are the generic `RingMoments`, which the four-lane forward
    // shares; the pivoted solve is this path's alone (the lanes leave such rings to it).
    #[inline]
    pub fn new(stiffness: &[f64], directions: &[[f64; 2]]) -> Self {
        let mut moments = RingMoments::zero();
        let (mut pivot, mut stiffest) = (0, f64::NEG_INFINITY);
        for (v, (&k, &direction)) in stiffness.iter().zip(directions).enumerate() {
            moments.add(k, direction);
            if k > stiffest {
                (pivot, stiffest) = (v, k);
            }
        }
        let softest = stiffness.iter().copied().fold(f64::INFINITY, f64::min);
        let (bending, relaxed) = if stiffness.is_empty() {
            (Vector2::zeros(), 0.0)
        } else if direct_forms_hold(stiffest, softest) {
            let ([gx, gy], relaxed) = moments.direct_solve();
            (Vector2::new(gx, gy), relaxed)
        } else {
            pivot_frame_solve(stiffness, directions, pivot)
        };
        let RingMoments {
            axx,
            axy,
            ayy,
            bx,
            by,
            total,
        } = moments;
        RingSums {
            a: Matrix2::new(axx, axy, axy, ayy),
            b: Vector2::new(bx, by),
            total,
            bending,
            relaxed,
        }
    }

    /// `A`, `b` and `K_eq` as the generic sums hold them.
    fn moments(&self) -> RingMoments<f64> {
        RingMoments {
            axx: self.a[(0, 0)],
            axy: self.a[(0, 1)],
            ayy: self.a[(1, 1)],
            bx: self.b.x,
            by: self.b.y,
            total: self.total,
        }
    }

    /// `A^-1 b`. `A` is positive definite for positive stiffness on a ring that is not on one
    /// line through the centre (the geometry checks that, [`check_conditioning`] the stiffness).
    #[inline]
    pub fn a_inverse_b(&self) -> Vector2<f64> {
        self.bending
    }

    /// The paper's free equilibrium (Eq. 14) in `s = xi / d` at length `d` (mm):
    /// `s* = -(l0 - d)/(2R) A^-1 b` (Eq. 14 divided by `d`, since `B / d = (l0 - d)/(2R) b`).
    #[inline]
    pub fn free_bending(&self, geometry: &SegmentGeometry, length: f64) -> Vector2<f64> {
        let g = self.a_inverse_b();
        let [sx, sy] = free_bending([g.x, g.y], geometry, length);
        Vector2::new(sx, sy)
    }

    /// The axial stiffness of a segment whose bending relaxes freely, `K_eff = K - b^T A^-1 b`
    /// (the Schur complement: minimising Eq. 13 over `s` leaves `1/2 K_eff (l0 - d)^2`), N/mm.
    /// Positive for positive stiffness on `>= 3` springs. Equal to `K_eq` for `b = 0`.
    pub fn effective_axial_stiffness(&self) -> f64 {
        self.relaxed
    }
}

/// A ring's sums (Eq. 15-17) as they accumulate spring by spring -- `A = sum_v k_v e_v e_v^T`,
/// `b = sum_v k_v e_v`, `K_eq = sum_v k_v` -- and the direct forms that follow from them, for
/// one configuration (`f64`) or several side by side (the four-lane forward).
#[derive(Debug, Clone, Copy)]
pub(crate) struct RingMoments<T> {
    pub axx: T,
    pub axy: T,
    pub ayy: T,
    pub bx: T,
    pub by: T,
    pub total: T,
}

impl<T: Real> RingMoments<T> {
    /// The sums of no spring.
    #[inline(always)]
    pub(crate) fn zero() -> Self {
        let zero = T::splat(0.0);
        RingMoments {
            axx: zero,
            axy: zero,
            ayy: zero,
            bx: zero,
            by: zero,
            total: zero,
        }
    }

    /// One more spring, of stiffness `k` (N/mm) at direction `e = (c, s)`.
    #[inline(always)]
    pub(crate) fn add(&mut self, k: T, [c, s]: [f64; 2]) {
        self.axx = self.axx + k * c * c;
        self.axy = self.axy + k * c * s;
        self.ayy = self.ayy + k * s * s;
        self.bx = self.bx + k * c;
        self.by = self.by + k * s;
        self.total = self.total + k;
    }

    /// `det A`.
    #[inline(always)]
    fn determinant(&self) -> T {
        self.axx * self.ayy - self.axy * self.axy
    }

    /// `(A^-1 b, K_eff = K_eq - b^T A^-1 b)` written directly (Cramer's rule): for a ring
    /// without a dominant spring ([`direct_forms_hold`]) they lose at most ~1e-12 relative.
    #[inline(always)]
    pub(crate) fn direct_solve(&self) -> ([T; 2], T) {
        let det = self.determinant();
        let g = [
            (self.ayy * self.bx - self.axy * self.by) / det,
            (self.axx * self.by - self.axy * self.bx) / det,
        ];
        (g, self.total - (self.bx * g[0] + self.by * g[1]))
    }

    /// `A`'s condition number, from its eigenvalues (2x2, symmetric); infinite unless both
    /// are positive.
    #[inline(always)]
    fn condition(&self) -> T {
        let (trace, det) = (self.axx + self.ayy, self.determinant());
        let gap = (trace * trace - det * 4.0).max(T::splat(0.0)).sqrt();
        let (high, low) = ((trace + gap) * 0.5, (trace - gap) * 0.5);
        T::select(low.gt(T::splat(0.0)), high / low, T::splat(f64::INFINITY))
    }

    /// Whether `A` is conditioned well enough to solve with ([`MAX_CONDITION`]).
    #[inline(always)]
    pub(crate) fn well_conditioned(&self) -> T::Mask {
        self.condition().le(T::splat(MAX_CONDITION))
    }
}

/// Whether a ring whose stiffest and softest springs are these (N/mm) takes the direct forms
/// ([`RingMoments::direct_solve`]) rather than the pivoted solve ([`PIVOT_RATIO`]).
#[inline(always)]
pub(crate) fn direct_forms_hold<T: Real>(stiffest: T, softest: T) -> T::Mask {
    stiffest.le(softest * PIVOT_RATIO)
}

/// The paper's free equilibrium (Eq. 14) in `s = xi / d` at length `d` (mm) from the ring's
/// `A^-1 b`: `s* = -(l0 - d)/(2R) A^-1 b`.
#[inline(always)]
pub(crate) fn free_bending<T: Real>(
    [gx, gy]: [T; 2],
    geometry: &SegmentGeometry,
    length: T,
) -> [T; 2] {
    let scale = -(T::splat(geometry.rest_length) - length) / (2.0 * geometry.spring_radius);
    [gx * scale, gy * scale]
}

/// `(A^-1 b, K_eff)` in the frame whose x axis is spring `pivot`: there the pivot adds `k_p` to
/// `A'_xx` and `b'_x` only, `det A' = k_p e_r + det A_r` (the rest's sums `A_r = [[a_r, c_r],
/// [c_r, e_r]]`, `b_r`), and `1 - g'_x = (det A_r - e_r b_rx + c_r b_ry) / det A'` carries no
/// term of size `k_p`.
fn pivot_frame_solve(
    stiffness: &[f64],
    directions: &[[f64; 2]],
    pivot: usize,
) -> (Vector2<f64>, f64) {
    let (kp, [cp, sp]) = (stiffness[pivot], directions[pivot]);
    // Directions turned by -theta_p: e' = (c cp + s sp, s cp - c sp).
    let turned = |[c, s]: [f64; 2]| (c * cp + s * sp, s * cp - c * sp);
    let (mut a_r, mut c_r, mut e_r, mut bx_r, mut by_r) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (v, (&k, &direction)) in stiffness.iter().zip(directions).enumerate() {
        if v != pivot {
            let (c, s) = turned(direction);
            a_r += k * c * c;
            c_r += k * c * s;
            e_r += k * s * s;
            bx_r += k * c;
            by_r += k * s;
        }
    }
    let det_rest = a_r * e_r - c_r * c_r;
    let det = kp * e_r + det_rest;
    let (bx, by) = (kp + bx_r, by_r);
    let pivot_slack = (det_rest - e_r * bx_r + c_r * by_r) / det; // 1 - g'_x
    let g = (1.0 - pivot_slack, ((kp + a_r) * by - c_r * bx) / det);
    let mut relaxed = kp * pivot_slack * pivot_slack;
    for (v, (&k, &direction)) in stiffness.iter().zip(directions).enumerate() {
        if v != pivot {
            let (c, s) = turned(direction);
            let slack = 1.0 - (c * g.0 + s * g.1);
            relaxed += k * slack * slack;
        }
    }
    // Back to the segment's frame.
    let bending = Vector2::new(g.0 * cp - g.1 * sp, g.0 * sp + g.1 * cp);
    (bending, relaxed)
}

/// The largest condition number of `A` (Eq. 15) the library solves with. `A` is singular only
/// when the springs carrying the stiffness all lie on one diameter; close to that, `A^-1 b`
/// loses every digit.
pub const MAX_CONDITION: f64 = 1e13;

/// `A`'s condition number (2x2, symmetric positive definite) must stay below [`MAX_CONDITION`].
#[inline]
pub fn check_conditioning(sums: &RingSums, segment: usize) -> Result<()> {
    let moments = sums.moments();
    if moments.well_conditioned() {
        Ok(())
    } else {
        Err(Error::invalid(
            "stiffness",
            format!("segment {}", segment + 1),
            moments.condition(),
            "a ring whose matrix A = sum k e e^T (Eq. 15) has condition number <= 1e13 (the \
             springs on one diameter carry nearly all of this ring's stiffness; the value \
             shown is the condition number)",
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::exact::disc_minimum;
    use crate::model::ArmGeometry;
    use crate::test_support::segment_energy as energy;

    #[test]
    fn effective_stiffness_is_the_schur_complement() {
        let arm = ArmGeometry::new(6, &[31.0], &[25.0], &[63.0]).unwrap();
        let k = [1.62, 1.60, 1.60, 0.58, 0.52, 0.52];
        let sums = RingSums::new(&k, arm.directions(0));
        let k_eff = sums.effective_axial_stiffness();
        assert!(k_eff > 0.0 && k_eff < sums.total);
        // Minimised over s, Eq. 13 is 1/2 K_eff (l0 - d)^2.
        let geometry = &arm.segments()[0];
        let (s, _) = disc_minimum(&sums, geometry, 20.0, f64::INFINITY);
        let e = energy(geometry, &k, arm.directions(0), 20.0, s);
        assert!((e - 0.5 * k_eff * 121.0).abs() < 1e-9 * e);
        let uniform = RingSums::new(&[1.0; 6], arm.directions(0));
        assert!((uniform.effective_axial_stiffness() - 6.0).abs() < 1e-12);
    }
}
