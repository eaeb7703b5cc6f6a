//! The kernels of the tip's stiffness at the (loaded) equilibrium: its compliance, its
//! stiffness, and the stiffness's derivative in every spring.

use std::marker::PhantomData;

use nalgebra::Matrix3;

use super::arm_kernel::{declare_outputs, At, Declared, Quantity};
use super::kernel::{Output, Row};
use crate::error::Result;
use crate::kinematics::ArmPose;
use crate::loaded::{LoadedEquilibrium, LoadedProblem, Loads, TendonHold};
use crate::model::ArmGeometry;

/// Which 3x3 matrix of the tip a [`TipMatrix`] kernel writes, under the output name `NAME`.
pub(crate) trait TipMatrixKind: Sync + Send {
    const NAME: &'static str;
    fn of(equilibrium: &LoadedEquilibrium, hold: TendonHold) -> Result<Matrix3<f64>>;
}

/// `tip_compliance`: `C = dP/dF` (mm/N), the end effector's displacement per small extra tip
/// force at the (loaded) equilibrium (`LoadedEquilibrium::tip_compliance`).
pub(crate) struct Compliance;

impl TipMatrixKind for Compliance {
    const NAME: &'static str = "tip_compliance";
    fn of(equilibrium: &LoadedEquilibrium, hold: TendonHold) -> Result<Matrix3<f64>> {
        equilibrium.tip_compliance(hold)
    }
}

/// `tip_stiffness`: `K_tip = C^-1` (N/mm), the stiffness the end effector presents there; an
/// error where the tip is rigid along some direction (`C` singular).
pub(crate) struct Stiffness;

impl TipMatrixKind for Stiffness {
    const NAME: &'static str = "tip_stiffness";
    fn of(equilibrium: &LoadedEquilibrium, hold: TendonHold) -> Result<Matrix3<f64>> {
        equilibrium.tip_stiffness(hold)
    }
}

/// The kernel of one of the tip's 3x3 matrices at the (loaded) equilibrium, the tendon held
/// as `hold` says; symmetric, so row- and column-major agree.
pub(crate) struct TipMatrix<K> {
    pub hold: TendonHold,
    kind: PhantomData<K>,
}

impl<K> TipMatrix<K> {
    pub(crate) fn new(hold: TendonHold) -> Self {
        Self {
            hold,
            kind: PhantomData,
        }
    }
}

impl<K: TipMatrixKind> Declared for TipMatrix<K> {
    fn declared(_arm: &ArmGeometry) -> Vec<Output> {
        vec![Output::real(K::NAME, &[3, 3])]
    }
}

impl<K: TipMatrixKind> Quantity for TipMatrix<K> {
    type Scratch = ArmPose;

    fn compute(&self, at: &At<'_>, pose: &mut ArmPose, out: &mut Row<'_, '_>) -> Result<()> {
        let equilibrium = at.equilibrium(pose)?;
        out.get(0)
            .copy_from_slice(K::of(&equilibrium, self.hold)?.as_slice());
        Ok(())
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
        let workspace = at.model.collisions();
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
