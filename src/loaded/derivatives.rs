//! The loaded equilibrium's derivatives: the tip's compliance and stiffness and the Jacobian
//! in every stiffness and the tendon length, by the implicit function theorem on its
//! stationarity with the active set kept.

use nalgebra::{Cholesky, DMatrix, DVector, Matrix3, Vector3};

use super::problem::{
    compression, length_rows, Coordinates, LoadedEquilibrium, LoadedProblem, SegmentJets,
    TendonHold,
};
use crate::error::{Error, Result};
use crate::jet::Jet;

/// The equilibrium's derivatives (implicit differentiation of its stationarity with the
/// active set kept): row-major blocks as `crate::derivatives::JacobianOut` lays them out.
pub struct LoadedDerivatives {
    /// `dP/dk`, `3 x n_stiffness`, mm per N/mm.
    pub position_by_stiffness: Vec<f64>,
    /// `dP/dl_t`, dimensionless.
    pub position_by_tendon: Vector3<f64>,
    /// `dq/dk`, `4 x n_stiffness`, per N/mm.
    pub quaternion_by_stiffness: Vec<f64>,
    /// `dq/dl_t`, per mm.
    pub quaternion_by_tendon: [f64; 4],
    /// `dF/dk` of the tendon force, N per N/mm.
    pub force_by_stiffness: Vec<f64>,
    /// `dF/dl_t`, N/mm.
    pub force_by_tendon: f64,
    /// `dP/dF_tip`, mm/N: the tip compliance with the tendon's length held (the same as
    /// [`LoadedEquilibrium::tip_compliance`], from this one factorisation).
    pub position_by_tip_force: Matrix3<f64>,
    /// `dq/dF_tip` (4 x 3, row-major), per N: the tip's turn under an extra tip force, the
    /// tendon's length held (what turning a tip load's direction does to the orientation).
    pub quaternion_by_tip_force: [f64; 12],
    /// `dF/dF_tip`, dimensionless (N per N): how an extra tip force changes the tendon force.
    pub force_by_tip_force: [f64; 3],
}

