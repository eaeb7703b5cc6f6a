//! The whole-arm Jacobian: the end-effector pose's and the tendon force's derivatives with
//! respect to every spring stiffness and the tendon length, built on each segment's bending
//! derivatives (Eq. 25-26, `segment`).
//!
//! The Jacobian chains, per segment `i`, the local state `(d_i, s_i)` (length and bending) into
//! the composed frames: `P = p_1 + R_1 (p_2 + R_2 (p_3 + ...))` and `q = q_1 q_2 ... q_N`.
//! `s_i` depends on ring `i` directly and on `d_i`; every `d_i` depends on every ring and on
//! the tendon, through Eq. 18 (paper lengths) or the axial balance of the exact energy minimum
//! (implicit differentiation, valid where plate limits bind too).

use crate::loaded::Sensitivity;
use nalgebra::{DMatrix, DVector, Matrix3, Quaternion, SMatrix, SVector, Vector2, Vector3};

use super::segment::bending_derivatives;
use crate::error::{Error, Result};
use crate::kinematics::{forward, ArmPose};
use crate::model::{ArmGeometry, Collisions, Configuration, LengthModel, Quantity};
use crate::paper::{axial_response, springs_in_series_derivatives, SegmentState};

/// Position (3) and quaternion (4) stacked: the outputs the Jacobian differentiates.
type PoseVector = SVector<f64, 7>;

/// Working memory of [`jacobian`], allocated once per batch chunk.
#[derive(Debug, Clone)]
pub struct JacobianScratch {
    /// `ds_i/dk_{i,v}` at fixed length, segment-major.
    pub(super) bending_by_stiffness: Vec<Vector2<f64>>,
    /// `ds_i/dd_i`.
    pub(super) bending_by_length: Vec<Vector2<f64>>,
    /// `dd_i/dK_j` per unit of the factor below, row-major `n x n`.
    pub(super) lengths_by_stiffness: Vec<f64>,
    /// `dd_i/dl_t`.
    pub(super) lengths_by_tendon: Vec<f64>,
    /// The factor by which spring `(j, v)` moves the lengths: `dK_eq,j/dk_{j,v} = 1` for the
    /// paper's lengths (Eq. 17), `df_j/dk_{j,v}` (the segment's axial-force sensitivity) for
    /// the exact ones.
    pub(super) axial_by_stiffness: Vec<f64>,
    /// `df_i/dk_{i,v}` at fixed length (see `paper::axial_response`), segment-major.
    pub(super) force_by_stiffness: Vec<f64>,
    /// `f_i = -dE_i/dd_i` and `kappa_i = -df_i/dd_i` of each segment.
    pub(super) axial_force: Vec<f64>,
    pub(super) axial_curvature: Vec<f64>,
    /// Effect on the pose of each segment's bending coordinates (7 x 2).
    pub(super) pose_by_bending: Vec<SMatrix<f64, 7, 2>>,
    /// Total effect on the pose of each segment's length, bending included.
    pub(super) pose_by_length: Vec<PoseVector>,
}

impl JacobianScratch {
    /// Working memory for [`jacobian`].
    pub fn new(arm: &ArmGeometry) -> JacobianScratch {
        let n = arm.n_segments();
        JacobianScratch {
            bending_by_stiffness: vec![Vector2::zeros(); arm.n_stiffness()],
            bending_by_length: vec![Vector2::zeros(); n],
            lengths_by_stiffness: vec![0.0; n * n],
            lengths_by_tendon: vec![0.0; n],
            axial_by_stiffness: vec![1.0; arm.n_stiffness()],
            force_by_stiffness: vec![0.0; arm.n_stiffness()],
            axial_force: vec![0.0; n],
            axial_curvature: vec![0.0; n],
            pose_by_bending: vec![SMatrix::zeros(); n],
            pose_by_length: vec![PoseVector::zeros(); n],
        }
    }
}

/// Where [`jacobian`] writes; each slice row-major as documented.
pub struct JacobianOut<'a> {
    /// `dP/dk` (`3 x (n_segments * n_springs)`, mm per N/mm) and `dP/dl_t` (3, dimensionless).
    pub position: Sensitivity<'a>,
    /// `dq/dk` (`4 x (n_segments * n_springs)`, per N/mm) and `dq/dl_t` (4, per mm).
    pub quaternion: Sensitivity<'a>,
    /// The tendon force's `dF/dk` (`n_segments * n_springs`, N per N/mm) and `dF/dl_t`
    /// (1, N/mm).
    pub force: Sensitivity<'a>,
}

