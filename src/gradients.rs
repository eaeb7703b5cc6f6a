//! Analytical gradients (paper Sec. IV): the control matrix `M` (Eq. 19), the tip sensitivity
//! `dxi/dK = -A^-1 M` (Eq. 26), and the whole-arm Jacobian of the end-effector pose with respect
//! to every spring stiffness and the tendon length.
//!
//! The Jacobian chains, per segment `i`, the local state `(d_i, s_i)` (length and bending) into
//! the composed frames: `P = p_1 + R_1 (p_2 + R_2 (p_3 + ...))` and `q = q_1 q_2 ... q_N`.
//! `s_i` depends on ring `i` directly and on `d_i`; every `d_i` depends on every ring's
//! `K_eq` and on the tendon through Eq. 18.

use nalgebra::{DMatrix, Matrix2, Matrix3, Quaternion, SMatrix, SVector, Vector2, Vector3};

use crate::arm::{ArmPose, ForwardOptions};
use crate::error::{Error, Result};
use crate::exact::DiscKkt;
use crate::geometry::{ArmGeometry, SegmentGeometry};
use crate::lengths::{springs_in_series_derivatives, LengthModel};
use crate::segment::{bending_scale, RingSums, SegmentPose, Workspace};

/// Position (3) and quaternion (4) stacked: the outputs the Jacobian differentiates.
type PoseVector = SVector<f64, 7>;

/// The paper's `M` (Eq. 19) of one segment at its pose: the derivative of the equilibrium
/// residual `A xi + B` with respect to each `k_v` at a fixed tip, column `v` being
/// `e_v (e_v . xi + c)` with `c = d (l0 - d) / (2R)`. Units: mm. Written row-major into
/// `out` (`2 * n_springs` values: the x row, then the y row). At the rest length with a
/// straight segment, `M = 0`: stiffness has no bending authority there.
pub fn control_matrix(
    geometry: &SegmentGeometry,
    directions: &[[f64; 2]],
    pose: &SegmentPose,
    out: &mut [f64],
) {
    let n = directions.len();
    let xi = pose.xi();
    let c = bending_scale(geometry, pose.length);
    for (v, &[ex, ey]) in directions.iter().enumerate() {
        let weight = ex * xi.x + ey * xi.y + c;
        out[v] = ex * weight;
        out[n + v] = ey * weight;
    }
}

fn inverse(a: &Matrix2<f64>) -> Matrix2<f64> {
    let det = a[(0, 0)] * a[(1, 1)] - a[(0, 1)] * a[(1, 0)];
    Matrix2::new(a[(1, 1)], -a[(0, 1)], -a[(1, 0)], a[(0, 0)]) / det
}

/// Derivatives of one segment's bending `s = xi / d` as `forward` computes it (Eq. 14, then the
/// collision limit per `workspace`): writes `ds/dk_v` at fixed length into `by_stiffness`
/// (per N/mm) and returns `ds/dd` (per mm).
///
/// Free: `s* = -beta g`, `beta = (l0 - d)/(2R)`, `g = A^-1 b`, so
/// `ds*/dk_v = -beta A^-1 e_v (1 - e_v . g)` and `ds*/dd = g / (2R)`.
/// On the limit `s = sigma(d) n`, `n = s*/|s*|`, `sigma = d/(2 R_o)`: the tip slides along the
/// boundary, `ds = sigma/|s*| (I - n n^T) ds* + n dsigma`.
pub fn bending_derivatives(
    sums: &RingSums,
    geometry: &SegmentGeometry,
    directions: &[[f64; 2]],
    pose: &SegmentPose,
    workspace: Workspace,
    by_stiffness: &mut [Vector2<f64>],
) -> Vector2<f64> {
    let a_inv = inverse(&sums.a);
    let g = a_inv * sums.b;
    let beta = (geometry.rest_length - pose.length) / (2.0 * geometry.spring_radius);
    let by_length_free = g / (2.0 * geometry.spring_radius);
    for (slot, &[ex, ey]) in by_stiffness.iter_mut().zip(directions) {
        let e = Vector2::new(ex, ey);
        *slot = -beta * (1.0 - e.dot(&g)) * (a_inv * e);
    }
    if !pose.at_limit || workspace == Workspace::None {
        return by_length_free;
    }
    if workspace == Workspace::Exact {
        return disc_boundary_derivatives(sums, geometry, directions, pose, by_stiffness);
    }
    let free = -beta * g;
    let free_norm = free.norm();
    let n = free / free_norm;
    let sigma = pose.s.norm();
    let tangent = (Matrix2::identity() - n * n.transpose()) * (sigma / free_norm);
    for slot in by_stiffness.iter_mut() {
        *slot = tangent * *slot;
    }
    // sigma = min(d / (2 R_o), 1): it grows with d until the cap.
    let sigma_by_length = if pose.length < 2.0 * geometry.plate_radius {
        1.0 / (2.0 * geometry.plate_radius)
    } else {
        0.0
    };
    tangent * by_length_free + n * sigma_by_length
}

