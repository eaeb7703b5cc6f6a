//! The paper model's forward (`lengths='paper'`, `workspace='project'`, linear springs, no
//! load) four configurations at a time, on the processor's vector units: Eq. 15-17 ring sums,
//! Eq. 18 springs in series, Eq. 14 bending with the radial projection onto the collision limit
//! (Eq. 3), Eq. 13 energy, the tendon force, and the frames composed base first (Eq. 5).
//!
//! It is the general path ([`ArmGeometry::forward`]) written lane-wise, operation for
//! operation, so every lane is bit for bit that path's pose (the tests compare bits). A lane the
//! lanes do not cover -- invalid input, a ring with a dominant spring (the general path's
//! pivoted solve), a bending too small to square, any failed check -- is flagged and left to
//! the general path, which computes it from scratch and reports its error.

use crate::geometry::ArmGeometry;
use crate::lanes::{matrix_product, matrix_vector, quaternion_product, F64x4, Mask4, Rows3, LANES};
use crate::ring::{MAX_CONDITION, PIVOT_RATIO};
use crate::validate::STIFFNESS_RANGE;

/// The most segments the lanes take (their state sits on the stack); longer arms take the
/// general path.
pub(crate) const MAX_SEGMENTS: usize = 8;

/// The most springs per ring the lanes take.
pub(crate) const MAX_SPRINGS: usize = 16;

/// Four configurations' poses: what a `Pose` reports, per lane (the spring lengths and forces
/// follow from `length` and `bending`).
pub(crate) struct LanePoses {
    pub n_segments: usize,
    pub length: [F64x4; MAX_SEGMENTS],
    pub bending: [[F64x4; 2]; MAX_SEGMENTS],
    pub at_limit: [Mask4; MAX_SEGMENTS],
    /// Each top plate's frame in the base frame.
    pub rotation: [Rows3<F64x4>; MAX_SEGMENTS],
    pub origin: [[F64x4; 3]; MAX_SEGMENTS],
    pub orientation: [[F64x4; 4]; MAX_SEGMENTS],
    pub tendon_force: F64x4,
    pub energy: F64x4,
    /// Spring lengths (Eq. 35, mm) and forces (compression positive, N) per segment.
    pub spring_lengths: [[F64x4; MAX_SPRINGS]; MAX_SEGMENTS],
    pub spring_forces: [[F64x4; MAX_SPRINGS]; MAX_SEGMENTS],
    /// The lanes' stiffness, gathered once per call.
    stiffness: [[F64x4; MAX_SPRINGS]; MAX_SEGMENTS],
}

/// Whether the lanes compute this arm's paper-model forward.
pub(crate) fn covers(arm: &ArmGeometry) -> bool {
    arm.is_linear() && arm.n_segments() <= MAX_SEGMENTS && arm.n_springs() <= MAX_SPRINGS
}

