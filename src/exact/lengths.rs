//! The segment lengths that minimise the whole arm's energy under the tendon, instead of
//! springs in series with `K_eq = sum k` (Eq. 17-18): each segment's energy minimised over its
//! bending at each length (on its collision disc, Eq. 3, where the plates bound it) is a convex
//! function of the length, and a monotone search on the tendon force balances them all. The
//! minimum on the collision disc at a fixed length is in `disc`.

use nalgebra::Vector2;

use super::disc::{disc_minimum, DiscKkt};
use super::law_segment::LawSegment;
use crate::model::SegmentGeometry;
use crate::paper::{RingSums, SegmentPose};

/// A segment whose energy, minimised over its bending at each length `d`, is `e(d)`: what the
/// whole-arm length balance needs of it. The linear law's closed form (`RingSums`) and any
/// stiffening law (`LawSegment`) implement it.
pub trait ReducedSegment {
    /// `(e'(d), e''(d), pose)`; `e` convex, so `e'` increases with `d`.
    fn reduced_slope(&self, length: f64, cone: bool) -> (f64, f64, SegmentPose);
    /// The rest length, mm.
    fn rest_length(&self) -> f64;
    /// A stiffness scale (N/mm) for the first guess of the lengths.
    fn stiffness_scale(&self) -> f64;
}

/// The linear law: the closed form of `disc` and Eq. 13.
pub struct LinearSegment<'a> {
    /// The ring's sums.
    pub sums: &'a RingSums,
    /// The geometry.
    pub geometry: &'a SegmentGeometry,
}

impl ReducedSegment for LinearSegment<'_> {
    fn reduced_slope(&self, length: f64, cone: bool) -> (f64, f64, SegmentPose) {
        reduced_energy_slope(self.sums, self.geometry, length, cone)
    }

    fn rest_length(&self) -> f64 {
        self.geometry.rest_length
    }

    fn stiffness_scale(&self) -> f64 {
        self.sums.total
    }
}

impl<T: ReducedSegment + ?Sized> ReducedSegment for &T {
    fn reduced_slope(&self, length: f64, cone: bool) -> (f64, f64, SegmentPose) {
        (**self).reduced_slope(length, cone)
    }

    fn rest_length(&self) -> f64 {
        (**self).rest_length()
    }

    fn stiffness_scale(&self) -> f64 {
        (**self).stiffness_scale()
    }
}

impl ReducedSegment for LawSegment<'_> {
    fn reduced_slope(&self, length: f64, cone: bool) -> (f64, f64, SegmentPose) {
        let radius = if cone {
            self.geometry.max_inclination_sine(length)
        } else {
            1.0
        };
        match self.minimum(length, radius) {
            Some(minimum) => (
                minimum.slope,
                minimum.curvature,
                SegmentPose {
                    length,
                    s: minimum.s,
                    at_limit: minimum.mu > 0.0,
                },
            ),
            // A ring whose Hessian is singular (it cannot be for f' > 0 on >= 3 spread
            // springs): report no curvature, which the searches treat by bisection.
            None => (f64::NAN, f64::NAN, SegmentPose::straight(length)),
        }
    }

    fn rest_length(&self) -> f64 {
        self.geometry.rest_length
    }

    fn stiffness_scale(&self) -> f64 {
        self.stiffness.iter().sum()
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
        let k_eff = sums.effective_axial_stiffness();
        return (-k_eff * u, k_eff, pose);
    }
    let r = geometry.spring_radius;
    let sigma = s.norm();
    let slope = geometry.max_inclination_slope(length);
    let first = -(sums.total * u + 2.0 * r * sums.b.dot(&s)) - mu * sigma * slope;
    let kkt = DiscKkt::new(sums, geometry, length, s);
    let (ds, dmu) = kkt.by_length(sums, geometry, length, s);
    let second = sums.total - 2.0 * r * sums.b.dot(&ds) - slope * (sigma * dmu + kkt.mu * slope);
    (first, second, pose)
}

/// The shortest length the searches evaluate a segment at (mm): nearly closed.
fn floor(rest_length: f64) -> f64 {
    1e-12 * rest_length
}