/// `ds/dk_v` and `ds/dd` of the energy minimum on the disc's boundary (`workspace='exact'`
/// with the limit active), by implicit differentiation of its optimality conditions
/// `(H + mu I) s = -g`, `s . s = sigma^2` with `H = 4 R^2 A`, `g = 2 R (l0 - d) b`:
/// `[H + mu I, s; s^T, 0] [ds; dmu] = [-dg - dH s; sigma dsigma]`.
fn disc_boundary_derivatives(
    sums: &RingSums,
    geometry: &SegmentGeometry,
    directions: &[[f64; 2]],
    pose: &SegmentPose,
    by_stiffness: &mut [Vector2<f64>],
) -> Vector2<f64> {
    let kkt = DiscKkt::new(sums, geometry, pose);
    let (r, u) = (geometry.spring_radius, geometry.rest_length - pose.length);
    for (slot, &[ex, ey]) in by_stiffness.iter_mut().zip(directions) {
        let e = Vector2::new(ex, ey);
        *slot = kkt
            .solve(-e * (2.0 * r * (u + 2.0 * r * e.dot(&pose.s))), 0.0)
            .0;
    }
    kkt.by_length(sums, geometry, pose).0
}

/// Working memory of [`ArmGeometry::jacobian`], allocated once per batch chunk.
#[derive(Debug, Clone)]
pub struct JacobianScratch {
    /// `ds_i/dk_{i,v}` at fixed length, segment-major.
    bending_by_stiffness: Vec<Vector2<f64>>,
    /// `ds_i/dd_i`.
    bending_by_length: Vec<Vector2<f64>>,
    /// `dd_i/dK_j`, row-major `n x n`.
    lengths_by_stiffness: Vec<f64>,
    /// `dd_i/dl_t`.
    lengths_by_tendon: Vec<f64>,
    /// `dK_i/dk_{i,v}` of each segment's axial stiffness in the length model: 1 for `K_eq`
    /// (Eq. 17), `(1 - e_v . A^-1 b)^2` for `K_eff`.
    axial_by_stiffness: Vec<f64>,
    /// Effect on the pose of each segment's bending coordinates (7 x 2).
    pose_by_bending: Vec<SMatrix<f64, 7, 2>>,
    /// Total effect on the pose of each segment's length, bending included.
    pose_by_length: Vec<PoseVector>,
}

/// Where [`ArmGeometry::jacobian`] writes; each slice row-major as documented.
pub struct JacobianOut<'a> {
    /// `dP/dk`: `3 x (n_segments * n_springs)`, mm per N/mm.
    pub position_by_stiffness: &'a mut [f64],
    /// `dP/dl_t`: 3, dimensionless.
    pub position_by_tendon: &'a mut [f64],
    /// `dq/dk`: `4 x (n_segments * n_springs)`, per N/mm.
    pub quaternion_by_stiffness: &'a mut [f64],
    /// `dq/dl_t`: 4, per mm.
    pub quaternion_by_tendon: &'a mut [f64],
}

/// Reusable memory of [`ArmGeometry::position_jacobian`].
#[derive(Debug, Clone)]
pub struct PositionJacobian {
    scratch: JacobianScratch,
    by_stiffness: Vec<f64>,
    quaternion_by_stiffness: Vec<f64>,
}

impl ArmGeometry {
    pub fn new_position_jacobian(&self) -> PositionJacobian {
        PositionJacobian {
            scratch: self.new_jacobian_scratch(),
            by_stiffness: vec![0.0; 3 * self.n_stiffness()],
            quaternion_by_stiffness: vec![0.0; 4 * self.n_stiffness()],
        }
    }

