//! The kernels of the tip's stiffness at the (loaded) equilibrium: its compliance, its
//! stiffness, and the stiffness's derivative in every spring.

use nalgebra::Matrix3;

use super::arm_kernel::{declare_outputs, At, Declared, Quantity, Row};
use super::kernel::Output;
use crate::error::Result;
use crate::kinematics::ArmPose;
use crate::loaded::{LoadedEquilibrium, LoadedProblem, Loads, TendonHold};
use crate::model::ArmGeometry;

/// The 3x3 matrix `matrix` takes from the (loaded) equilibrium of `at`, into `slot` (symmetric:
/// row- and column-major agree).
fn write_tip_matrix(
    at: &At<'_>,
    pose: &mut ArmPose,
    slot: &mut [f64],
    matrix: impl FnOnce(&LoadedEquilibrium) -> Result<Matrix3<f64>>,
) -> Result<()> {
    let equilibrium = at.equilibrium(pose)?;
    slot.copy_from_slice(matrix(&equilibrium)?.as_slice());
    Ok(())
}

/// `tip_compliance`: `C = dP/dF` (mm/N), the end effector's displacement per small extra tip
/// force at the (loaded) equilibrium (`LoadedEquilibrium::tip_compliance`).
pub(crate) struct TipCompliance {
    pub hold: TendonHold,
}

declare_outputs!(TipCompliance, |_arm| {
    COMPLIANCE: real "tip_compliance" [3, 3],
});

impl Quantity for TipCompliance {
    type Scratch = ArmPose;

    fn compute(&self, at: &At<'_>, pose: &mut ArmPose, out: &mut Row<'_, '_>) -> Result<()> {
        write_tip_matrix(at, pose, out.get(Self::COMPLIANCE), |equilibrium| {
            equilibrium.tip_compliance(self.hold)
        })
    }
}

/// `tip_stiffness`: `K_tip = C^-1` (N/mm), the stiffness the end effector presents there; an
/// error where the tip is rigid along some direction (`C` singular).
pub(crate) struct TipStiffness {
    pub hold: TendonHold,
}

declare_outputs!(TipStiffness, |_arm| {
    STIFFNESS: real "tip_stiffness" [3, 3],
});

impl Quantity for TipStiffness {
    type Scratch = ArmPose;

    fn compute(&self, at: &At<'_>, pose: &mut ArmPose, out: &mut Row<'_, '_>) -> Result<()> {
        write_tip_matrix(at, pose, out.get(Self::STIFFNESS), |equilibrium| {
            equilibrium.tip_stiffness(self.hold)
        })
    }
}

/// `tip_stiffness_jacobian`: `dK_tip/dk` (N/mm per N/mm), `[r, c, i, v]` the derivative of
/// `K_tip[r, c]` in spring `v` of segment `i`, the tendon's length held
/// (`LoadedProblem::tip_stiffness_jacobian`; no loads), with `K_tip` itself and the tip's
/// position and `dP/dk` (what a search over the springs at a fixed tip needs, from the same
/// equilibrium).
pub(crate) struct TipStiffnessJacobian {
    pub hold: TendonHold,
}

declare_outputs!(TipStiffnessJacobian, |arm| {
    DERIVATIVE: real "tip_stiffness_jacobian" [3, 3, arm.n_segments(), arm.n_springs()],
    STIFFNESS: real "tip_stiffness" [3, 3],
    POSITION: real "position" [3],
    BY_STIFFNESS: real "position_by_stiffness" [3, arm.n_stiffness()],
});

impl Quantity for TipStiffnessJacobian {
    type Scratch = ArmPose;

    fn compute(&self, at: &At<'_>, pose: &mut ArmPose, out: &mut Row<'_, '_>) -> Result<()> {
        let equilibrium = at.equilibrium(pose)?;
        let workspace = at.options.collisions();
        let problem = LoadedProblem::new(
            at.arm,
            at.stiffness,
            at.tendon_length,
            Loads::none(),
            workspace,
        );
        let wants_motion = out.wants(Self::BY_STIFFNESS);
        let [derivative, stiffness, position, by_stiffness] = out.get_disjoint([
            Self::DERIVATIVE,
            Self::STIFFNESS,
            Self::POSITION,
            Self::BY_STIFFNESS,
        ]);
        let tip = problem.tip_stiffness_jacobian(
            &equilibrium,
            self.hold,
            derivative,
            wants_motion.then_some(by_stiffness),
        )?;
        stiffness.copy_from_slice(tip.as_slice());
        let origin = pose.tip().origin;
        position.copy_from_slice(&[origin.x, origin.y, origin.z]);
        Ok(())
    }
}