/// Reusable memory of [`position_jacobian`].
#[derive(Debug, Clone)]
pub struct PositionJacobian {
    pub(super) scratch: JacobianScratch,
    by_stiffness: Vec<f64>,
    quaternion_by_stiffness: Vec<f64>,
    pub(super) force_by_stiffness: Vec<f64>,
}

impl PositionJacobian {
    /// Working memory for [`position_jacobian`].
    pub fn new(arm: &ArmGeometry) -> PositionJacobian {
        PositionJacobian {
            scratch: JacobianScratch::new(arm),
            by_stiffness: vec![0.0; 3 * arm.n_stiffness()],
            quaternion_by_stiffness: vec![0.0; 4 * arm.n_stiffness()],
            force_by_stiffness: vec![0.0; arm.n_stiffness()],
        }
    }
}

/// The end-effector position's Jacobian as a `3 x (n_stiffness [+ 1])` matrix: `dP/dk`,
/// then `dP/dl_t` as a last column when `with_tendon`. The pose is left in `pose`. What
/// the controller and the whole-arm stiffness solve step with.
pub fn position_jacobian(
    configuration: &Configuration<'_>,
    pose: &mut ArmPose,
    work: &mut PositionJacobian,
    with_tendon: bool,
) -> Result<DMatrix<f64>> {
    let (mut by_tendon, mut quaternion_by_tendon, mut force_by_tendon) =
        ([0.0; 3], [0.0; 4], [0.0; 1]);
    jacobian(
        configuration,
        pose,
        &mut work.scratch,
        JacobianOut {
            position: Sensitivity::new(&mut work.by_stiffness, &mut by_tendon),
            quaternion: Sensitivity::new(
                &mut work.quaternion_by_stiffness,
                &mut quaternion_by_tendon,
            ),
            force: Sensitivity::new(&mut work.force_by_stiffness, &mut force_by_tendon),
        },
    )?;
    let n = configuration.arm.n_stiffness();
    let mut jac = DMatrix::<f64>::zeros(3, n + usize::from(with_tendon));
    for row in 0..3 {
        for c in 0..n {
            jac[(row, c)] = work.by_stiffness[row * n + c];
        }
        if with_tendon {
            jac[(row, n)] = by_tendon[row];
        }
    }
    Ok(jac)
}

/// Each segment's margin to its plate-collision limit (Eq. 3), `g_i = s_max(d_i) - |s_i|`
/// with `s_max(d) = min(d / (2 R_o), 1)`, and its gradient: row `i` of a
/// `n_segments x (n_stiffness [+ 1])` matrix, `dg_i/dk` then `dg_i/dl_t` when
/// `with_tendon`. Call after [`position_jacobian`] at the same pose (it reads
/// the per-segment responses left in `work`). A segment held by its limit has margin 0 and
/// its constrained derivative; a closed or straight one a zero row.
pub fn plate_limit_margins(
    arm: &ArmGeometry,
    pose: &ArmPose,
    work: &PositionJacobian,
    with_tendon: bool,
) -> (DVector<f64>, DMatrix<f64>) {
    let (n, m) = (arm.n_segments(), arm.n_springs());
    let scratch = &work.scratch;
    let mut margins = DVector::zeros(n);
    let mut rows = DMatrix::zeros(n, n * m + usize::from(with_tendon));
    for i in 0..n {
        let segment = &pose.segments[i];
        let (length, sine) = (segment.length, segment.s.norm());
        let geometry = &arm.segments()[i];
        margins[i] = (geometry.max_inclination_sine(length) - sine).max(0.0);
        if length <= 0.0 || sine == 0.0 {
            continue;
        }
        // dg = ds_max/dd dd - (s/|s|) . ds, with ds = s_k dk + s_d dd.
        let limit_slope = geometry.max_inclination_slope(length);
        let direction = segment.s / sine;
        let by_length = limit_slope - direction.dot(&scratch.bending_by_length[i]);
        for j in 0..n {
            let length_by_ring = scratch.lengths_by_stiffness[i * n + j];
            for v in 0..m {
                let column = j * m + v;
                let mut value = by_length * length_by_ring * scratch.axial_by_stiffness[column];
                if i == j {
                    value -= direction.dot(&scratch.bending_by_stiffness[column]);
                }
                rows[(i, column)] = value;
            }
        }
        if with_tendon {
            rows[(i, n * m)] = by_length * scratch.lengths_by_tendon[i];
        }
    }
    (margins, rows)
}