impl LoadedProblem<'_> {
    /// `dq_tip/dz` (4 x coordinates): the product of the segments' quaternions (Eq. 5),
    /// differentiated factor by factor.
    fn quaternion_jacobian(&self, coordinates: &[Coordinates]) -> nalgebra::Matrix4xX<f64> {
        use nalgebra::Quaternion;
        let n = coordinates.len();
        let jets: Vec<SegmentJets> = (0..n)
            .map(|i| self.segment_jets(i, &coordinates[i]))
            .collect();
        let value = |q: &[Jet; 4]| Quaternion::new(q[0].value, q[1].value, q[2].value, q[3].value);
        let mut prefix = vec![Quaternion::identity(); n + 1];
        for i in 0..n {
            prefix[i + 1] = prefix[i] * value(&jets[i].quaternion);
        }
        let mut suffix = vec![Quaternion::identity(); n + 1];
        for i in (0..n).rev() {
            suffix[i] = value(&jets[i].quaternion) * suffix[i + 1];
        }
        let total: usize = coordinates.iter().map(|c| c.dim()).sum();
        let mut jacobian = nalgebra::Matrix4xX::zeros(total);
        let mut start = 0;
        for (i, jet) in jets.iter().enumerate() {
            for a in 0..coordinates[i].dim() {
                let q = &jet.quaternion;
                let derivative = Quaternion::new(
                    q[0].gradient[a],
                    q[1].gradient[a],
                    q[2].gradient[a],
                    q[3].gradient[a],
                );
                let d = prefix[i] * derivative * suffix[i + 1];
                jacobian.set_column(start + a, &nalgebra::Vector4::new(d.w, d.i, d.j, d.k));
            }
            start += coordinates[i].dim();
        }
        jacobian
    }

    /// The stationarity's partial derivative in each stiffness into the first
    /// `n_stiffness` columns of `partial`: `d(grad Phi)/dk_v = f(delta_v) grad delta_v`.
    pub(super) fn stiffness_partials(
        &self,
        coordinates: &[Coordinates],
        partial: &mut DMatrix<f64>,
    ) {
        let m = self.arm.n_springs();
        let mut start = 0;
        for (i, c) in coordinates.iter().enumerate() {
            let geometry = &self.arm.segments()[i];
            let (sx, sy, d) = self.bending_jets(i, c);
            for (v, &[ex, ey]) in self.arm.directions(i).iter().enumerate() {
                let delta = compression(geometry, [ex, ey], sx, sy, d);
                let force = self.arm.law(i).evaluate(delta.value).0;
                for a in 0..c.dim() {
                    partial[(start + a, i * m + v)] = force * delta.gradient[a];
                }
            }
            start += c.dim();
        }
    }

    /// The derivatives of the tip pose and the tendon force at `equilibrium` (this problem's
    /// solution) in every stiffness and the tendon length: `dz = -Z (Z^T H Z)^-1 Z^T dg`
    /// with `dg` the stationarity's partial derivative (`f(delta_v) ddelta_v/dz` for `k_v`;
    /// a taut tendon's length moves the eliminated length).
    pub fn derivatives(&self, equilibrium: &LoadedEquilibrium) -> Result<LoadedDerivatives> {
        let coordinates = &equilibrium.coordinates;
        let here = &equilibrium.evaluation;
        let taut = equilibrium.tendon_taut;
        let basis = Self::null_space(coordinates, taut);
        let reduced = basis.transpose() * &here.hessian * &basis;
        let factor = equilibrium.definite(reduced)?;
        let total = here.gradient.len();
        let n_stiffness = self.arm.n_stiffness();
        // Columns: every stiffness, the tendon length, then the tip force's three components
        // (the load's work -F.P makes its partial -J_tip^T).
        let mut partial = DMatrix::zeros(total, n_stiffness + 4);
        for c in 0..3 {
            for row in 0..total {
                partial[(row, n_stiffness + 1 + c)] = -here.tip_jacobian[(c, row)];
            }
        }
        self.stiffness_partials(coordinates, &mut partial);
        let mut step = -&basis * factor.solve(&(basis.transpose() * &partial));
        let lengths = length_rows(coordinates);
        if taut {
            // z = z_p + Z w with the last open length taking l_t:
            // dz/dl_t = e_last - Z (..) Z^T H e_last.
            let last = *lengths.last().expect("a taut tendon has an open segment");
            let mut particular = DVector::zeros(total);
            particular[last] = 1.0;
            let correction =
                &basis * factor.solve(&(basis.transpose() * (&here.hessian * &particular)));
            step.set_column(n_stiffness, &(particular - correction));
        }
        let position = &here.tip_jacobian * &step;
        let compliance = Matrix3::from_fn(|r, c| position[(r, n_stiffness + 1 + c)]);
        let orientation = self.quaternion_jacobian(coordinates) * &step;
        // T = -mean over lengths of dPhi/dd: differentiate the stationarity's length rows.
        let mut force = vec![0.0; n_stiffness + 4];
        if taut {
            let change = &here.hessian * &step + &partial;
            for (column, slot) in force.iter_mut().enumerate() {
                *slot = -lengths
                    .iter()
                    .map(|&row| change[(row, column)])
                    .sum::<f64>()
                    / lengths.len() as f64;
            }
        }
        let row_major = |matrix: &DMatrix<f64>, rows: usize| -> Vec<f64> {
            (0..rows)
                .flat_map(|r| (0..n_stiffness).map(move |k| (r, k)))
                .map(|(r, k)| matrix[(r, k)])
                .collect()
        };
        let mut quaternion_by_tip_force = [0.0; 12];
        for (index, slot) in quaternion_by_tip_force.iter_mut().enumerate() {
            *slot = orientation[(index / 3, n_stiffness + 1 + index % 3)];
        }
        let position = DMatrix::from_fn(3, n_stiffness + 1, |r, k| position[(r, k)]);
        let orientation = DMatrix::from_fn(4, n_stiffness + 1, |r, k| orientation[(r, k)]);
        Ok(LoadedDerivatives {
            position_by_stiffness: row_major(&position, 3),
            position_by_tendon: Vector3::from_fn(|r, _| position[(r, n_stiffness)]),
            position_by_tip_force: (compliance + compliance.transpose()) * 0.5,
            quaternion_by_stiffness: row_major(&orientation, 4),
            quaternion_by_tendon: [0, 1, 2, 3].map(|r| orientation[(r, n_stiffness)]),
            force_by_stiffness: force[..n_stiffness].to_vec(),
            force_by_tendon: force[n_stiffness],
            quaternion_by_tip_force,
            force_by_tip_force: [0, 1, 2].map(|c| force[n_stiffness + 1 + c]),
        })
    }
}

