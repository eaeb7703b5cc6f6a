//! Exact physics where the paper approximates (DESIGN.md "Physics"):
//!
//! - the bending that minimises the segment energy (Eq. 13) on the collision disc
//!   `|s| <= sigma(d) = min(d / (2 R_o), 1)` (Eq. 3), instead of the radial projection;
//! - the segment lengths that minimise the whole arm's energy under the tendon, instead of
//!   springs in series with `K_eq = sum k` (Eq. 17-18).
//!
//! The minimum on the collision disc at a fixed length is in `disc`.

use nalgebra::Vector2;

use crate::disc::{disc_minimum, DiscKkt};
use crate::geometry::SegmentGeometry;
use crate::ring::RingSums;
use crate::segment::SegmentPose;
use crate::tension::radius_slope;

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
        let k_eff = sums.effective_axial_stiffness();
        return (-k_eff * u, k_eff, pose);
    }
    let r = geometry.spring_radius;
    let sigma = s.norm();
    let slope = radius_slope(geometry, length);
    let first = -(sums.total * u + 2.0 * r * sums.b.dot(&s)) - mu * sigma * slope;
    let kkt = DiscKkt::new(sums, geometry, length, s);
    let (ds, dmu) = kkt.by_length(sums, geometry, length, s);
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