    /// The end-effector position's Jacobian as a `3 x (n_stiffness [+ 1])` matrix: `dP/dk`,
    /// then `dP/dl_t` as a last column when `with_tendon`. The pose is left in `pose`. What
    /// the controller and the whole-arm stiffness solve step with.
    pub fn position_jacobian(
        &self,
        stiffness: &[f64],
        tendon_length: f64,
        options: ForwardOptions,
        pose: &mut ArmPose,
        work: &mut PositionJacobian,
        with_tendon: bool,
    ) -> Result<DMatrix<f64>> {
        let (mut by_tendon, mut quaternion_by_tendon) = ([0.0; 3], [0.0; 4]);
        self.jacobian(
            stiffness,
            tendon_length,
            options,
            pose,
            &mut work.scratch,
            JacobianOut {
                position_by_stiffness: &mut work.by_stiffness,
                position_by_tendon: &mut by_tendon,
                quaternion_by_stiffness: &mut work.quaternion_by_stiffness,
                quaternion_by_tendon: &mut quaternion_by_tendon,
            },
        )?;
        let n = self.n_stiffness();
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

    /// Derivatives of the tendon force `F` (N) of the pose last solved into `pose`: writes
    /// `dF/dk` (N per N/mm, `n_segments * n_springs`) and returns `dF/dl_t` (N/mm). From
    /// `F = (sum l0 - l_t) / C`, `C = sum_j 1/K_j`: `dF/dK_j = F / (C K_j^2)`, `dF/dl_t = -1/C`,
    /// with `K_j` the length model's axial stiffness. Zero when the tendon is slack.
    pub fn tendon_force_derivatives(
        &self,
        pose: &ArmPose,
        lengths: LengthModel,
        by_stiffness: &mut [f64],
    ) -> Result<f64> {
        if pose.solved_by_program() {
            return Err(Error::Unsupported(
                "tendon-force derivatives with lengths='exact' where a plate-collision limit \
                 binds or a length reaches zero are not implemented yet"
                    .into(),
            ));
        }
        let axial = pose.axial_stiffness();
        if pose.tendon_force <= 0.0 {
            by_stiffness.fill(0.0);
            return Ok(0.0);
        }
        let m = self.n_springs();
        let compliance: f64 = axial.iter().map(|k| 1.0 / k).sum();
        for (i, ring) in by_stiffness.chunks_exact_mut(m).enumerate() {
            let by_axial = pose.tendon_force / (compliance * axial[i] * axial[i]);
            let g = pose.sums[i].a_inverse_b();
            for (slot, &[ex, ey]) in ring.iter_mut().zip(self.directions()) {
                let factor = match lengths {
                    LengthModel::Paper => 1.0,
                    LengthModel::Exact => (1.0 - (ex * g.x + ey * g.y)).powi(2),
                };
                *slot = by_axial * factor;
            }
        }
        Ok(-1.0 / compliance)
    }

    pub fn new_jacobian_scratch(&self) -> JacobianScratch {
        let n = self.n_segments();
        JacobianScratch {
            bending_by_stiffness: vec![Vector2::zeros(); self.n_stiffness()],
            bending_by_length: vec![Vector2::zeros(); n],
            lengths_by_stiffness: vec![0.0; n * n],
            lengths_by_tendon: vec![0.0; n],
            axial_by_stiffness: vec![1.0; self.n_stiffness()],
            pose_by_bending: vec![SMatrix::zeros(); n],
            pose_by_length: vec![PoseVector::zeros(); n],
        }
    }

    /// Forward kinematics and the analytical Jacobian of the end-effector position and
    /// quaternion with respect to every stiffness and the tendon length, in one pass.
    pub fn jacobian(
        &self,
        stiffness: &[f64],
        tendon_length: f64,
        options: ForwardOptions,
        pose: &mut ArmPose,
        scratch: &mut JacobianScratch,
        out: JacobianOut<'_>,
    ) -> Result<()> {
        self.forward(stiffness, tendon_length, options, pose)?;
        if pose.solved_by_program() {
            return Err(Error::Unsupported(
                "jacobian with lengths='exact' where a plate-collision limit binds or a segment \
                 length reaches zero (the whole-arm program) is not implemented yet"
                    .into(),
            ));
        }
        let (n, m) = (self.n_segments(), self.n_springs());
        let directions = self.directions();
        for i in 0..n {
            let factors = &mut scratch.axial_by_stiffness[i * m..(i + 1) * m];
            match options.lengths {
                LengthModel::Paper => factors.fill(1.0),
                LengthModel::Exact => {
                    // dK_eff/dk_v = 1 - 2 e_v.g + (e_v.g)^2 with g = A^-1 b.
                    let g = pose.sums[i].a_inverse_b();
                    for (factor, &[ex, ey]) in factors.iter_mut().zip(directions) {
                        let t = 1.0 - (ex * g.x + ey * g.y);
                        *factor = t * t;
                    }
                }
            }
        }

        springs_in_series_derivatives(
            pose.axial_stiffness(),
            pose.tendon_force,
            &mut scratch.lengths_by_stiffness,
            &mut scratch.lengths_by_tendon,
        );
        for i in 0..n {
            scratch.bending_by_length[i] = bending_derivatives(
                &pose.sums[i],
                &self.segments()[i],
                directions,
                &pose.segments[i],
                options.workspace,
                &mut scratch.bending_by_stiffness[i * m..(i + 1) * m],
            );
        }

        // Tip-side sums Q_i = p_i + R_i Q_{i+1} and quaternion suffixes S_i = q_{i+1} ... q_N,
        // built from the tip down; the base-side products are the stored frames.
        let mut beyond = Vector3::zeros(); // Q_{i+1}
        let mut suffix = Quaternion::identity(); // S_i
        for i in (0..n).rev() {
            let segment = &pose.segments[i];
            let cz = segment.cos_inclination();
            if cz <= 1e-12 {
                return Err(Error::InvalidArgument {
                    argument: "jacobian",
                    message: format!(
                        "segment {} is folded flat (inclination 90 degrees): the pose is not \
                         differentiable there",
                        i + 1
                    ),
                });
            }
            let (sx, sy, d) = (segment.s.x, segment.s.y, segment.length);
            let base = &pose.frames[i];
            let tip = segment.tip();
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
                let position = base.rotation * (dp[a] + dr[a] * beyond);
                let turn = base.orientation * dq[a] * suffix;
                by_bending.fixed_view_mut::<3, 1>(0, a).copy_from(&position);
                by_bending[(3, a)] = turn.w;
                by_bending[(4, a)] = turn.i;
                by_bending[(5, a)] = turn.j;
                by_bending[(6, a)] = turn.k;
            }
            let mut by_length = PoseVector::zeros();
            by_length
                .fixed_rows_mut::<3>(0)
                .copy_from(&(base.rotation * (tip / d)));
            scratch.pose_by_length[i] = by_length + by_bending * scratch.bending_by_length[i];
            scratch.pose_by_bending[i] = by_bending;
            beyond = tip + segment.rotation() * beyond;
            suffix = segment.quaternion() * suffix;
        }

        let columns = n * m;
        let mut write = |column: usize, value: &PoseVector| {
            for r in 0..3 {
                out.position_by_stiffness[r * columns + column] = value[r];
            }
            for r in 0..4 {
                out.quaternion_by_stiffness[r * columns + column] = value[3 + r];
            }
        };
        for j in 0..n {
            // Through the lengths: every segment's length moves with ring j's K_eq.
            let mut through_lengths = PoseVector::zeros();
            for i in 0..n {
                through_lengths +=
                    scratch.pose_by_length[i] * scratch.lengths_by_stiffness[i * n + j];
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
        out.position_by_tendon
            .copy_from_slice(&by_tendon.as_slice()[..3]);
        out.quaternion_by_tendon
            .copy_from_slice(&by_tendon.as_slice()[3..]);
        let finite = |values: &[f64]| values.iter().all(|v| v.is_finite());
        if !(finite(out.position_by_stiffness)
            && finite(out.position_by_tendon)
            && finite(out.quaternion_by_stiffness)
            && finite(out.quaternion_by_tendon))
        {
            return Err(Error::Solver(
                "the Jacobian is not representable in floating point here (a non-finite \
                 derivative appeared, e.g. next to a fully folded segment)"
                    .into(),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small deterministic generator, so the core's tests need no extra crates.
    struct Lcg(u64);
    impl Lcg {
        fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
        }
    }

    fn pose_vector(arm: &ArmGeometry, k: &[f64], l: f64, options: ForwardOptions) -> PoseVector {
        let mut pose = arm.new_pose();
        arm.forward(k, l, options, &mut pose).unwrap();
        let tip = pose.tip();
        let q = tip.orientation;
        PoseVector::from_column_slice(&[
            tip.origin.x,
            tip.origin.y,
            tip.origin.z,
            q.w,
            q.i,
            q.j,
            q.k,
        ])
    }

    fn check_against_central_differences(
        arm: &ArmGeometry,
        k: &[f64],
        l: f64,
        options: ForwardOptions,
    ) -> bool {
        let (n, m) = (arm.n_segments(), arm.n_springs());
        let mut pose = arm.new_pose();
        let mut scratch = arm.new_jacobian_scratch();
        let (mut pk, mut pl, mut qk, mut ql) = (
            vec![0.0; 3 * n * m],
            [0.0; 3],
            vec![0.0; 4 * n * m],
            [0.0; 4],
        );
        arm.jacobian(
            k,
            l,
            options,
            &mut pose,
            &mut scratch,
            JacobianOut {
                position_by_stiffness: &mut pk,
                position_by_tendon: &mut pl,
                quaternion_by_stiffness: &mut qk,
                quaternion_by_tendon: &mut ql,
            },
        )
        .unwrap();
        let at_limit = pose.segments.iter().any(|s| s.at_limit);
        for column in 0..n * m {
            let h = 1e-6 * k[column];
            let (mut up, mut down) = (k.to_vec(), k.to_vec());
            up[column] += h;
            down[column] -= h;
            let fd = (pose_vector(arm, &up, l, options) - pose_vector(arm, &down, l, options))
                / (2.0 * h);
            for r in 0..7 {
                let analytic = if r < 3 {
                    pk[r * n * m + column]
                } else {
                    qk[(r - 3) * n * m + column]
                };
                let scale = fd.abs().max().max(1e-3);
                assert!(
                    (analytic - fd[r]).abs() < 1e-6 * scale,
                    "column {column} row {r}: {analytic} vs {}",
                    fd[r]
                );
            }
        }
        let h = 1e-6 * l;
        let fd =
            (pose_vector(arm, k, l + h, options) - pose_vector(arm, k, l - h, options)) / (2.0 * h);
        for r in 0..7 {
            let analytic = if r < 3 { pl[r] } else { ql[r - 3] };
            assert!(
                (analytic - fd[r]).abs() < 1e-6 * fd.abs().max().max(1e-3),
                "tendon row {r}"
            );
        }
        at_limit
    }

    #[test]
    fn jacobian_matches_central_differences_free_and_at_the_limit() {
        let mut rng = Lcg(7);
        let (mut free, mut limited) = (0, 0);
        for trial in 0..60 {
            let n = 1 + trial % 4;
            let m = [3, 4, 6, 8][trial % 4];
            let rest: Vec<f64> = (0..n).map(|_| rng.uniform(10.0, 40.0)).collect();
            let radius: Vec<f64> = (0..n).map(|_| rng.uniform(3.0, 20.0)).collect();
            let plate: Vec<f64> = radius.iter().map(|r| r * rng.uniform(1.0, 6.0)).collect();
            let arm = ArmGeometry::new(m, &rest, &radius, &plate).unwrap();
            let k: Vec<f64> = (0..n * m).map(|_| rng.uniform(0.3, 2.0)).collect();
            let tendon = rest.iter().sum::<f64>() * rng.uniform(0.6, 0.95);
            if arm
                .forward(&k, tendon, ForwardOptions::default(), &mut arm.new_pose())
                .is_err()
            {
                continue;
            }
            if check_against_central_differences(&arm, &k, tendon, ForwardOptions::default()) {
                limited += 1;
            } else {
                free += 1;
            }
        }
        assert!(
            free >= 10 && limited >= 10,
            "free {free}, at limit {limited}"
        );
    }

    #[test]
    fn jacobian_of_the_exact_modes_matches_central_differences() {
        let mut rng = Lcg(11);
        let modes = [
            (LengthModel::Paper, Workspace::Exact),
            (LengthModel::Exact, Workspace::None),
            (LengthModel::Exact, Workspace::Exact),
        ];
        for (lengths, workspace) in modes {
            let options = ForwardOptions { lengths, workspace };
            let (mut free, mut limited) = (0, 0);
            for trial in 0..80 {
                let n = 1 + trial % 4;
                let m = [3, 4, 6, 8][trial % 4];
                let rest: Vec<f64> = (0..n).map(|_| rng.uniform(10.0, 40.0)).collect();
                let radius: Vec<f64> = (0..n).map(|_| rng.uniform(3.0, 20.0)).collect();
                let plate: Vec<f64> = radius.iter().map(|r| r * rng.uniform(1.0, 6.0)).collect();
                let arm = ArmGeometry::new(m, &rest, &radius, &plate).unwrap();
                let k: Vec<f64> = (0..n * m).map(|_| rng.uniform(0.3, 2.0)).collect();
                let tendon = rest.iter().sum::<f64>() * rng.uniform(0.6, 0.95);
                let mut pose = arm.new_pose();
                if arm.forward(&k, tendon, options, &mut pose).is_err() || pose.solved_by_program()
                {
                    continue;
                }
                if check_against_central_differences(&arm, &k, tendon, options) {
                    limited += 1;
                } else {
                    free += 1;
                }
            }
            assert!(free >= 5, "{lengths:?} {workspace:?}: free {free}");
            if workspace == Workspace::Exact && lengths == LengthModel::Paper {
                assert!(limited >= 5, "at the limit {limited}");
            }
        }
    }

    #[test]
    fn control_matrix_is_the_residual_derivative_and_gives_eq26() {
        let arm = ArmGeometry::new(6, &[31.0], &[25.0], &[63.0]).unwrap();
        let k = [1.93, 0.83, 0.62, 0.50, 0.60, 0.60];
        let mut pose = arm.new_pose();
        let options = ForwardOptions {
            workspace: Workspace::None,
            ..Default::default()
        };
        arm.forward(&k, 24.0, options, &mut pose).unwrap();
        let geometry = &arm.segments()[0];
        let segment = pose.segments[0];
        let mut m = [0.0; 12];
        control_matrix(geometry, arm.directions(), &segment, &mut m);
        // Residual A xi + B at the fixed tip, differentiated by each k_v numerically.
        let residual = |k: &[f64]| {
            let sums = RingSums::new(k, arm.directions());
            let (a, b) = crate::segment::equilibrium_matrices(&sums, geometry, 24.0);
            a * segment.xi() + b
        };
        for v in 0..6 {
            let (mut up, mut down) = (k, k);
            up[v] += 1e-6;
            down[v] -= 1e-6;
            let fd = (residual(&up) - residual(&down)) / 2e-6;
            assert!((fd.x - m[v]).abs() < 1e-7 && (fd.y - m[6 + v]).abs() < 1e-7);
        }
        // Eq. 26: dxi/dK = -A^-1 M equals d * ds/dk from the bending derivatives.
        let mut by_k = [Vector2::zeros(); 6];
        bending_derivatives(
            &pose.sums[0],
            geometry,
            arm.directions(),
            &segment,
            Workspace::None,
            &mut by_k,
        );
        let a_inv = inverse(&pose.sums[0].a);
        for v in 0..6 {
            let eq26 = -(a_inv * Vector2::new(m[v], m[6 + v]));
            assert!((eq26 - by_k[v] * 24.0).norm() < 1e-12);
        }
        // Rest length: no bending authority.
        arm.forward(&k, 31.0, options, &mut pose).unwrap();
        control_matrix(geometry, arm.directions(), &pose.segments[0], &mut m);
        assert!(m.iter().all(|&v| v == 0.0));
    }

    #[test]
    fn scaling_every_stiffness_does_not_move_the_tip() {
        let arm = ArmGeometry::new(6, &[31.0; 3], &[25.0; 3], &[63.0; 3]).unwrap();
        let k = [
            1.62, 1.60, 1.60, 0.58, 0.52, 0.52, 2.08, 1.83, 2.35, 1.94, 2.19, 1.86, 1.02, 1.37,
            1.41, 1.42, 1.41, 1.27,
        ];
        let mut pk = vec![0.0; 54];
        let (mut pl, mut qk, mut ql) = ([0.0; 3], vec![0.0; 72], [0.0; 4]);
        for tendon in [80.0, 60.0, 40.0, 30.0] {
            arm.jacobian(
                &k,
                tendon,
                ForwardOptions::default(),
                &mut arm.new_pose(),
                &mut arm.new_jacobian_scratch(),
                JacobianOut {
                    position_by_stiffness: &mut pk,
                    position_by_tendon: &mut pl,
                    quaternion_by_stiffness: &mut qk,
                    quaternion_by_tendon: &mut ql,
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