/// How the segment lengths and the tendon force move with the stiffness and the tendon,
/// from the per-segment axial responses in `scratch` (the docs' physics page, "Tendon force").
///
/// Paper lengths: Eq. 18's derivatives through `K_eq`, and `F = sum_i w_i f_i` with
/// `w_i = 1/(K_i C)`. Exact lengths: every segment that is not closed balances the tendon,
/// `f_i(d_i, k) = F`, and `sum d_i = l_t`; differentiated, with `S = sum_i 1/kappa_i`,
/// `dF/dl_t = -1/S`, `dF/dk_jv = f_jv / (kappa_j S)` and
/// `dd_i/dk_jv = f_jv (delta_ij / kappa_i - 1 / (kappa_i kappa_j S))`.
pub(super) fn length_and_force_derivatives(
    arm: &ArmGeometry,
    pose: &ArmPose,
    lengths: LengthModel,
    scratch: &mut JacobianScratch,
    force_by_stiffness: &mut [f64],
) -> f64 {
    let (n, m) = (arm.n_segments(), arm.n_springs());
    let curvature = &scratch.axial_curvature;
    match lengths {
        LengthModel::Paper => {
            let axial = pose.axial_stiffness();
            springs_in_series_derivatives(
                axial,
                pose.series_force,
                &mut scratch.lengths_by_stiffness,
                &mut scratch.lengths_by_tendon,
            );
            scratch.axial_by_stiffness.fill(1.0);
            if pose.series_force <= 0.0 {
                force_by_stiffness.fill(0.0);
                return 0.0;
            }
            let compliance: f64 = axial.iter().map(|k| 1.0 / k).sum();
            let weight = |i: usize| 1.0 / (axial[i] * compliance);
            for j in 0..n {
                // Through the weights' K_j and through every length's move with K_j.
                let mut common = 0.0;
                for i in 0..n {
                    let by_axial = if i == j {
                        -1.0 / (axial[i] * axial[i] * compliance)
                    } else {
                        0.0
                    } + 1.0
                        / (axial[i] * compliance * compliance * axial[j] * axial[j]);
                    common += by_axial * scratch.axial_force[i]
                        - weight(i) * curvature[i] * scratch.lengths_by_stiffness[i * n + j];
                }
                for v in 0..m {
                    force_by_stiffness[j * m + v] =
                        common + weight(j) * scratch.force_by_stiffness[j * m + v];
                }
            }
            -(0..n)
                .map(|i| weight(i) * weight(i) * curvature[i])
                .sum::<f64>()
        }
        LengthModel::Exact => {
            let active = |i: usize| pose.segments[i].length > 0.0;
            if pose.tendon_force <= 0.0 {
                scratch.lengths_by_stiffness.fill(0.0);
                scratch.lengths_by_tendon.fill(0.0);
                scratch.axial_by_stiffness.fill(0.0);
                force_by_stiffness.fill(0.0);
                return 0.0;
            }
            let total: f64 = (0..n)
                .filter(|&i| active(i))
                .map(|i| 1.0 / curvature[i])
                .sum();
            for i in 0..n {
                scratch.lengths_by_tendon[i] = if active(i) {
                    1.0 / (curvature[i] * total)
                } else {
                    0.0
                };
                for j in 0..n {
                    scratch.lengths_by_stiffness[i * n + j] = if active(i) && active(j) {
                        f64::from(u8::from(i == j)) / curvature[i]
                            - 1.0 / (curvature[i] * curvature[j] * total)
                    } else {
                        0.0
                    };
                }
            }
            let rings = force_by_stiffness
                .chunks_exact_mut(m)
                .zip(scratch.axial_by_stiffness.chunks_exact_mut(m))
                .zip(scratch.force_by_stiffness.chunks_exact(m));
            for (j, ((force, axial), by_k)) in rings.enumerate() {
                // A closed segment is pinned: its ring moves nothing.
                let weight = if active(j) { 1.0 } else { 0.0 };
                for ((force, axial), &by_k) in force.iter_mut().zip(axial).zip(by_k) {
                    *axial = weight * by_k;
                    *force = weight * by_k / (curvature[j] * total);
                }
            }
            -1.0 / total
        }
    }
}