impl LoadedEquilibrium {
    /// `dP_tip / dF` (mm/N, 3x3, symmetric positive semi-definite): the tip's compliance to a
    /// small extra tip force at this equilibrium, by the implicit function theorem on the
    /// stationarity conditions with the active constraints kept (a limited segment stays on
    /// its limit). With `TendonHold::Length` a taut tendon keeps its length.
    ///
    /// An error where the equilibrium is neutral in some direction (the compliance is
    /// unbounded), or, with `TendonHold::Force`, unstable once the tendon's length is free
    /// (a tension that falls as the tendon shortens: `dF/dl_t > 0`).
    pub fn tip_compliance(&self, hold: TendonHold) -> Result<Matrix3<f64>> {
        let held = self.tendon_taut && hold == TendonHold::Length;
        let basis = LoadedProblem::null_space(&self.coordinates, held);
        let reduced = basis.transpose() * &self.evaluation.hessian * &basis;
        let jacobian = &self.evaluation.tip_jacobian * &basis;
        let factor = match (self.definite(reduced), hold) {
            (Err(Error::Solver(_)), TendonHold::Force) => {
                return Err(Error::InvalidOption {
                    argument: "hold",
                    message: "this pose is stable with the tendon's length held but not with its \
                              force held: its tension would grow as the tendon lengthens \
                              (dF/dl_t > 0), so a force-controlled tendon lets it run away; \
                              use hold='length'"
                        .into(),
                })
            }
            (factor, _) => factor?,
        };
        let solved = factor.solve(&jacobian.transpose());
        let compliance = &jacobian * solved;
        let c = Matrix3::from_fn(|r, k| compliance[(r, k)]);
        Ok((c + c.transpose()) * 0.5)
    }

    /// The Cholesky factor of a reduced Hessian at this equilibrium; an error where the
    /// equilibrium is neutral in a direction or the matrix is not positive definite.
    pub(super) fn definite(&self, reduced: DMatrix<f64>) -> Result<Cholesky<f64, nalgebra::Dyn>> {
        if self.neutral {
            return Err(Error::NotDifferentiable {
                segment: self.segments.len(),
                reason: "carries the end effector at an equilibrium that is neutral in some \
                         direction (a ring symmetric about its axis held on its plate limit \
                         can turn freely): its derivatives are unbounded"
                    .into(),
            });
        }
        Cholesky::new(reduced).ok_or_else(|| {
            Error::Solver("the equilibrium is not stable in these coordinates".into())
        })
    }

    /// `K_tip = C^-1` (N/mm, 3x3, symmetric positive definite): the stiffness the end effector
    /// presents to a small extra tip force. An error where `C` is singular: the tip is then
    /// rigid along a direction (a taut one-segment arm with its tendon length held is rigid
    /// along its axis; segments held by their plate limits take motions away).
    pub fn tip_stiffness(&self, hold: TendonHold) -> Result<Matrix3<f64>> {
        let compliance = self.tip_compliance(hold)?;
        let eigen = compliance.symmetric_eigenvalues();
        let (least, most) = (eigen.min(), eigen.max());
        if least.is_nan() || least <= 1e-10 * most {
            return Err(Error::NotDifferentiable {
                segment: self.segments.len(),
                reason: format!(
                    "carries the end effector, which is rigid along a direction here (its \
                     compliance's eigenvalues span \
                     {} to {} mm/N): it has fewer than three free motions with {}; \
                     tip_compliance is defined",
                    crate::error::show(least),
                    crate::error::show(most),
                    match hold {
                        TendonHold::Length => "the tendon's length held (try hold='force')",
                        TendonHold::Force => "its segments on their plate limits",
                    }
                ),
            });
        }
        let stiffness = compliance
            .cholesky()
            .map(|c| c.inverse())
            .ok_or_else(|| Error::Solver("the tip compliance is not invertible".into()))?;
        Ok((stiffness + stiffness.transpose()) * 0.5)
    }
}