/// The length `d in [0, l0]` where `e'(d) = -F` (a segment pulled by force `F`), by Newton's
/// method kept inside a shrinking bracket; `0` when even a closed segment pushes back less.
/// `(slope_at_floor, curvature_floor)`: the segment's `e'` and `e''` at [`floor`].
fn length_under_force<S: ReducedSegment>(
    segment: &S,
    force: f64,
    cone: bool,
    guess: f64,
    (slope_at_floor, curvature_floor): (f64, f64),
) -> (f64, f64, SegmentPose) {
    let l0 = segment.rest_length();
    let floor = floor(l0);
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
    let mut last = segment.reduced_slope(d, cone);
    for _ in 0..200 {
        let (slope, curvature, _) = last;
        let residual = slope + force;
        if residual == 0.0 {
            // On the root (it happens: the last force's length can be it). Newton's zero step sits
            // on the bracket's end, which the test below would take for a bad step.
            break;
        }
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
            last = segment.reduced_slope(d, cone);
            break;
        }
        d = next;
        last = segment.reduced_slope(d, cone);
    }
    (d, last.1, last.2)
}

/// The whole arm's energy minimum under the tendon (`lengths='exact'`) by a monotone 1-D
/// search on the tendon force: each segment's length `d_i(F)` solves `e_i'(d) = -F`, and
/// `sum_i d_i(F)` decreases with `F`, so safeguarded Newton on `F` finds `sum d_i = l_t`.
/// Exact to rounding, with the collision discs (`cone`) and `d_i >= 0`. Writes the lengths and
/// bending; returns `F` (N). `start` is a first guess of `F` (the closed form's).
///
/// ```
/// use nalgebra::Vector2;
/// use stiffarm::exact::solve_by_force_search;
/// use stiffarm::paper::RingSums;
/// use stiffarm::ArmGeometry;
///
/// let arm = ArmGeometry::new(6, &[31.0; 2], &[25.0; 2], &[63.0; 2]).unwrap();
/// // Even rings stand straight: each segment is then an axial spring of K = sum k (Eq. 17)
/// // and the exact lengths are Eq. 18's, under F = (sum l0 - l_t) / sum 1/K.
/// let sums = [
///     RingSums::new(&[1.0; 6], arm.directions(0)),
///     RingSums::new(&[2.0; 6], arm.directions(1)),
/// ];
/// let (mut lengths, mut bending) = ([0.0; 2], [Vector2::zeros(); 2]);
/// let force =
///     solve_by_force_search(&sums, arm.segments(), true, 50.0, 1.0, &mut lengths, &mut bending);
/// let expected = (62.0 - 50.0) / (1.0 / 6.0 + 1.0 / 12.0);
/// assert!((force - expected).abs() < 1e-9 * expected);
/// assert!((lengths[0] - (31.0 - expected / 6.0)).abs() < 1e-9);
/// assert!((lengths[0] + lengths[1] - 50.0).abs() < 1e-12);
/// assert!(bending.iter().all(|s| s.norm() < 1e-12));
/// ```
pub fn solve_by_force_search(
    sums: &[RingSums],
    geometries: &[SegmentGeometry],
    cone: bool,
    tendon_length: f64,
    start: f64,
    lengths: &mut [f64],
    bending: &mut [Vector2<f64>],
) -> f64 {
    // Built on the fly: the closed form keeps no state, and this runs per configuration.
    let segment = |i: usize| LinearSegment {
        sums: &sums[i],
        geometry: &geometries[i],
    };
    solve_segments_by_force_search(
        sums.len(),
        segment,
        cone,
        tendon_length,
        start,
        lengths,
        bending,
    )
}

