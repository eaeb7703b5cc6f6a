//! The closed-form forward (linear springs, no load) four configurations at a time, on the
//! processor's vector units: Eq. 15-17 ring sums, Eq. 18 springs in series, Eq. 14 bending --
//! with the radial projection onto the collision limit (Eq. 3) in the paper model, free where
//! no limit binds in the exact modes -- Eq. 13 energy, the tendon force, and the frames composed
//! base first (Eq. 5).
//!
//! The arithmetic is not written here: it is the general path's own
//! ([`crate::kinematics::forward`] and the closed form of [`crate::paper`]), written once over
//! [`Real`] and instantiated here for the lanes ([`F64x4`]) as there for `f64`, so every lane is
//! bit for bit that path's pose by construction (the tests compare bits). What is the lanes' own
//! is the control flow -- the general path's branches are selects here, both sides computed --
//! and the checks that send a lane back. A lane the lanes do not cover -- invalid input, a ring
//! with a dominant spring (the general path's pivoted solve), a bending too small to square, in
//! the exact modes a collision cone that binds or a tendon too short for the closed form, any
//! failed check -- is flagged and left to the general path, which computes it from scratch (the
//! force search, where it is needed) and reports its error.

use super::lanes::{each_lane, F64x4, Mask4, LANES};
use crate::kinematics::{beyond_limit, misses_the_tendon, onto_limit};
use crate::model::validate::STIFFNESS_RANGE;
use crate::model::{ArmGeometry, Collisions, LengthModel, Model, SMALLEST_SQUARE};
use crate::paper::{
    axial_admissible, bending_shortening, direct_forms_hold, free_bending, free_pull,
    series_compliance, series_force, series_length, squared, tendon_admissible, tension_share,
    CompressionSums, EnergySum, Placement, Real, RingMoments,
};

/// The most segments the lanes take (their state sits on the stack); longer arms take the
/// general path.
pub(crate) const LANE_SEGMENTS: usize = 8;

/// The most springs per ring the lanes take.
pub(crate) const LANE_SPRINGS: usize = 16;

/// Four configurations' poses: what a `Pose` reports, per lane (the spring lengths and forces
/// follow from `length` and `bending`).
pub(crate) struct LanePoses {
    pub length: [F64x4; LANE_SEGMENTS],
    pub bending: [[F64x4; 2]; LANE_SEGMENTS],
    pub at_limit: [Mask4; LANE_SEGMENTS],
    /// Each top plate's origin and orientation in the base frame.
    pub origin: [[F64x4; 3]; LANE_SEGMENTS],
    pub orientation: [[F64x4; 4]; LANE_SEGMENTS],
    pub tendon_force: F64x4,
    pub energy: F64x4,
    /// Spring lengths (Eq. 35, mm) and forces (compression positive, N) per segment.
    pub spring_lengths: [[F64x4; LANE_SPRINGS]; LANE_SEGMENTS],
    pub spring_forces: [[F64x4; LANE_SPRINGS]; LANE_SEGMENTS],
    /// The lanes' stiffness, gathered once per call.
    stiffness: [[F64x4; LANE_SPRINGS]; LANE_SEGMENTS],
}

/// The closed form the lanes compute.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ClosedForm {
    /// `lengths='paper'`, `workspace='project'`: Eq. 18 with `K_eq`, the radial projection.
    Paper,
    /// `lengths='exact'`, `workspace='exact'` where no collision cone binds: Eq. 18 with
    /// `K_eff`, the free bending, the series force as the tendon force.
    ExactFree,
}

impl ClosedForm {
    /// The lanes' closed form for these options and this arm, if they cover them.
    pub(crate) fn of(arm: &ArmGeometry, options: Model) -> Option<Self> {
        let fits = arm.is_linear() && arm.n_segments() <= LANE_SEGMENTS;
        if !(fits && arm.n_springs() <= LANE_SPRINGS) {
            return None;
        }
        match (options.lengths(), options.collisions()) {
            (LengthModel::Paper, Collisions::Project) => Some(ClosedForm::Paper),
            (LengthModel::Exact, Collisions::Exact) => Some(ClosedForm::ExactFree),
            _ => None,
        }
    }
}