/// The paper-model forward of four configurations (`stiffness`: each lane's
/// `n_segments * n_springs` values, N/mm; `tendon_length`, mm) into `poses`. Returns the lanes
/// left to the general path (their values in `poses` are meaningless).
#[inline(always)]
pub(crate) fn paper_forward(
    arm: &ArmGeometry,
    stiffness: [&[f64]; LANES],
    tendon_length: F64x4,
    poses: &mut LanePoses,
) -> Mask4 {
    let (n_segments, n_springs) = (arm.n_segments(), arm.n_springs());
    let splat = F64x4::splat;
    let mut general = !(tendon_length.is_finite() & tendon_length.gt(splat(0.0)));
    poses.n_segments = n_segments;

    // Eq. 15-17 per ring, as `RingSums::new` forms them without a dominant spring.
    let mut total = [splat(0.0); MAX_SEGMENTS];
    let mut relaxed = [splat(0.0); MAX_SEGMENTS];
    let mut a_inverse_b = [[splat(0.0); 2]; MAX_SEGMENTS];
    for i in 0..n_segments {
        let (mut axx, mut axy, mut ayy) = (splat(0.0), splat(0.0), splat(0.0));
        let (mut bx, mut by, mut sum) = (splat(0.0), splat(0.0), splat(0.0));
        let (mut stiffest, mut softest) = (splat(f64::NEG_INFINITY), splat(f64::INFINITY));
        // Each lane's ring, of known length (no bounds checks below).
        let rings = stiffness.map(|row| &row[i * n_springs..][..n_springs]);
        for (v, &[c, s]) in arm.directions(i).iter().enumerate() {
            let k = F64x4::from_fn(|lane| rings[lane][v]);
            poses.stiffness[i][v] = k;
            general = general
                | !(k.is_finite()
                    & k.ge(splat(STIFFNESS_RANGE.0))
                    & k.le(splat(STIFFNESS_RANGE.1)));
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
        general = general | !stiffest.le(PIVOT_RATIO * softest);
        let det = axx * ayy - axy * axy;
        let g = [(ayy * bx - axy * by) / det, (axx * by - axy * bx) / det];
        relaxed[i] = sum - (bx * g[0] + by * g[1]);
        a_inverse_b[i] = g;
        total[i] = sum;
        // `check_conditioning`.
        let trace = axx + ayy;
        let gap = (trace * trace - 4.0 * det).max(splat(0.0)).sqrt();
        let (high, low) = (0.5 * (trace + gap), 0.5 * (trace - gap));
        let condition = low.gt(splat(0.0)).select(high / low, splat(f64::INFINITY));
        general = general | !condition.le(splat(MAX_CONDITION));
        // The paper's axial stiffness is K_eq.
        general = general | !(sum.gt(splat(0.0)) & sum.is_finite());
    }

    // Eq. 18, as `springs_in_series`.
    let segments = arm.segments();
    let rest_total: f64 = segments.iter().map(|s| s.rest_length).sum();
    let mut compliance = splat(-0.0);
    for stiffness in &total[..n_segments] {
        compliance = compliance + 1.0 / *stiffness;
    }
    let force = ((rest_total - tendon_length) / compliance).max(splat(0.0));
    let taut = force.gt(splat(0.0));
    for (i, geometry) in segments.iter().enumerate() {
        poses.length[i] = geometry.rest_length - force / total[i];
        general = general | !poses.length[i].gt(splat(0.0));
    }

    // Each segment's pose (`segment::solve`), energy, pull and frame, as `forward`.
    let mut energy = splat(0.0);
    let mut tension = splat(0.0);
    let mut length_sum = splat(-0.0);
    for (i, geometry) in segments.iter().enumerate() {
        let (length, radius) = (poses.length[i], geometry.spring_radius);
        length_sum = length_sum + length;
        let scale = -(geometry.rest_length - length) / (2.0 * radius);
        let (mut sx, mut sy) = (a_inverse_b[i][0] * scale, a_inverse_b[i][1] * scale);
        // `length_2d`: the square root of the squares where they are representable, zero for
        // a zero bending; anything else is the general path's `hypot`.
        let squared = sx * sx + sy * sy;
        let representable = squared.is_finite() & squared.ge(splat(1e-290));
        let straight = sx.eq(splat(0.0)) & sy.eq(splat(0.0));
        general = general | !(representable | straight);
        let sine = representable.select(squared.sqrt(), splat(0.0));
        let limit = (length / (2.0 * geometry.plate_radius)).min(splat(1.0));
        let at_limit = sine.gt(limit);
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
        // `tension::axial_force`: on the limit the projection's pull, else K_eff (l0 - d).
        let sigma = (sx * sx + sy * sy).sqrt();
        let slope = if_less(
            length,
            2.0 * geometry.plate_radius,
            1.0 / (2.0 * geometry.plate_radius),
        );
        let on_limit_pull = pull - slope * (gradient_x * sx + gradient_y * sy) / sigma;
        let free_pull = relaxed[i] * rest_shortening;
        let segment_pull = (at_limit & sigma.gt(splat(0.0))).select(on_limit_pull, free_pull);
        let share = segment_pull / (total[i] * compliance);
        tension = taut.select(tension + share, tension);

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
            poses.rotation[0] = local;
            poses.origin[0] = tip;
            poses.orientation[0] = turn;
        } else {
            let (previous, origin) = (poses.rotation[i - 1], poses.origin[i - 1]);
            let turned = matrix_vector(&previous, &tip);
            poses.rotation[i] = matrix_product(&previous, &local);
            poses.origin[i] = std::array::from_fn(|r| origin[r] + turned[r]);
            poses.orientation[i] = quaternion_product(&poses.orientation[i - 1], &turn);
        }
    }
    poses.tendon_force = tension;
    poses.energy = energy;

    // `check_pose`: the lengths sum to a taut tendon, and nothing is infinite or NaN.
    let rounding = 16.0 * f64::EPSILON * arm.rest_length_total();
    let mismatch = (length_sum - tendon_length)
        .abs()
        .gt(1e-9 * tendon_length + rounding);
    general = general | (tension.gt(splat(0.0)) & mismatch);
    let last = n_segments - 1;
    let mut finite = energy.is_finite() & tension.is_finite();
    for value in poses.origin[last].iter().chain(&poses.orientation[last]) {
        finite = finite & value.is_finite();
    }
    general | !finite
}

/// Per lane: `yes` where `value < bound`, else 0 (`tension::radius_slope`).
#[inline(always)]
fn if_less(value: F64x4, bound: f64, yes: f64) -> F64x4 {
    value
        .lt(F64x4::splat(bound))
        .select(F64x4::splat(yes), F64x4::splat(0.0))
}

impl LanePoses {
    /// Room for four poses of up to [`MAX_SEGMENTS`] segments.
    pub(crate) fn new() -> Self {
        let zero = F64x4::splat(0.0);
        LanePoses {
            n_segments: 0,
            length: [zero; MAX_SEGMENTS],
            bending: [[zero; 2]; MAX_SEGMENTS],
            at_limit: [Mask4::splat(false); MAX_SEGMENTS],
            rotation: [[[zero; 3]; 3]; MAX_SEGMENTS],
            origin: [[zero; 3]; MAX_SEGMENTS],
            orientation: [[zero; 4]; MAX_SEGMENTS],
            tendon_force: zero,
            energy: zero,
            spring_lengths: [[zero; MAX_SPRINGS]; MAX_SEGMENTS],
            spring_forces: [[zero; MAX_SPRINGS]; MAX_SEGMENTS],
            stiffness: [[zero; MAX_SPRINGS]; MAX_SEGMENTS],
        }
    }
}