/// Forward kinematics and the analytical Jacobian of the end-effector position and
/// quaternion and of the tendon force with respect to every stiffness and the tendon
/// length, in one pass. Every mode, with or without active plate limits.
///
/// ```
/// use stiffarm::derivatives::{jacobian, JacobianOut, JacobianScratch, Sensitivity};
/// use stiffarm::kinematics::{forward, ArmPose};
/// use stiffarm::{ArmGeometry, Configuration, Model};
///
/// let arm = ArmGeometry::new(6, &[31.0; 2], &[25.0; 2], &[63.0; 2]).unwrap();
/// let n = arm.n_stiffness();
/// let stiffness = [1.0, 0.8, 0.6, 0.5, 0.6, 0.8, 1.2, 1.2, 1.2, 1.2, 1.2, 1.2];
/// let (tendon, model) = (50.0, Model::paper());
/// let (mut by_k, mut by_tendon) = (vec![0.0; 3 * n], [0.0; 3]);
/// let (mut q_by_k, mut q_by_tendon) = (vec![0.0; 4 * n], [0.0; 4]);
/// let (mut force_by_k, mut force_by_tendon) = (vec![0.0; n], [0.0]);
/// let mut pose = ArmPose::new(&arm);
/// jacobian(
///     &Configuration::new(&arm, &stiffness, tendon, model),
///     &mut pose,
///     &mut JacobianScratch::new(&arm),
///     JacobianOut {
///         position: Sensitivity::new(&mut by_k, &mut by_tendon),
///         quaternion: Sensitivity::new(&mut q_by_k, &mut q_by_tendon),
///         force: Sensitivity::new(&mut force_by_k, &mut force_by_tendon),
///     },
/// )
/// .unwrap();
/// // dP/dk_1 (the base ring's spring 1) against central differences of the forward solve.
/// let mut tip = |k1: f64| {
///     let mut k = stiffness;
///     k[0] = k1;
///     forward(&Configuration::new(&arm, &k, tendon, model), &mut pose).unwrap();
///     pose.tip().origin
/// };
/// let h = 1e-6;
/// let column = (tip(1.0 + h) - tip(1.0 - h)) / (2.0 * h);
/// for row in 0..3 {
///     assert!((by_k[row * n] - column[row]).abs() < 1e-6, "{row}");
/// }
/// // A longer tendon lets a compressed arm rise (Eq. 18).
/// assert!(by_tendon[2] > 0.0);
/// ```
pub fn jacobian(
    configuration: &Configuration<'_>,
    pose: &mut ArmPose,
    scratch: &mut JacobianScratch,
    out: JacobianOut<'_>,
) -> Result<()> {
    out.force.by_tendon[0] = equilibrium_responses(
        configuration,
        Quantity::Jacobian,
        pose,
        scratch,
        out.force.by_stiffness,
    )?;
    chain_through_frames(configuration.arm, pose, scratch)?;
    write_columns(configuration.arm, scratch, out)
}

/// The equilibrium of `configuration` into `pose` (once its model is checked to build
/// `quantity`) and its first-order responses into `scratch`: each segment's bending and
/// axial response, the lengths' derivatives, and the tendon force's into
/// `force_by_stiffness`. Returns `dF/dl_t`. What [`jacobian`] and
/// [`control_matrix_derivative`](super::control_matrix_derivative) start from.
pub(super) fn equilibrium_responses(
    configuration: &Configuration<'_>,
    quantity: Quantity,
    pose: &mut ArmPose,
    scratch: &mut JacobianScratch,
    force_by_stiffness: &mut [f64],
) -> Result<f64> {
    configuration.supports(quantity, false)?;
    forward(configuration, pose)?;
    let (arm, model) = (configuration.arm, configuration.model);
    segment_responses(
        arm,
        configuration.stiffness,
        model.collisions(),
        pose,
        scratch,
    );
    Ok(length_and_force_derivatives(
        arm,
        pose,
        model.lengths(),
        scratch,
        force_by_stiffness,
    ))
}