/// The closed-form forward of four configurations (`stiffness`: each lane's
/// `n_segments * n_springs` values, N/mm; `tendon_length`, mm) into `poses`. Returns the lanes
/// left to the general path (their values in `poses` are meaningless).
#[inline(always)]
pub(crate) fn forward_lanes(
    arm: &ArmGeometry,
    model: ClosedForm,
    stiffness: [&[f64]; LANES],
    tendon_length: F64x4,
    poses: &mut LanePoses,
) -> Mask4 {
    let exact = model == ClosedForm::ExactFree;
    let (n_segments, n_springs) = (arm.n_segments(), arm.n_springs());
    let splat = F64x4::splat;
    let mut general = !tendon_admissible(tendon_length);

    // Eq. 15-17 per ring, as `RingSums::new` forms them without a dominant spring.
    let mut relaxed = [splat(0.0); LANE_SEGMENTS];
    let mut axial = [splat(0.0); LANE_SEGMENTS];
    let mut a_inverse_b = [[splat(0.0); 2]; LANE_SEGMENTS];
    for i in 0..n_segments {
        let mut ring = RingMoments::zero();
        let (mut stiffest, mut softest) = (splat(f64::NEG_INFINITY), splat(f64::INFINITY));
        // Each lane's ring.
        let rings = each_lane(|lane| &stiffness[lane][i * n_springs..][..n_springs]);
        for (v, &direction) in arm.directions(i).iter().enumerate() {
            let k = F64x4::from_fn(|lane| rings[lane][v]);
            poses.stiffness[i][v] = k;
            // `validate_stiffness`.
            general = general
                | !(k.is_finite()
                    & k.ge(splat(STIFFNESS_RANGE.0))
                    & k.le(splat(STIFFNESS_RANGE.1)));
            ring.add(k, direction);
            stiffest = stiffest.max(k);
            softest = softest.min(k);
        }
        // A dominant spring takes the pivoted solve; `check_conditioning`.
        general = general | !direct_forms_hold(stiffest, softest) | !ring.well_conditioned();
        (a_inverse_b[i], relaxed[i]) = ring.direct_solve();
        // The paper's axial stiffness is K_eq, the exact modes' K_eff.
        axial[i] = if exact { relaxed[i] } else { ring.total };
        general = general | !axial_admissible(axial[i]);
    }

    // Eq. 18, as `springs_in_series`.
    let segments = arm.segments();
    let rest_total: f64 = segments.iter().map(|s| s.rest_length).sum();
    let compliance = series_compliance(axial[..n_segments].iter().copied());
    let force = series_force(rest_total, compliance, tendon_length);
    let taut = force.gt(splat(0.0));
    for (i, geometry) in segments.iter().enumerate() {
        poses.length[i] = series_length(geometry.rest_length, force, axial[i]);
        // A length at zero: the paper model's error, the exact modes' force search.
        general = general | !poses.length[i].gt(splat(0.0));
    }

    // Each segment's pose (`kinematics::solve_segment`), energy, pull and frame, as `forward`.
    let mut energy = splat(0.0);
    let mut tension = splat(0.0);
    // The last top plate's rotation in the base frame, composed base first (its origin and
    // orientation are in `poses`).
    let mut rotation = [[splat(0.0); 3]; 3];
    for (i, geometry) in segments.iter().enumerate() {
        let length = poses.length[i];
        let free = free_bending(a_inverse_b[i], geometry, length);
        // `length_2d`: the square root of the squares where they are representable, zero for
        // a zero bending; anything else is the general path's `hypot`.
        let squares = squared(free);
        let representable = squares.is_finite() & squares.ge(splat(SMALLEST_SQUARE));
        let straight = free[0].eq(splat(0.0)) & free[1].eq(splat(0.0));
        general = general | !(representable | straight);
        let sine = representable.select(squares.sqrt(), splat(0.0));
        // Eq. 3, the geometry's own formula on each lane.
        let limit = length.each(|d| geometry.max_inclination_sine(d));
        let (s, at_limit) = if exact {
            // `exact_lengths`: a cone that binds is the force search's.
            general = general | !sine.le(limit);
            (free, Mask4::splat(false))
        } else {
            // `solve_segment`'s projection, both sides computed.
            let at_limit = beyond_limit(sine, limit);
            let [px, py] = onto_limit(free, sine, limit);
            (
                [at_limit.select(px, free[0]), at_limit.select(py, free[1])],
                at_limit,
            )
        };
        poses.bending[i] = s;
        poses.at_limit[i] = at_limit;

        // Eq. 13 (`SegmentPose::energy`), the spring lengths and forces, and the compressions
        // of the pull (`axial_force`), in one pass over the springs.
        let shortening = splat(geometry.rest_length) - length;
        let mut segment_energy = EnergySum::new();
        let mut compressions = CompressionSums::new();
        for (v, (&k, &e)) in poses.stiffness[i].iter().zip(arm.directions(i)).enumerate() {
            let spring_length = length - bending_shortening(geometry, e, s);
            let stretch = splat(geometry.rest_length) - spring_length;
            poses.spring_lengths[i][v] = spring_length;
            poses.spring_forces[i][v] = k * stretch;
            segment_energy.add(k, stretch);
            compressions.add(
                geometry,
                k,
                e,
                shortening + bending_shortening(geometry, e, s),
            );
        }
        energy = energy + segment_energy.total();
        // The paper model's tension (the exact modes' is the series force).
        if !exact {
            // `paper::axial_force`: on the limit the projection's pull, else K_eff (l0 - d).
            let sigma = squared(s).sqrt();
            let slope = length.each(|d| geometry.max_inclination_slope(d));
            let pull = (at_limit & sigma.gt(splat(0.0))).select(
                compressions.on_limit(slope, s, sigma),
                free_pull(relaxed[i], shortening),
            );
            let share = tension_share(pull, axial[i], compliance);
            tension = taut.select(tension + share, tension);
        }

        // The plate frame (`Frame::then`). Only the rotation is carried from segment to
        // segment (origin and orientation are read back from `poses`): moving whole frames
        // (sixteen lanes' values) about cost a measurable share of a block.
        let top = Placement::of_segment(s, length, geometry.plate_thickness);
        if i == 0 {
            rotation = top.rotation;
            poses.origin[0] = top.origin;
            poses.orientation[0] = top.orientation;
        } else {
            let below = Placement {
                rotation,
                origin: poses.origin[i - 1],
                orientation: poses.orientation[i - 1],
            };
            let placed = below.then(&top);
            rotation = placed.rotation;
            poses.origin[i] = placed.origin;
            poses.orientation[i] = placed.orientation;
        }
    }
    // The exact modes' tendon force is the series force itself.
    poses.tendon_force = if exact { force } else { tension };
    poses.energy = energy;

    // `check_pose`: the lengths sum to a taut tendon, and nothing is infinite or NaN.
    let length_sum = F64x4::sum(poses.length[..n_segments].iter().copied());
    let mismatch = misses_the_tendon(arm, length_sum, tendon_length);
    general = general | (poses.tendon_force.gt(splat(0.0)) & mismatch);
    let last = n_segments - 1;
    let mut finite = energy.is_finite() & poses.tendon_force.is_finite();
    for value in poses.origin[last].iter().chain(&poses.orientation[last]) {
        finite = finite & value.is_finite();
    }
    general | !finite
}

