//! One segment's equilibrium at a fixed length in each collision model: the paper's
//! closed-form bending (Eq. 14) moved radially onto the plate-collision limit (Eq. 3,
//! Sec. III-A), the exact energy minimum on the collision disc, or no limit.

use nalgebra::Vector2;

use crate::error::{Error, Result};
use crate::exact::disc_minimum;
use crate::model::{Collisions, SegmentGeometry};
use crate::paper::{Real, RingSums, SegmentPose};

/// The equilibrium of one segment at length `d` (mm): Eq. 14 in the variable `s = xi / d`,
/// `s* = -(l0 - d)/(2R) A^-1 b`, then the collision limit as `workspace` says.
/// `segment` is 0-based and only used in error messages.
#[inline]
pub fn solve_segment(
    sums: &RingSums,
    geometry: &SegmentGeometry,
    length: f64,
    workspace: Collisions,
    segment: usize,
) -> Result<SegmentPose> {
    let s = sums.free_bending(geometry, length);
    // hypot, not norm(): |s| squared overflows for tiny spring radii long before |s| does.
    let sine = crate::model::length_2d(s.x, s.y);
    match workspace {
        Collisions::Project => {
            let limit = geometry.max_inclination_sine(length);
            // A branch (the lanes select): the division is computed, and waited for, only on
            // the limit.
            if beyond_limit(sine, limit) {
                let [sx, sy] = onto_limit([s.x, s.y], sine, limit);
                Ok(SegmentPose {
                    length,
                    s: Vector2::new(sx, sy),
                    at_limit: true,
                })
            } else {
                Ok(SegmentPose {
                    length,
                    s,
                    at_limit: false,
                })
            }
        }
        Collisions::None => {
            if sine < 1.0 {
                Ok(SegmentPose {
                    length,
                    s,
                    at_limit: false,
                })
            } else {
                Err(Error::NoPose {
                    segment: segment + 1,
                    inclination_sine: sine,
                })
            }
        }
        Collisions::Exact => {
            let (s, multiplier) = disc_minimum(
                sums,
                geometry,
                length,
                geometry.max_inclination_sine(length),
            );
            Ok(SegmentPose {
                length,
                s,
                at_limit: multiplier > 0.0,
            })
        }
    }
}

/// Whether the free bending, of sine `|s| = sine`, lies beyond the plate limit (Eq. 3, the
/// sine `limit`), where the paper's radial projection (Sec. III-A) moves it.
#[inline(always)]
pub(crate) fn beyond_limit<T: Real>(sine: T, limit: T) -> T::Mask {
    sine.gt(limit)
}

/// The paper's radial projection (Sec. III-A): the bending `s` of sine `|s| = sine` scaled
/// onto the plate limit (Eq. 3, the sine `limit`), keeping its azimuth.
#[inline(always)]
pub(crate) fn onto_limit<T: Real>(s: [T; 2], sine: T, limit: T) -> [T; 2] {
    let shrink = limit / sine;
    [s[0] * shrink, s[1] * shrink]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ArmGeometry;
    use crate::paper::equilibrium_matrices;

    fn fig3() -> (ArmGeometry, [f64; 6]) {
        (
            crate::test_support::hardware_arm(1),
            crate::test_support::FIG3,
        )
    }

    /// Eq. 13 by its definition, for a numerical derivative.
    fn energy_at(
        geometry: &SegmentGeometry,
        k: &[f64],
        dirs: &[[f64; 2]],
        d: f64,
        xi: Vector2<f64>,
    ) -> f64 {
        SegmentPose {
            length: d,
            s: xi / d,
            at_limit: false,
        }
        .energy(geometry, k, dirs)
    }

    #[test]
    fn closed_form_zeroes_the_energy_gradient_eq14() {
        let (arm, k) = fig3();
        let geometry = arm.segments()[0];
        let sums = RingSums::new(&k, arm.directions(0));
        let d = 20.0;
        let pose = solve_segment(&sums, &geometry, d, Collisions::None, 0).unwrap();
        let xi = pose.xi();
        let h = 1e-5;
        for axis in 0..2 {
            let mut step = Vector2::zeros();
            step[axis] = h;
            let grad = (energy_at(&geometry, &k, arm.directions(0), d, xi + step)
                - energy_at(&geometry, &k, arm.directions(0), d, xi - step))
                / (2.0 * h);
            assert!(grad.abs() < 1e-7, "dE/dxi_{axis} = {grad}");
        }
        // Eq. 14 literally: A xi + B = 0.
        let (a, b) = equilibrium_matrices(&sums, &geometry, d);
        assert!((a * xi + b).norm() < 1e-12);
    }

    #[test]
    fn bends_towards_the_soft_springs() {
        let (arm, k) = fig3();
        let sums = RingSums::new(&k, arm.directions(0));
        let pose = solve_segment(&sums, &arm.segments()[0], 25.0, Collisions::None, 0).unwrap();
        // Spring 1 on +x (the conventions page): the softest springs (v = 3..6) sit at 120-300 degrees and
        // the paper says the ring bends towards -x; the azimuth is ~190 degrees.
        let azimuth = pose
            .xi()
            .y
            .atan2(pose.xi().x)
            .to_degrees()
            .rem_euclid(360.0);
        assert!(
            pose.xi().x < 0.0 && (185.0..195.0).contains(&azimuth),
            "{azimuth}"
        );
    }

    #[test]
    fn projection_keeps_azimuth_and_lands_on_eq3_boundary() {
        let (arm, k) = fig3();
        let geometry = arm.segments()[0];
        let sums = RingSums::new(&k, arm.directions(0));
        let free = solve_segment(&sums, &geometry, 11.0, Collisions::None, 0).unwrap();
        let projected = solve_segment(&sums, &geometry, 11.0, Collisions::Project, 0).unwrap();
        assert!(projected.at_limit);
        assert!((projected.s.norm() - 11.0 / 126.0).abs() < 1e-15);
        assert!((free.s.normalize() - projected.s.normalize()).norm() < 1e-14);
        // Eq. 3 in its own form, at equality.
        let p = projected.tip();
        assert!(((p.z / 11.0).acos() - (11.0f64 / 126.0).asin()).abs() < 1e-12);
    }

    #[test]
    fn no_pose_without_plates_is_an_error() {
        let arm = ArmGeometry::new(3, &[10.0], &[1.0], &[1.0]).unwrap();
        let sums = RingSums::new(&[1.0, 1.0, 1e-3], arm.directions(0));
        let err = solve_segment(&sums, &arm.segments()[0], 5.0, Collisions::None, 0).unwrap_err();
        assert!(matches!(err, Error::NoPose { segment: 1, .. }));
    }
}
