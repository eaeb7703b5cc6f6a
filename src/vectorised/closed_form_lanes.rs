//! The closed-form forward (linear springs, no load) four configurations at a time, on the
//! processor's vector units: Eq. 15-17 ring sums, Eq. 18 springs in series, Eq. 14 bending --
//! with the radial projection onto the collision limit (Eq. 3) in the paper model, free where
//! no limit binds in the exact modes -- Eq. 13 energy, the tendon force, and the frames composed
//! base first (Eq. 5).
//!
//! It is the general path ([`crate::kinematics::forward`]) written lane-wise, operation for
//! operation, so every lane is bit for bit that path's pose (the tests compare bits). A lane the
//! lanes do not cover -- invalid input, a ring with a dominant spring (the general path's
//! pivoted solve), a bending too small to square, in the exact modes a collision cone that
//! binds or a tendon too short for the closed form, any failed check -- is flagged and left to
//! the general path, which computes it from scratch (the force search, where it is needed) and
//! reports its error.

use super::lanes::{F64x4, Mask4, LANES};
use crate::kinematics::{LENGTH_SUM_ROUNDING, LENGTH_SUM_TOLERANCE};
use crate::model::validate::STIFFNESS_RANGE;
use crate::model::{ArmGeometry, Collisions, LengthModel, Model, SMALLEST_SQUARE};
use crate::paper::{
    matrix_product, matrix_vector, quaternion_product, Rows3, MAX_CONDITION, PIVOT_RATIO,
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
    let mut general = !(tendon_length.is_finite() & tendon_length.simd_gt(splat(0.0)));

    // Eq. 15-17 per ring, as `RingSums::new` forms them without a dominant spring.
    let mut total = [splat(0.0); LANE_SEGMENTS];
    let mut relaxed = [splat(0.0); LANE_SEGMENTS];
    let mut axial = [splat(0.0); LANE_SEGMENTS];
    let mut a_inverse_b = [[splat(0.0); 2]; LANE_SEGMENTS];
    for i in 0..n_segments {
        let (mut axx, mut axy, mut ayy) = (splat(0.0), splat(0.0), splat(0.0));
        let (mut bx, mut by, mut sum) = (splat(0.0), splat(0.0), splat(0.0));
        let (mut stiffest, mut softest) = (splat(f64::NEG_INFINITY), splat(f64::INFINITY));
        // Each lane's ring.
        let rings = stiffness.map(|row| &row[i * n_springs..][..n_springs]);
        for (v, &[c, s]) in arm.directions(i).iter().enumerate() {
            let k = F64x4::from_fn(|lane| rings[lane][v]);
            poses.stiffness[i][v] = k;
            general = general
                | !(k.is_finite()
                    & k.simd_ge(splat(STIFFNESS_RANGE.0))
                    & k.simd_le(splat(STIFFNESS_RANGE.1)));
            axx = axx + k * c * c;
            axy = axy + k * c * s;
            ayy = ayy + k * s * s;
            bx = bx + k * c;
            by = by + k * s;
            sum = sum + k;
            stiffest = stiffest.max(k);
            softest = softest.min(k);
        }
        // A dominant spring takes the pivoted solve.
        general = general | !stiffest.simd_le(PIVOT_RATIO * softest);
        let det = axx * ayy - axy * axy;
        let g = [(ayy * bx - axy * by) / det, (axx * by - axy * bx) / det];
        relaxed[i] = sum - (bx * g[0] + by * g[1]);
        a_inverse_b[i] = g;
        total[i] = sum;
        // `check_conditioning`.
        let trace = axx + ayy;
        let gap = (trace * trace - 4.0 * det).max(splat(0.0)).sqrt();
        let (high, low) = (0.5 * (trace + gap), 0.5 * (trace - gap));
        let condition = low
            .simd_gt(splat(0.0))
            .select(high / low, splat(f64::INFINITY));
        general = general | !condition.simd_le(splat(MAX_CONDITION));
        // The paper's axial stiffness is K_eq, the exact modes' K_eff.
        axial[i] = if exact { relaxed[i] } else { sum };
        general = general | !(axial[i].simd_gt(splat(0.0)) & axial[i].is_finite());
    }

    // Eq. 18, as `springs_in_series`.
    let segments = arm.segments();
    let rest_total: f64 = segments.iter().map(|s| s.rest_length).sum();
    // Sums start where Rust's `Sum` for f64 does, at -0.0, as the general path's do.
    let mut compliance = splat(-0.0);
    for stiffness in &axial[..n_segments] {
        compliance = compliance + 1.0 / *stiffness;
    }
    let force = ((rest_total - tendon_length) / compliance).max(splat(0.0));
    let taut = force.simd_gt(splat(0.0));
    for (i, geometry) in segments.iter().enumerate() {
        poses.length[i] = geometry.rest_length - force / axial[i];
        // A length at zero: the paper model's error, the exact modes' force search.
        general = general | !poses.length[i].simd_gt(splat(0.0));
    }

    // Each segment's pose (`kinematics::solve_segment`), energy, pull and frame, as `forward`.
    let mut energy = splat(0.0);
    let mut tension = splat(0.0);
    let mut length_sum = splat(-0.0);
    // The last top plate's rotation in the base frame, composed base first.
    let mut rotation: Rows3<F64x4> = [[splat(0.0); 3]; 3];
    for (i, geometry) in segments.iter().enumerate() {
        let (length, radius) = (poses.length[i], geometry.spring_radius);
        length_sum = length_sum + length;
        let scale = -(geometry.rest_length - length) / (2.0 * radius);
        let (mut sx, mut sy) = (a_inverse_b[i][0] * scale, a_inverse_b[i][1] * scale);
        // `length_2d`: the square root of the squares where they are representable, zero for
        // a zero bending; anything else is the general path's `hypot`.
        let squared = sx * sx + sy * sy;
        let representable = squared.is_finite() & squared.simd_ge(splat(SMALLEST_SQUARE));
        let straight = sx.simd_eq(splat(0.0)) & sy.simd_eq(splat(0.0));
        general = general | !(representable | straight);
        let sine = representable.select(squared.sqrt(), splat(0.0));
        let limit = (length / (2.0 * geometry.plate_radius)).min(splat(1.0));
        let at_limit = if exact {
            // `exact_lengths`: a cone that binds is the force search's.
            general = general | !sine.simd_le(limit);
            Mask4::splat(false)
        } else {
            sine.simd_gt(limit)
        };
        let shrink = limit / sine;
        sx = at_limit.select(sx * shrink, sx);
        sy = at_limit.select(sy * shrink, sy);
        poses.bending[i] = [sx, sy];
        poses.at_limit[i] = at_limit;

        // Eq. 13 (`SegmentPose::energy`) and the compressions of the pull (`axial_force`).
        let two_r = 2.0 * radius;
        let rest_shortening = geometry.rest_length - length;
        let (mut segment_energy, mut pull) = (splat(-0.0), splat(0.0));
        let (mut gradient_x, mut gradient_y) = (splat(0.0), splat(0.0));
        for (v, (&k, &[ex, ey])) in poses.stiffness[i].iter().zip(arm.directions(i)).enumerate() {
            let spring_length = length - two_r * (ex * sx + ey * sy);
            let stretch = geometry.rest_length - spring_length;
            poses.spring_lengths[i][v] = spring_length;
            poses.spring_forces[i][v] = k * stretch;
            segment_energy = segment_energy + k * stretch * stretch;
            let compression = rest_shortening + two_r * (ex * sx + ey * sy);
            pull = pull + k * compression;
            let weight = k * compression * two_r;
            gradient_x = gradient_x + ex * weight;
            gradient_y = gradient_y + ey * weight;
        }
        energy = energy + 0.5 * segment_energy;
        // The paper model's tension (the exact modes' is the series force).
        if !exact {
            // `paper::axial_force`: on the limit the projection's pull, else K_eff (l0 - d).
            let sigma = (sx * sx + sy * sy).sqrt();
            let slope = if_less(
                length,
                2.0 * geometry.plate_radius,
                1.0 / (2.0 * geometry.plate_radius),
            );
            let on_limit_pull = pull - slope * (gradient_x * sx + gradient_y * sy) / sigma;
            let free_pull = relaxed[i] * rest_shortening;
            let segment_pull =
                (at_limit & sigma.simd_gt(splat(0.0))).select(on_limit_pull, free_pull);
            let share = segment_pull / (total[i] * compliance);
            tension = taut.select(tension + share, tension);
        }

        // The plate frame (`SegmentPose::frame_parts`, `Frame::then`).
        let cz = (1.0 - (sx * sx + sy * sy)).max(splat(0.0)).sqrt();
        let local: Rows3<F64x4> = [
            [1.0 - 2.0 * sx * sx, -2.0 * sx * sy, 2.0 * sx * cz],
            [-2.0 * sx * sy, 1.0 - 2.0 * sy * sy, 2.0 * sy * cz],
            [
                -2.0 * sx * cz,
                -2.0 * sy * cz,
                1.0 - 2.0 * (sx * sx + sy * sy),
            ],
        ];
        let thickness = geometry.plate_thickness;
        let tip = [
            sx * length + local[0][2] * thickness,
            sy * length + local[1][2] * thickness,
            cz * length + local[2][2] * thickness,
        ];
        let turn = [cz, -sy, sx, splat(0.0)];
        if i == 0 {
            rotation = local;
            poses.origin[0] = tip;
            poses.orientation[0] = turn;
        } else {
            let origin = poses.origin[i - 1];
            let turned = matrix_vector(&rotation, &tip);
            rotation = matrix_product(&rotation, &local);
            poses.origin[i] = std::array::from_fn(|r| origin[r] + turned[r]);
            poses.orientation[i] = quaternion_product(&poses.orientation[i - 1], &turn);
        }
    }
    // The exact modes' tendon force is the series force itself.
    poses.tendon_force = if exact { force } else { tension };
    poses.energy = energy;

    // `check_pose`: the lengths sum to a taut tendon, and nothing is infinite or NaN.
    let rounding = LENGTH_SUM_ROUNDING * f64::EPSILON * arm.rest_length_total();
    let tolerance = LENGTH_SUM_TOLERANCE * tendon_length + rounding;
    let mismatch = (length_sum - tendon_length).abs().simd_gt(tolerance);
    general = general | (poses.tendon_force.simd_gt(splat(0.0)) & mismatch);
    let last = n_segments - 1;
    let mut finite = energy.is_finite() & poses.tendon_force.is_finite();
    for value in poses.origin[last].iter().chain(&poses.orientation[last]) {
        finite = finite & value.is_finite();
    }
    general | !finite
}

/// Per lane: `yes` where `value < bound`, else 0 (`SegmentGeometry::max_inclination_slope`).
#[inline(always)]
fn if_less(value: F64x4, bound: f64, yes: f64) -> F64x4 {
    value
        .simd_lt(F64x4::splat(bound))
        .select(F64x4::splat(yes), F64x4::splat(0.0))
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