impl LanePoses {
    /// Room for four poses of up to [`LANE_SEGMENTS`] segments.
    pub(crate) fn new() -> Self {
        let zero = F64x4::splat(0.0);
        LanePoses {
            length: [zero; LANE_SEGMENTS],
            bending: [[zero; 2]; LANE_SEGMENTS],
            at_limit: [Mask4::splat(false); LANE_SEGMENTS],
            origin: [[zero; 3]; LANE_SEGMENTS],
            orientation: [[zero; 4]; LANE_SEGMENTS],
            tendon_force: zero,
            energy: zero,
            spring_lengths: [[zero; LANE_SPRINGS]; LANE_SEGMENTS],
            spring_forces: [[zero; LANE_SPRINGS]; LANE_SEGMENTS],
            stiffness: [[zero; LANE_SPRINGS]; LANE_SEGMENTS],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::{hardware_arm, Rng};

    /// The generic closed form's pieces on one ring and segment, chained as the forward chains
    /// them, every value and truth value kept.
    fn pieces<T: Real>(arm: &ArmGeometry, ring: &[T], tendon_length: T) -> Vec<T> {
        let (geometry, directions) = (&arm.segments()[0], arm.directions(0));
        let flag = |mask: T::Mask| T::select(mask, T::splat(1.0), T::splat(0.0));
        let mut moments = RingMoments::zero();
        for (&k, &direction) in ring.iter().zip(directions) {
            moments.add(k, direction);
        }
        let ([gx, gy], relaxed) = moments.direct_solve();
        let compliance = series_compliance([relaxed, moments.total].into_iter());
        let force = series_force(geometry.rest_length * 2.0, compliance, tendon_length);
        let length = series_length(geometry.rest_length, force, moments.total);
        let free = free_bending([gx, gy], geometry, length);
        let sine = squared(free).sqrt();
        let limit = length.each(|d| geometry.max_inclination_sine(d));
        let s = onto_limit(free, sine, limit);
        let shortening = T::splat(geometry.rest_length) - length;
        let (mut energy, mut compressions) = (EnergySum::new(), CompressionSums::new());
        for (&k, &e) in ring.iter().zip(directions) {
            let stretch =
                T::splat(geometry.rest_length) - (length - bending_shortening(geometry, e, s));
            energy.add(k, stretch);
            compressions.add(
                geometry,
                k,
                e,
                shortening + bending_shortening(geometry, e, s),
            );
        }
        let slope = length.each(|d| geometry.max_inclination_slope(d));
        let pull = compressions.on_limit(slope, s, squared(s).sqrt());
        let top = Placement::of_segment(s, length, 1.5);
        let placed = top.then(&Placement::of_segment(free, length, 0.5));
        let mut all = vec![
            gx, gy, relaxed, compliance, force, length, sine, limit, s[0], s[1],
        ];
        all.extend([energy.total(), pull, free_pull(relaxed, shortening), slope]);
        all.push(tension_share(pull, moments.total, compliance));
        all.extend(placed.rotation.into_iter().flatten());
        all.extend(placed.origin.into_iter().chain(placed.orientation));
        all.extend([
            flag(moments.well_conditioned()),
            flag(direct_forms_hold(moments.total, relaxed)),
            flag(beyond_limit(sine, limit)),
            flag(misses_the_tendon(arm, length * 2.0, tendon_length)),
            flag(tendon_admissible(tendon_length) & axial_admissible(relaxed)),
        ]);
        all
    }

    #[test]
    fn the_generic_closed_form_on_lanes_is_its_f64_form_lane_by_lane() {
        let arm = hardware_arm(1);
        let mut rng = Rng(29);
        for _ in 0..500 {
            let rings: [Vec<f64>; LANES] =
                std::array::from_fn(|_| (0..6).map(|_| rng.uniform(0.05, 3.0)).collect());
            let tendon: [f64; LANES] = std::array::from_fn(|_| rng.uniform(5.0, 70.0));
            let lanes: Vec<F64x4> = (0..6).map(|v| F64x4::from_fn(|l| rings[l][v])).collect();
            let on_lanes = pieces(&arm, &lanes, F64x4::from_fn(|l| tendon[l]));
            for lane in 0..LANES {
                let scalar = pieces(&arm, &rings[lane], tendon[lane]);
                for (i, (ours, theirs)) in on_lanes.iter().zip(&scalar).enumerate() {
                    assert_eq!(ours.0[lane].to_bits(), theirs.to_bits(), "value {i}");
                }
            }
        }
    }
}