/// Each segment's bending derivatives (`s_k`, `s_d`) and axial response (`f`, `kappa`,
/// `df/dk`) at the pose `forward` left in `pose`.
pub(super) fn segment_responses(
    arm: &ArmGeometry,
    stiffness: &[f64],
    workspace: Collisions,
    pose: &ArmPose,
    scratch: &mut JacobianScratch,
) {
    let (n, m) = (arm.n_segments(), arm.n_springs());
    for i in 0..n {
        let range = i * m..(i + 1) * m;
        let segment = &pose.segments[i];
        if segment.length <= 0.0 {
            // Closed by the tendon (lengths='exact'): pinned, nothing about it moves.
            scratch.bending_by_stiffness[range.clone()].fill(Vector2::zeros());
            scratch.bending_by_length[i] = Vector2::zeros();
            scratch.force_by_stiffness[range].fill(0.0);
            scratch.axial_force[i] = 0.0;
            scratch.axial_curvature[i] = f64::INFINITY;
            continue;
        }
        let (geometry, directions) = (&arm.segments()[i], arm.directions(i));
        scratch.bending_by_length[i] = bending_derivatives(
            &pose.sums[i],
            geometry,
            directions,
            segment,
            workspace,
            &mut scratch.bending_by_stiffness[range.clone()],
        );
        let state = SegmentState {
            sums: &pose.sums[i],
            geometry,
            ring: &stiffness[range.clone()],
            directions,
            pose: segment,
            workspace,
        };
        let (force, curvature) = axial_response(
            &state,
            &scratch.bending_by_stiffness[range.clone()],
            scratch.bending_by_length[i],
            &mut scratch.force_by_stiffness[range],
        );
        scratch.axial_force[i] = force;
        scratch.axial_curvature[i] = curvature;
    }
}

/// The pose's sensitivity to each segment's bending and length through the composed frames
/// (Eq. 5): `pose_by_bending[i]` (7 x 2) and `pose_by_length[i]` (bending included).
fn chain_through_frames(
    arm: &ArmGeometry,
    pose: &ArmPose,
    scratch: &mut JacobianScratch,
) -> Result<()> {
    let n = arm.n_segments();
    // Tip-side sums Q_i = p_i + R_i (t_i z + Q_{i+1}) and quaternion suffixes
    // S_i = q_{i+1} ... q_N, built from the tip down; the base-side products are the stored
    // frames. `t_i` is the top plate's thickness.
    let mut beyond = Vector3::zeros(); // Q_{i+1}
    let mut suffix = Quaternion::identity(); // S_i
    for i in (0..n).rev() {
        let segment = &pose.segments[i];
        let cz = segment.cos_inclination();
        // 1 - |s|^2 carries rounding of ~1e-16, so cz below ~1e-7 is a flat fold to rounding.
        if cz <= 1e-7 {
            return Err(Error::NotDifferentiable {
                segment: i + 1,
                reason: "is folded flat (inclination 90 degrees): the pose has no \
                         derivative there"
                    .into(),
            });
        }
        let (sx, sy, d) = (segment.s.x, segment.s.y, segment.length);
        let base = &pose.frames[i];
        let chord = segment.tip();
        let (rotation, thickness) = (segment.rotation(), arm.segments()[i].plate_thickness);
        let above = beyond + Vector3::new(0.0, 0.0, thickness);
        // dp/ds_a = d (e_a, -s_a / cz); dR/ds_a from Eq. 32 in s (cz = sqrt(1 - |s|^2)).
        let dp = [
            Vector3::new(d, 0.0, -d * sx / cz),
            Vector3::new(0.0, d, -d * sy / cz),
        ];
        let dr = [
            Matrix3::new(
                -4.0 * sx,
                -2.0 * sy,
                2.0 * cz - 2.0 * sx * sx / cz,
                -2.0 * sy,
                0.0,
                -2.0 * sx * sy / cz,
                -2.0 * cz + 2.0 * sx * sx / cz,
                2.0 * sx * sy / cz,
                -4.0 * sx,
            ),
            Matrix3::new(
                0.0,
                -2.0 * sx,
                -2.0 * sx * sy / cz,
                -2.0 * sx,
                -4.0 * sy,
                2.0 * cz - 2.0 * sy * sy / cz,
                2.0 * sx * sy / cz,
                -2.0 * cz + 2.0 * sy * sy / cz,
                -4.0 * sy,
            ),
        ];
        // q_i = (cz, -s_y, s_x, 0) (Eq. 12).
        let dq = [
            Quaternion::new(-sx / cz, 0.0, 1.0, 0.0),
            Quaternion::new(-sy / cz, -1.0, 0.0, 0.0),
        ];
        let mut by_bending = SMatrix::<f64, 7, 2>::zeros();
        for a in 0..2 {
            let position = base.rotation * (dp[a] + dr[a] * above);
            let turn = base.orientation * dq[a] * suffix;
            by_bending.fixed_view_mut::<3, 1>(0, a).copy_from(&position);
            by_bending[(3, a)] = turn.w;
            by_bending[(4, a)] = turn.i;
            by_bending[(5, a)] = turn.j;
            by_bending[(6, a)] = turn.k;
        }
        let mut by_length = PoseVector::zeros();
        if d > 0.0 {
            by_length
                .fixed_rows_mut::<3>(0)
                .copy_from(&(base.rotation * (chord / d)));
        }
        scratch.pose_by_length[i] = by_length + by_bending * scratch.bending_by_length[i];
        scratch.pose_by_bending[i] = by_bending;
        beyond = chord + rotation * above;
        suffix = segment.quaternion() * suffix;
    }

    Ok(())
}