/// [`solve_by_force_search`] for any [`ReducedSegment`]s (a nonlinear spring law's included):
/// `segment(i)` for `i < count` (a reference, for segments that keep a warm start).
pub fn solve_segments_by_force_search<S: ReducedSegment>(
    count: usize,
    segment: impl Fn(usize) -> S,
    cone: bool,
    tendon_length: f64,
    start: f64,
    lengths: &mut [f64],
    bending: &mut [Vector2<f64>],
) -> f64 {
    let n = count;
    if (0..n).map(|i| segment(i).rest_length()).sum::<f64>() <= tendon_length {
        // A slack tendon: every spring at rest (f(0) = 0), the arm straight.
        for i in 0..n {
            lengths[i] = segment(i).rest_length();
            bending[i] = Vector2::zeros();
        }
        return 0.0;
    }
    // Each segment's slope and curvature nearly closed, once (a fifth of the search's work
    // when recomputed per force): beyond the largest push-back every length is 0, and it tells
    // each inner search when its segment closes. On the stack for arms of up to 16 segments,
    // so the per-configuration loop does not allocate for them.
    let mut on_stack = [(0.0, 0.0); 16];
    let mut on_heap = Vec::new();
    let floors: &mut [(f64, f64)] = if n <= on_stack.len() {
        &mut on_stack[..n]
    } else {
        on_heap.resize(n, (0.0, 0.0));
        &mut on_heap
    };
    for (i, slot) in floors.iter_mut().enumerate() {
        let segment = segment(i);
        let (slope, curvature, _) = segment.reduced_slope(floor(segment.rest_length()), cone);
        *slot = (slope, curvature);
    }
    let mut hi = floors.iter().map(|&(slope, _)| -slope).fold(0.0, f64::max);
    let mut lo = 0.0;
    let mut force = if start > lo && start < hi {
        start
    } else {
        0.5 * hi
    };
    for (i, d) in lengths.iter_mut().enumerate() {
        let segment = segment(i);
        let rest = segment.rest_length();
        *d = (rest - force / segment.stiffness_scale().max(f64::MIN_POSITIVE)).clamp(0.0, rest);
    }
    for _ in 0..200 {
        let mut total = 0.0;
        let mut rate = 0.0; // d(sum d_i)/dF = -sum 1/e_i''
        for i in 0..n {
            let (d, curvature, pose) =
                length_under_force(&segment(i), force, cone, lengths[i], floors[i]);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::SpringLaw;
    use crate::test_support::{even_ring, Rng};

    /// A segment that counts its evaluations.
    struct Counting<'a> {
        inner: LinearSegment<'a>,
        calls: std::cell::Cell<usize>,
    }

    impl ReducedSegment for Counting<'_> {
        fn reduced_slope(&self, length: f64, cone: bool) -> (f64, f64, SegmentPose) {
            self.calls.set(self.calls.get() + 1);
            self.inner.reduced_slope(length, cone)
        }
        fn rest_length(&self) -> f64 {
            self.inner.rest_length()
        }
        fn stiffness_scale(&self) -> f64 {
            self.inner.stiffness_scale()
        }
    }

    #[test]
    fn a_guess_on_the_root_is_taken_not_bisected_away() {
        // Found by profiling: Newton's zero step from a guess exactly on the root sat on the
        // bracket's end and was refused, and 45 bisections followed (most of the exact modes'
        // cost at the plate limit). Free segment: e'(d) = -K_eff (l0 - d), so F = K_eff 11 has
        // its root exactly at d = 20 mm.
        let arm = crate::test_support::hardware_arm(1);
        let sums = RingSums::new(&crate::test_support::FIG3, arm.directions(0));
        let geometry = arm.segments()[0];
        let segment = Counting {
            inner: LinearSegment {
                sums: &sums,
                geometry: &geometry,
            },
            calls: std::cell::Cell::new(0),
        };
        let force = sums.effective_axial_stiffness() * 11.0;
        let floor = segment.reduced_slope(super::floor(31.0), false);
        segment.calls.set(0);
        let (d, _, _) = length_under_force(&segment, force, false, 20.0, (floor.0, floor.1));
        assert_eq!(d, 20.0);
        assert!(
            segment.calls.get() <= 2,
            "{} evaluations",
            segment.calls.get()
        );
    }

    #[test]
    fn an_arm_of_more_segments_than_the_stack_holds_is_searched_alike() {
        // 20 equal segments (beyond the 16 kept on the stack): by symmetry each takes a
        // twentieth of the tendon, bent to the plate limit like the others.
        let geometry = SegmentGeometry::new(31.0, 25.0, 63.0);
        let sums = RingSums::new(&crate::test_support::FIG3, &even_ring(6, 0.0));
        let (sums, geometries) = (vec![sums; 20], vec![geometry; 20]);
        let (mut lengths, mut bending) = (vec![0.0; 20], vec![Vector2::zeros(); 20]);
        let tendon = 20.0 * 12.0;
        let force = solve_by_force_search(
            &sums,
            &geometries,
            true,
            tendon,
            0.0,
            &mut lengths,
            &mut bending,
        );
        assert!(force > 0.0);
        for (d, s) in lengths.iter().zip(&bending) {
            assert!((d - 12.0).abs() < 1e-9, "{d}");
            assert!((s - bending[0]).norm() < 1e-12);
        }
    }

    /// Random three-segment arms: geometries, rings and a tendon shorter than the rest.
    fn random_arm(rng: &mut Rng) -> (Vec<SegmentGeometry>, Vec<Vec<f64>>, f64) {
        let geometries: Vec<SegmentGeometry> = (0..3)
            .map(|_| {
                let radius = rng.uniform(5.0, 15.0);
                SegmentGeometry::new(
                    rng.uniform(15.0, 30.0),
                    radius,
                    radius * rng.uniform(1.2, 3.0),
                )
            })
            .collect();
        let rings = (0..3)
            .map(|_| (0..6).map(|_| rng.uniform(0.1, 2.0)).collect())
            .collect();
        let rest: f64 = geometries.iter().map(|g| g.rest_length).sum();
        (geometries, rings, rest * rng.uniform(0.5, 0.95))
    }

    /// With the linear law, the law-generic search is the closed form's: the same lengths,
    /// bending and tendon force.
    #[test]
    fn the_law_search_with_the_linear_law_is_the_closed_forms() {
        let mut rng = Rng(31);
        let directions = even_ring(6, 0.0);
        for _ in 0..40 {
            let (geometries, rings, tendon) = random_arm(&mut rng);
            let sums: Vec<RingSums> = rings
                .iter()
                .map(|k| RingSums::new(k, &directions))
                .collect();
            let (mut lengths, mut bending) = (vec![0.0; 3], vec![Vector2::zeros(); 3]);
            let force = solve_by_force_search(
                &sums,
                &geometries,
                true,
                tendon,
                0.0,
                &mut lengths,
                &mut bending,
            );
            let law = SpringLaw::Linear;
            let segments: Vec<LawSegment<'_>> = (0..3)
                .map(|i| LawSegment::new(&geometries[i], &directions, &rings[i], &law))
                .collect();
            let (mut law_lengths, mut law_bending) = (vec![0.0; 3], vec![Vector2::zeros(); 3]);
            let law_force = solve_segments_by_force_search(
                3,
                |i| &segments[i],
                true,
                tendon,
                0.0,
                &mut law_lengths,
                &mut law_bending,
            );
            assert!((law_force - force).abs() <= 1e-9 * force.abs().max(1.0));
            for i in 0..3 {
                assert!((law_lengths[i] - lengths[i]).abs() < 1e-9);
                assert!((law_bending[i] - bending[i]).norm() < 1e-9);
            }
        }
    }

    /// A stiffening law: every open segment balances the same tendon force,
    /// `e_i'(d_i) = -F`, and the lengths fill the tendon.
    #[test]
    fn a_nonlinear_law_balances_every_segment_against_the_tendon() {
        let mut rng = Rng(32);
        let directions = even_ring(6, 0.0);
        let law = SpringLaw::polynomial(&[0.03, 0.002]).unwrap();
        for _ in 0..40 {
            let (geometries, rings, tendon) = random_arm(&mut rng);
            let segments: Vec<LawSegment<'_>> = (0..3)
                .map(|i| LawSegment::new(&geometries[i], &directions, &rings[i], &law))
                .collect();
            let (mut lengths, mut bending) = (vec![0.0; 3], vec![Vector2::zeros(); 3]);
            let force = solve_segments_by_force_search(
                3,
                |i| &segments[i],
                true,
                tendon,
                0.0,
                &mut lengths,
                &mut bending,
            );
            assert!(force > 0.0);
            assert!((lengths.iter().sum::<f64>() - tendon).abs() < 1e-12 * tendon);
            for i in 0..3 {
                if lengths[i] > 0.0 {
                    let (slope, _, pose) = segments[i].reduced_slope(lengths[i], true);
                    assert!((slope + force).abs() < 1e-9 * force, "{slope} vs {force}");
                    assert!((pose.s - bending[i]).norm() < 1e-12);
                }
            }
        }
    }
}
