//! What the paper's constraints hide ("stability report"): the model forbids the top
//! plate to twist about its own axis or to shear sideways, but springs alone do not. A
//! compressed ring pushes against both: for a straight ring of total stiffness `K`, Eq. 7 gives
//! `d2E/dphi2 = -K (l0 - d) R^2 / d`, negative whenever the tendon compresses it, so a real arm
//! needs a skin, a backbone or springs that resist torsion and shear. This is the energy's
//! gradient and Hessian in those directions at a pose, in closed form.
//!
//! Directions, in the segment frame: the twist `phi` turns the top plate about its own normal
//! (after the constrained rotation); the shear `u = (u_1, u_2)` (mm) moves it perpendicular to
//! the chord `p`, along `t_a`, the base axes `e_x`, `e_y` turned by the inclination about the
//! tilt axis (so `t_a` are perpendicular to `p`, and `e_x`, `e_y` for a straight segment).
//! Spring vectors with both, as in Eq. 2: `l_v = p + u + Rot Rz(phi) r_v - r_v`; the energy
//! `E = 1/2 sum_v k_v (l0 - |l_v|)^2` (Eq. 7, true norms).

use nalgebra::{Matrix3, Rotation3, Unit, Vector3};

use crate::error::{Error, Result};
use crate::model::SegmentGeometry;
use crate::paper::SegmentPose;

/// One segment's energy gradient and Hessian in `(phi, u_1, u_2)` at its pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentStability {
    /// `(dE/dphi` N mm, `dE/du_1`, `dE/du_2` N): the torque and shear force the structure
    /// must supply to hold the pose (0 by symmetry for many rings).
    pub gradient: Vector3<f64>,
    /// The Hessian: `[0][0]` N mm/rad, `[0][a]` N, `[a][b]` N/mm.
    pub hessian: Matrix3<f64>,
}

impl SegmentStability {
    /// The torsional stiffness the structure must add for the twist to be stable, N mm/rad
    /// (`max(0, -d2E/dphi2)`).
    pub fn torsion_required(&self) -> f64 {
        (-self.hessian[(0, 0)]).max(0.0)
    }

    /// The shear stiffness the structure must add, N/mm: `max(0, -lambda_min)` of the 2x2
    /// shear block.
    pub fn shear_required(&self) -> f64 {
        let block = self.hessian.fixed_view::<2, 2>(1, 1).into_owned();
        let least = block.symmetric_eigenvalues().min();
        (-least).max(0.0)
    }
}

/// The stability terms of one segment at `pose` with ring `stiffness` (N/mm).
///
/// ```
/// use stiffarm::exact::segment_stability;
/// use stiffarm::paper::SegmentPose;
/// use stiffarm::ArmGeometry;
///
/// let arm = ArmGeometry::new(6, &[31.0], &[25.0], &[63.0]).unwrap();
/// let stiffness = [1.0; 6];
/// // Straight and compressed from 31 to 21 mm: the twist's curvature is
/// // -K (l0 - d) R^2 / d with K = 6 N/mm, so a skin must supply that much torsion.
/// let pose = SegmentPose::straight(21.0);
/// let terms =
///     segment_stability(&arm.segments()[0], arm.directions(0), &stiffness, &pose, 0).unwrap();
/// let expected = 6.0 * 10.0 * 25.0 * 25.0 / 21.0;
/// assert!((terms.torsion_required() - expected).abs() < 1e-9 * expected);
/// assert!(terms.gradient.norm() < 1e-12); // an even ring needs no torque to stay
/// ```
pub fn segment_stability(
    geometry: &SegmentGeometry,
    directions: &[[f64; 2]],
    stiffness: &[f64],
    pose: &SegmentPose,
    segment: usize,
) -> Result<SegmentStability> {
    let rotation = pose.rotation();
    let sine = pose.s.norm();
    // The half rotation (by the inclination) takes z to the chord's direction.
    let half = if sine > 0.0 {
        let axis = Unit::new_normalize(Vector3::new(-pose.s.y, pose.s.x, 0.0));
        Rotation3::from_axis_angle(&axis, sine.min(1.0).asin()).into_inner()
    } else {
        Matrix3::identity()
    };
    let shear = [half.column(0).into_owned(), half.column(1).into_owned()];
    let tip = pose.tip();
    let radius = geometry.spring_radius;
    let mut gradient = Vector3::zeros();
    let mut hessian = Matrix3::zeros();
    for (v, (&k, &[cx, cy])) in stiffness.iter().zip(directions).enumerate() {
        let attachment = Vector3::new(radius * cx, radius * cy, 0.0);
        let spring = tip + rotation * attachment - attachment;
        let length = spring.norm();
        if length.is_nan() || length <= 0.0 {
            return Err(Error::NotDifferentiable {
                segment: segment + 1,
                reason: format!(
                    "has spring {} at zero length: no stability terms there",
                    v + 1
                ),
            });
        }
        let along = spring / length;
        // d l / d(phi, u_1, u_2), and the only second derivative, d2 l / dphi2 = -Rot r_v.
        let first = [
            rotation * Vector3::new(-radius * cy, radius * cx, 0.0),
            shear[0],
            shear[1],
        ];
        let twist_twist = -(rotation * attachment);
        let tension = k * (length - geometry.rest_length); // dE/d|l_v|
        for a in 0..3 {
            gradient[a] += tension * along.dot(&first[a]);
            for b in 0..3 {
                let (pa, pb) = (along.dot(&first[a]), along.dot(&first[b]));
                let mut second = (first[a].dot(&first[b]) - pa * pb) / length;
                if a == 0 && b == 0 {
                    second += along.dot(&twist_twist);
                }
                hessian[(a, b)] += k * pa * pb + tension * second;
            }
        }
    }
    Ok(SegmentStability { gradient, hessian })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::even_ring;
    use nalgebra::Vector2;

    /// The issue's closed form for a straight ring: `d2E/dphi2 = -K (l0 - d) R^2 / d`, and the
    /// shear stiffness `-K (l0 - d) / d` (each spring's tension over its length, sideways).
    #[test]
    fn a_straight_compressed_ring_is_unstable_in_twist_and_shear() {
        let geometry = SegmentGeometry::new(10.0, 8.0, 16.0);
        let stiffness = [0.5, 0.7, 0.4, 0.9, 0.6, 0.8];
        let pose = SegmentPose::straight(7.0);
        let terms = segment_stability(&geometry, &even_ring(6, 0.0), &stiffness, &pose, 0).unwrap();
        let total: f64 = stiffness.iter().sum();
        let expected = -total * 3.0 * 64.0 / 7.0;
        assert!((terms.hessian[(0, 0)] - expected).abs() < 1e-12 * expected.abs());
        assert!((terms.torsion_required() + expected).abs() < 1e-12 * expected.abs());
        assert!((terms.shear_required() - total * 3.0 / 7.0).abs() < 1e-12);
        // An uneven ring at rest length is stable (no tension, positive stiffness).
        let rest = SegmentPose::straight(10.0);
        let at_rest =
            segment_stability(&geometry, &even_ring(6, 0.0), &stiffness, &rest, 0).unwrap();
        assert_eq!(at_rest.torsion_required(), 0.0);
        let bent = SegmentPose {
            length: 7.0,
            s: Vector2::new(0.1, -0.05),
            at_limit: false,
        };
        let terms = segment_stability(&geometry, &even_ring(6, 0.0), &stiffness, &bent, 0).unwrap();
        assert!((terms.hessian - terms.hessian.transpose()).abs().max() < 1e-12);
    }
}