/// Assemble the columns of every stiffness and the tendon, and refuse non-finite ones.
fn write_columns(arm: &ArmGeometry, scratch: &JacobianScratch, out: JacobianOut<'_>) -> Result<()> {
    let (n, m) = (arm.n_segments(), arm.n_springs());
    let columns = n * m;
    let mut write = |column: usize, value: &PoseVector| {
        for r in 0..3 {
            out.position.by_stiffness[r * columns + column] = value[r];
        }
        for r in 0..4 {
            out.quaternion.by_stiffness[r * columns + column] = value[3 + r];
        }
    };
    for j in 0..n {
        // Through the lengths: every segment's length moves with ring j.
        let mut through_lengths = PoseVector::zeros();
        for i in 0..n {
            through_lengths += scratch.pose_by_length[i] * scratch.lengths_by_stiffness[i * n + j];
        }
        for v in 0..m {
            let column = j * m + v;
            let direct = scratch.pose_by_bending[j] * scratch.bending_by_stiffness[column];
            write(
                column,
                &(through_lengths * scratch.axial_by_stiffness[column] + direct),
            );
        }
    }
    let mut by_tendon = PoseVector::zeros();
    for i in 0..n {
        by_tendon += scratch.pose_by_length[i] * scratch.lengths_by_tendon[i];
    }
    out.position
        .by_tendon
        .copy_from_slice(&by_tendon.as_slice()[..3]);
    out.quaternion
        .by_tendon
        .copy_from_slice(&by_tendon.as_slice()[3..]);
    let finite = |values: &[f64]| values.iter().all(|v| v.is_finite());
    let parts = [&out.position, &out.quaternion, &out.force];
    if !parts
        .iter()
        .all(|part| finite(part.by_stiffness) && finite(part.by_tendon))
    {
        return Err(Error::Solver(
            "the Jacobian is not representable in floating point here (a non-finite \
             derivative appeared, e.g. next to a fully folded segment)"
                .into(),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Model;
    use crate::test_support::{
        assert_free_and_limited, differentiable_away_from_kinks, hardware_arm, random_arm,
        Rng as Lcg, EVERY_MODE, FIG3, TABLE1_II,
    };

    /// Position, quaternion, tendon force and energy of one configuration.
    fn outputs(arm: &ArmGeometry, k: &[f64], l: f64, options: Model) -> SVector<f64, 9> {
        let mut pose = ArmPose::new(arm);
        forward(&Configuration::new(arm, k, l, options), &mut pose).unwrap();
        let tip = pose.tip();
        let q = tip.orientation;
        SVector::<f64, 9>::from_column_slice(&[
            tip.origin.x,
            tip.origin.y,
            tip.origin.z,
            q.w,
            q.i,
            q.j,
            q.k,
            pose.tendon_force,
            pose.energy,
        ])
    }

    /// The analytic Jacobian (position, quaternion and tendon force by every stiffness and the
    /// tendon) against central differences of `forward`, and the tendon force against
    /// `-dE/dl_t`. Returns whether a plate limit was active.
    fn check_against_central_differences(
        arm: &ArmGeometry,
        k: &[f64],
        l: f64,
        options: Model,
    ) -> bool {
        let (n, m) = (arm.n_segments(), arm.n_springs());
        let mut pose = ArmPose::new(arm);
        let mut scratch = JacobianScratch::new(arm);
        let (mut pk, mut pl, mut qk, mut ql, mut fk, mut fl) = (
            vec![0.0; 3 * n * m],
            [0.0; 3],
            vec![0.0; 4 * n * m],
            [0.0; 4],
            vec![0.0; n * m],
            [0.0; 1],
        );
        jacobian(
            &Configuration::new(arm, k, l, options),
            &mut pose,
            &mut scratch,
            JacobianOut {
                position: Sensitivity::new(&mut pk, &mut pl),
                quaternion: Sensitivity::new(&mut qk, &mut ql),
                force: Sensitivity::new(&mut fk, &mut fl),
            },
        )
        .unwrap();
        let at_limit = pose.segments.iter().any(|s| s.at_limit);
        let analytic = |r: usize, column: Option<usize>| match (r, column) {
            (0..=2, Some(c)) => pk[r * n * m + c],
            (3..=6, Some(c)) => qk[(r - 3) * n * m + c],
            (_, Some(c)) => fk[c],
            (0..=2, None) => pl[r],
            (3..=6, None) => ql[r - 3],
            (_, None) => fl[0],
        };
        let context = format!("{options:?} n={n} m={m} l={l}");
        for column in (0..n * m).map(Some).chain([None]) {
            let (up, down) = match column {
                Some(c) => {
                    let h = 1e-6 * k[c];
                    let (mut up, mut down) = (k.to_vec(), k.to_vec());
                    up[c] += h;
                    down[c] -= h;
                    (
                        outputs(arm, &up, l, options) / (2.0 * h),
                        outputs(arm, &down, l, options) / (2.0 * h),
                    )
                }
                None => {
                    let h = 1e-6 * l;
                    (
                        outputs(arm, k, l + h, options) / (2.0 * h),
                        outputs(arm, k, l - h, options) / (2.0 * h),
                    )
                }
            };
            let fd = up - down;
            let pose_scale = fd.rows(0, 7).abs().max().max(1e-3);
            for r in 0..8 {
                let scale = if r < 7 {
                    pose_scale
                } else {
                    fd[7].abs().max(1e-3 * pose.tendon_force.abs()).max(1e-9)
                };
                assert!(
                    (analytic(r, column) - fd[r]).abs() < 2e-6 * scale,
                    "{context}: column {column:?} row {r}: {} vs {}",
                    analytic(r, column),
                    fd[r]
                );
            }
            if column.is_none() {
                // The tendon force is the tension of the pose: F = -dE/dl_t.
                let tension = -fd[8];
                assert!(
                    (pose.tendon_force - tension).abs() < 1e-6 * tension.abs().max(1e-6),
                    "{context}: F = {} but -dE/dl_t = {tension}",
                    pose.tendon_force
                );
            }
        }
        at_limit
    }

    /// The plate-limit margins' gradient (what the several-segment controller keeps its
    /// distance with) against central differences of the margins `forward` gives, in every
    /// mode, on random arms, for segments off their limit.
    #[test]
    fn plate_limit_margins_match_central_differences() {
        let margins_of = |arm: &ArmGeometry, k: &[f64], l: f64, options: Model| {
            let mut pose = ArmPose::new(arm);
            forward(&Configuration::new(arm, k, l, options), &mut pose).unwrap();
            let margins: Vec<f64> = pose
                .segments
                .iter()
                .zip(arm.segments())
                .map(|(s, g)| g.max_inclination_sine(s.length) - s.s.norm())
                .collect();
            margins
        };
        for (lengths, workspace) in [
            (LengthModel::Paper, Collisions::Exact),
            (LengthModel::Paper, Collisions::None),
            (LengthModel::Exact, Collisions::Exact),
        ] {
            let options = Model::new(lengths, workspace).unwrap();
            let mut rng = Lcg(11);
            let mut checked = 0;
            for trial in 0..60 {
                let (arm, k, tendon) = random_arm(&mut rng, trial, (1.0, 3.0));
                let mut pose = ArmPose::new(&arm);
                let mut work = PositionJacobian::new(&arm);
                if position_jacobian(
                    &Configuration::new(&arm, &k, tendon, options),
                    &mut pose,
                    &mut work,
                    true,
                )
                .is_err()
                    || pose.segments.iter().any(|s| {
                        s.at_limit || s.s.norm() > 0.95 || s.s.norm() < 1e-6 || s.length <= 1e-6
                    })
                {
                    continue;
                }
                let (margins, rows) = plate_limit_margins(&arm, &pose, &work, true);
                let n = k.len();
                for column in 0..=n {
                    let (up, down, h) = if column < n {
                        let h = 1e-6 * k[column];
                        let (mut up, mut down) = (k.clone(), k.clone());
                        up[column] += h;
                        down[column] -= h;
                        (
                            margins_of(&arm, &up, tendon, options),
                            margins_of(&arm, &down, tendon, options),
                            h,
                        )
                    } else {
                        let h = 1e-6 * tendon;
                        (
                            margins_of(&arm, &k, tendon + h, options),
                            margins_of(&arm, &k, tendon - h, options),
                            h,
                        )
                    };
                    for i in 0..margins.len() {
                        let fd = (up[i] - down[i]) / (2.0 * h);
                        let scale = rows.row(i).abs().max().max(1e-6);
                        assert!(
                            (rows[(i, column)] - fd).abs() < 1e-5 * scale,
                            "{lengths:?} {workspace:?} trial {trial} segment {i} column \
                             {column}: {} vs {fd}",
                            rows[(i, column)]
                        );
                    }
                }
                checked += 1;
            }
            assert!(
                checked >= 10,
                "{lengths:?} {workspace:?}: {checked} checked"
            );
        }
    }

    #[test]
    fn jacobian_matches_central_differences_in_every_mode_free_and_at_the_limit() {
        for (lengths, workspace) in EVERY_MODE {
            let mut rng = Lcg(7);
            let options = Model::new(lengths, workspace).unwrap();
            let (mut free, mut limited, mut by_program) = (0, 0, 0);
            for trial in 0..120 {
                let (arm, k, tendon) = random_arm(&mut rng, trial, (1.0, 6.0));
                let mut pose = ArmPose::new(&arm);
                if forward(&Configuration::new(&arm, &k, tendon, options), &mut pose).is_err()
                    || !differentiable_away_from_kinks(&arm, &pose)
                {
                    continue;
                }
                by_program += usize::from(pose.solved_by_program());
                if check_against_central_differences(&arm, &k, tendon, options) {
                    limited += 1;
                } else {
                    free += 1;
                }
            }
            let mode = format!("{lengths:?} {workspace:?}");
            assert_free_and_limited(&mode, workspace, free, limited);
            if lengths == LengthModel::Exact && workspace == Collisions::Exact {
                assert!(by_program >= 5, "whole-arm program cases {by_program}");
            }
        }
    }

    #[test]
    fn paper_tendon_force_is_the_tension_not_springs_in_series() {
        // The Fig. 3 segment at 25 mm; Eq. 18's K_eq (l0 - d) is 30.48 N, the springs
        // carry K_eff (l0 - d) = -dE/dl_t (the free bending relaxes the axial stiffness).
        let (arm, k) = (hardware_arm(1), FIG3);
        let mut pose = ArmPose::new(&arm);
        forward(
            &Configuration::new(&arm, &k, 25.0, Model::paper()),
            &mut pose,
        )
        .unwrap();
        let k_eq: f64 = k.iter().sum();
        assert!((pose.series_force - k_eq * 6.0).abs() < 1e-12);
        assert!((pose.series_force - 30.48).abs() < 0.01);
        let k_eff = pose.sums[0].effective_axial_stiffness();
        assert!((pose.tendon_force - k_eff * 6.0).abs() < 1e-9 * pose.tendon_force);
        assert!(
            (pose.tendon_force - 25.82).abs() < 0.01,
            "{}",
            pose.tendon_force
        );
    }

    #[test]
    fn scaling_every_stiffness_does_not_move_the_tip() {
        let (arm, k) = (hardware_arm(3), TABLE1_II);
        let mut pk = vec![0.0; 54];
        let (mut pl, mut qk, mut ql) = ([0.0; 3], vec![0.0; 72], [0.0; 4]);
        for tendon in [80.0, 60.0, 40.0, 30.0] {
            jacobian(
                &Configuration::new(&arm, &k, tendon, Model::paper()),
                &mut ArmPose::new(&arm),
                &mut JacobianScratch::new(&arm),
                JacobianOut {
                    position: Sensitivity::new(&mut pk, &mut pl),
                    quaternion: Sensitivity::new(&mut qk, &mut ql),
                    force: Sensitivity::new(&mut [0.0; 18], &mut [0.0]),
                },
            )
            .unwrap();
            for r in 0..3 {
                let contracted: f64 = (0..18).map(|c| pk[r * 18 + c] * k[c]).sum();
                assert!(contracted.abs() < 1e-10, "{contracted}");
            }
        }
    }
}