#[cfg(test)]
mod derivative_tests {
    use super::super::{LoadedProblem, Loads};
    use crate::derivatives::{jacobian, JacobianOut, JacobianScratch};
    use crate::kinematics::{forward_loaded, ArmPose};
    use crate::loaded::Sensitivity;
    use crate::model::{ArmGeometry, Collisions, Configuration, LengthModel, Model};
    use crate::test_support::Rng;

    /// Linear springs, no load: the implicit derivatives are the closed-form Jacobian of the
    /// exact mode (free and on the plate limits, taut).
    #[test]
    fn without_loads_they_are_the_exact_modes_jacobian() {
        let mut rng = Rng(41);
        let options = Model::new(LengthModel::Exact, Collisions::Exact).unwrap();
        let mut limited = 0;
        for trial in 0..30 {
            let n = 1 + trial % 3;
            let plate = if trial % 2 == 0 { 1.05 } else { 2.5 };
            let arm = ArmGeometry::new(6, &vec![25.0; n], &vec![10.0; n], &vec![10.0 * plate; n])
                .unwrap()
                .with_plate_thickness(&vec![1.5; n])
                .unwrap();
            let stiffness: Vec<f64> = (0..6 * n).map(|_| rng.uniform(0.1, 3.0)).collect();
            let tendon = 25.0 * n as f64 * rng.uniform(0.4, 0.9);
            let mut pose = ArmPose::new(&arm);
            let mut scratch = JacobianScratch::new(&arm);
            let k = arm.n_stiffness();
            let (mut pk, mut pt, mut qk, mut qt, mut fk, mut ft) = (
                vec![0.0; 3 * k],
                vec![0.0; 3],
                vec![0.0; 4 * k],
                vec![0.0; 4],
                vec![0.0; k],
                vec![0.0; 1],
            );
            jacobian(
                &Configuration::new(&arm, &stiffness, tendon, options),
                &mut pose,
                &mut scratch,
                JacobianOut {
                    position: Sensitivity::new(&mut pk, &mut pt),
                    quaternion: Sensitivity::new(&mut qk, &mut qt),
                    force: Sensitivity::new(&mut fk, &mut ft),
                },
            )
            .unwrap();
            limited += pose.segments.iter().filter(|s| s.at_limit).count();
            let equilibrium = forward_loaded(
                &Configuration::new(&arm, &stiffness, tendon, options),
                Loads::none(),
                &mut pose,
            )
            .unwrap();
            let problem =
                LoadedProblem::new(&arm, &stiffness, tendon, Loads::none(), Collisions::Exact);
            let ours = problem.derivatives(&equilibrium).unwrap();
            let close = |a: &[f64], b: &[f64], what: &str| {
                let scale = b.iter().fold(1e-12_f64, |m, v| m.max(v.abs()));
                for (x, y) in a.iter().zip(b) {
                    assert!((x - y).abs() < 1e-7 * scale, "{trial} {what}: {x} vs {y}");
                }
            };
            close(&ours.position_by_stiffness, &pk, "dP/dk");
            close(ours.position_by_tendon.as_slice(), &pt, "dP/dl");
            close(&ours.quaternion_by_stiffness, &qk, "dq/dk");
            close(&ours.quaternion_by_tendon, &qt, "dq/dl");
            close(&ours.force_by_stiffness, &fk, "dF/dk");
            close(&[ours.force_by_tendon], &ft, "dF/dl");
        }
        assert!(limited > 5, "{limited}");
    }
}
