//! The total derivative of every segment's control matrix `M` (Eq. 19) at equilibrium in its
//! own ring, `dM_i/dk_{i,w}`: through the bending at a fixed length and through the length
//! (Eq. 18, or the exact axial balance), from the Jacobian's per-segment responses.

use super::jacobian::{equilibrium_responses, PositionJacobian};
use crate::error::Result;
use crate::kinematics::ArmPose;
use crate::model::{Configuration, Quantity};

/// The total derivative of every segment's `M` (Eq. 19) at equilibrium with respect to its
/// own ring, `dM_i/dk_{i,w}`, written row-major `n_segments x 2 x n_springs x n_springs`
/// (segment, row of `M`, its column `v`, the spring `w` moved), mm per N/mm. The pose is
/// left in `pose`.
///
/// Column `v` of `M` is `e_v (e_v . xi + c(d))` with `xi = d s` and
/// `c(d) = d (l0 - d) / (2R)`; moving `k_w` moves the bending at a fixed length
/// (`ds/dk_w`, the slide along the limit where it is active) and the segment's length
/// (`dd/dk_w`, through Eq. 18 or the exact axial balance; the other rings and the tendon
/// held), so `dM_v/dk_w = e_v (e_v . (d ds/dk_w + (s + d ds/dd) dd/dk_w) + c'(d) dd/dk_w)`
/// with `c'(d) = (l0 - 2d) / (2R)`. A closed segment is pinned: zero.
pub fn control_matrix_derivative(
    configuration: &Configuration<'_>,
    pose: &mut ArmPose,
    work: &mut PositionJacobian,
    out: &mut [f64],
) -> Result<()> {
    let scratch = &mut work.scratch;
    equilibrium_responses(
        configuration,
        Quantity::ControlMatrixDerivative,
        pose,
        scratch,
        &mut work.force_by_stiffness,
    )?;
    let arm = configuration.arm;
    let (n, m) = (arm.n_segments(), arm.n_springs());
    for (i, block) in out.chunks_exact_mut(2 * m * m).enumerate() {
        let segment = &pose.segments[i];
        if segment.length <= 0.0 {
            block.fill(0.0);
            continue;
        }
        let geometry = &arm.segments()[i];
        let d = segment.length;
        let scale_slope = (geometry.rest_length - 2.0 * d) / (2.0 * geometry.spring_radius);
        let xi_by_length = segment.s + d * scratch.bending_by_length[i];
        let own_length = scratch.lengths_by_stiffness[i * n + i];
        let directions = arm.directions(i);
        for w in 0..m {
            let column = i * m + w;
            let length_by_spring = own_length * scratch.axial_by_stiffness[column];
            let xi_by_spring =
                d * scratch.bending_by_stiffness[column] + xi_by_length * length_by_spring;
            for (v, &[ex, ey]) in directions.iter().enumerate() {
                let weight =
                    ex * xi_by_spring.x + ey * xi_by_spring.y + scale_slope * length_by_spring;
                block[v * m + w] = ex * weight;
                block[m * m + v * m + w] = ey * weight;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::segment::control_matrix;
    use super::*;
    use crate::kinematics::forward;
    use crate::model::{ArmGeometry, Model};
    use crate::test_support::{
        assert_free_and_limited, differentiable_away_from_kinks, random_arm, Rng as Lcg, EVERY_MODE,
    };

    /// Every segment's `M` (Eq. 19) at the pose of `(k, l)`, row-major `n x 2 x m`.
    fn control_matrices(arm: &ArmGeometry, k: &[f64], l: f64, options: Model) -> Vec<f64> {
        let (n, m) = (arm.n_segments(), arm.n_springs());
        let mut pose = ArmPose::new(arm);
        forward(&Configuration::new(arm, k, l, options), &mut pose).unwrap();
        let mut out = vec![0.0; n * 2 * m];
        for (i, block) in out.chunks_exact_mut(2 * m).enumerate() {
            control_matrix(
                &arm.segments()[i],
                arm.directions(i),
                &pose.segments[i],
                block,
            );
        }
        out
    }

    #[test]
    fn control_matrix_derivative_matches_central_differences_free_and_at_the_limit() {
        for (lengths, workspace) in EVERY_MODE {
            let mut rng = Lcg(23);
            let options = Model::new(lengths, workspace).unwrap();
            let (mut free, mut limited) = (0, 0);
            for trial in 0..120 {
                let (arm, k, tendon) = random_arm(&mut rng, trial, (1.0, 6.0));
                let (n, m) = (arm.n_segments(), arm.n_springs());
                let mut pose = ArmPose::new(&arm);
                let mut work = PositionJacobian::new(&arm);
                let mut derivative = vec![0.0; n * 2 * m * m];
                if control_matrix_derivative(
                    &Configuration::new(&arm, &k, tendon, options),
                    &mut pose,
                    &mut work,
                    &mut derivative,
                )
                .is_err()
                    || !differentiable_away_from_kinks(&arm, &pose)
                {
                    continue;
                }
                for i in 0..n {
                    for w in 0..m {
                        let column = i * m + w;
                        let h = 1e-6 * k[column];
                        let (mut up, mut down) = (k.clone(), k.clone());
                        up[column] += h;
                        down[column] -= h;
                        let (hi, lo) = (
                            control_matrices(&arm, &up, tendon, options),
                            control_matrices(&arm, &down, tendon, options),
                        );
                        let block = i * 2 * m;
                        let scale = hi[block..block + 2 * m]
                            .iter()
                            .fold(1e-3, |a: f64, x| a.max(x.abs()))
                            / k[column];
                        for row in 0..2 {
                            for v in 0..m {
                                let at = block + row * m + v;
                                let numeric = (hi[at] - lo[at]) / (2.0 * h);
                                let analytic = derivative[i * 2 * m * m + row * m * m + v * m + w];
                                assert!(
                                    (analytic - numeric).abs() <= 1e-6 * scale,
                                    "{lengths:?} {workspace:?} trial {trial}: segment {i} \
                                     row {row} column {v} spring {w}: {analytic} vs {numeric}"
                                );
                            }
                        }
                    }
                }
                if pose.segments.iter().any(|s| s.at_limit) {
                    limited += 1;
                } else {
                    free += 1;
                }
            }
            let mode = format!("{lengths:?} {workspace:?}");
            assert_free_and_limited(&mode, workspace, free, limited);
        }
    }
}
