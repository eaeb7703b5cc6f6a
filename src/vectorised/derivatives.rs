//! The kernels of the pose's derivatives (Sec. IV): the control matrix `M` (Eq. 19) and its
//! derivative, the tip sensitivity (Eq. 26), the Jacobian (under loads or a law by implicit
//! differentiation of the loaded equilibrium), and the tip position's Hessian.

use nalgebra::Vector2;

use super::arm_kernel::{declare_outputs, write_tip, At, Declared, Quantity};
use super::kernel::{Output, Row};
use crate::derivatives::{
    bending_derivatives, control_matrix, control_matrix_derivative, position_hessian, HessianOut,
    HessianScratch, JacobianOut, JacobianScratch, PositionJacobian, Sensitivity,
};
use crate::error::Result;
use crate::kinematics::ArmPose;
use crate::loaded::{LoadedProblem, Loads};
use crate::model::{ArmGeometry, Quantity as ModelQuantity};

/// `control_matrix`: the paper's `M` (Eq. 19) of every segment at its pose, `(n, 2, m)`.
pub(crate) struct ControlMatrix;

declare_outputs!(ControlMatrix, |arm| {
    M: real "M" [arm.n_segments(), 2, arm.n_springs()],
});

impl Quantity for ControlMatrix {
    type Scratch = ArmPose;

    fn compute(&self, at: &At<'_>, pose: &mut ArmPose, out: &mut Row<'_, '_>) -> Result<()> {
        at.forward_for(ModelQuantity::ControlMatrix, pose)?;
        let arm = at.arm;
        let block = 2 * arm.n_springs();
        for (i, slot) in out.get(Self::M).chunks_exact_mut(block).enumerate() {
            control_matrix(
                &arm.segments()[i],
                arm.directions(i),
                &pose.segments[i],
                slot,
            );
        }
        Ok(())
    }
}

/// `control_matrix_derivative`: `dM_i/dk_{i,w}`, the total derivative of every segment's `M`
/// (Eq. 19) at equilibrium in its own ring, through its bending and its length,
/// `(n, 2, m, m)` ([`crate::derivatives::control_matrix_derivative`]).
pub(crate) struct ControlMatrixDerivative;

declare_outputs!(ControlMatrixDerivative, |arm| {
    DERIVATIVE: real "dM_dK" [arm.n_segments(), 2, arm.n_springs(), arm.n_springs()],
});

impl Quantity for ControlMatrixDerivative {
    type Scratch = (ArmPose, PositionJacobian);

    fn compute(&self, at: &At<'_>, work: &mut Self::Scratch, out: &mut Row<'_, '_>) -> Result<()> {
        let (pose, work) = work;
        control_matrix_derivative(&at.configuration, pose, work, out.get(Self::DERIVATIVE))
    }
}

/// `hessian`: the end-effector position with its gradient and its Hessian in every stiffness
/// (segment-major, `N = n * m`) and the tendon length ([`crate::derivatives::position_hessian`]).
pub(crate) struct Hessian;

declare_outputs!(Hessian, |arm| {
    POSITION: real "position" [3],
    BY_STIFFNESS: real "position_by_stiffness" [3, arm.n_stiffness()],
    BY_TENDON: real "position_by_tendon_length" [3],
    BY_STIFFNESS_STIFFNESS: real "position_by_stiffness_stiffness"
        [3, arm.n_stiffness(), arm.n_stiffness()],
    BY_STIFFNESS_TENDON: real "position_by_stiffness_tendon_length" [3, arm.n_stiffness()],
    BY_TENDON_TENDON: real "position_by_tendon_length_tendon_length" [3],
});

impl Quantity for Hessian {
    type Scratch = (ArmPose, HessianScratch);

    fn compute(&self, at: &At<'_>, work: &mut Self::Scratch, out: &mut Row<'_, '_>) -> Result<()> {
        let (pose, scratch) = work;
        let [by_stiffness, by_tendon, by_stiffness_stiffness, by_stiffness_tendon, by_tendon_tendon] =
            out.get_disjoint([
                Self::BY_STIFFNESS,
                Self::BY_TENDON,
                Self::BY_STIFFNESS_STIFFNESS,
                Self::BY_STIFFNESS_TENDON,
                Self::BY_TENDON_TENDON,
            ]);
        let hessian = HessianOut {
            gradient: Sensitivity::new(by_stiffness, by_tendon),
            by_stiffness_stiffness,
            by_stiffness_tendon,
            by_tendon_tendon,
        };
        position_hessian(&at.configuration, pose, scratch, hessian)?;
        let tip = pose.tip().origin;
        out.get(Self::POSITION)
            .copy_from_slice(&[tip.x, tip.y, tip.z]);
        Ok(())
    }
}

/// `tip_sensitivity`: `dxi_i/dk_{i,v}` of every segment at its fixed length (Eq. 26 where the
/// collision limit is inactive, the slide along the boundary where it is), `(n, 2, m)`.
pub(crate) struct TipSensitivity;

declare_outputs!(TipSensitivity, |arm| {
    SENSITIVITY: real "tip_sensitivity" [arm.n_segments(), 2, arm.n_springs()],
});

impl Quantity for TipSensitivity {
    type Scratch = (ArmPose, Vec<Vector2<f64>>);

    fn compute(&self, at: &At<'_>, work: &mut Self::Scratch, out: &mut Row<'_, '_>) -> Result<()> {
        let (pose, by_stiffness) = work;
        at.forward_for(ModelQuantity::TipSensitivity, pose)?;
        let arm = at.arm;
        let m = arm.n_springs();
        for (i, slot) in out
            .get(Self::SENSITIVITY)
            .chunks_exact_mut(2 * m)
            .enumerate()
        {
            let segment = &pose.segments[i];
            if segment.length <= 0.0 {
                // Closed by the tendon: xi = d s is pinned at 0.
                slot.fill(0.0);
                continue;
            }
            bending_derivatives(
                &pose.sums[i],
                &arm.segments()[i],
                arm.directions(i),
                segment,
                at.model.collisions(),
                by_stiffness,
            );
            // xi = d s at fixed d.
            for (v, ds) in by_stiffness.iter().enumerate() {
                slot[v] = segment.length * ds.x;
                slot[m + v] = segment.length * ds.y;
            }
        }
        Ok(())
    }
}

/// `jacobian`: the pose and the derivatives of its tip and tendon force with respect to every
/// stiffness and the tendon.
pub(crate) struct Jacobian;

/// Declares `$quantity`'s outputs as the Jacobian's, in the same slots, then `$extra`: one list
/// for `jacobian` with and without loads, which return the same fields by the same names.
macro_rules! declare_jacobian_outputs {
    ($quantity:ty, |$arm:ident| { $($extra:tt)* }) => {
        declare_outputs!($quantity, |$arm| {
            POSITION: real "position" [3],
            QUATERNION: real "quaternion" [4],
            TENDON_FORCE: real "tendon_force" [],
            POSITION_BY_STIFFNESS: real "position_by_stiffness"
                [3, $arm.n_segments(), $arm.n_springs()],
            POSITION_BY_TENDON: real "position_by_tendon_length" [3],
            QUATERNION_BY_STIFFNESS: real "quaternion_by_stiffness"
                [4, $arm.n_segments(), $arm.n_springs()],
            QUATERNION_BY_TENDON: real "quaternion_by_tendon_length" [4],
            FORCE_BY_STIFFNESS: real "tendon_force_by_stiffness"
                [$arm.n_segments(), $arm.n_springs()],
            FORCE_BY_TENDON: real "tendon_force_by_tendon_length" [],
            $($extra)*
        });
    };
}

declare_jacobian_outputs!(Jacobian, |arm| {});

/// The pose's own fields of a Jacobian's outputs, in slots `[position, quaternion,
/// tendon_force]`: the end effector's position and quaternion and the tendon force.
fn write_pose_fields(pose: &ArmPose, out: &mut Row<'_, '_>, slots: [usize; 3]) {
    let [position_slot, quaternion_slot, force_slot] = slots;
    let [position, quaternion] = out.get_disjoint([position_slot, quaternion_slot]);
    write_tip(pose, position, quaternion);
    out.get(force_slot)[0] = pose.tendon_force;
}

impl Quantity for Jacobian {
    type Scratch = (ArmPose, JacobianScratch);

    fn compute(&self, at: &At<'_>, work: &mut Self::Scratch, out: &mut Row<'_, '_>) -> Result<()> {
        let (pose, jacobian) = work;
        let [position_by_stiffness, position_by_tendon, quaternion_by_stiffness, quaternion_by_tendon, force_by_stiffness, force_by_tendon] =
            out.get_disjoint([
                Self::POSITION_BY_STIFFNESS,
                Self::POSITION_BY_TENDON,
                Self::QUATERNION_BY_STIFFNESS,
                Self::QUATERNION_BY_TENDON,
                Self::FORCE_BY_STIFFNESS,
                Self::FORCE_BY_TENDON,
            ]);
        let derivatives = JacobianOut {
            position: Sensitivity::new(position_by_stiffness, position_by_tendon),
            quaternion: Sensitivity::new(quaternion_by_stiffness, quaternion_by_tendon),
            force: Sensitivity::new(force_by_stiffness, force_by_tendon),
        };
        crate::derivatives::jacobian(&at.configuration, pose, jacobian, derivatives)?;
        write_pose_fields(
            pose,
            out,
            [Self::POSITION, Self::QUATERNION, Self::TENDON_FORCE],
        );
        Ok(())
    }
}

/// `jacobian` under loads or a nonlinear law: the same derivatives by implicit
/// differentiation of the loaded equilibrium (`LoadedProblem::derivatives`), and the tip's
/// compliance to an extra tip force (the tendon's length held).
pub(crate) struct LoadedJacobian;

declare_jacobian_outputs!(LoadedJacobian, |arm| {
    POSITION_BY_TIP_FORCE: real "position_by_tip_force" [3, 3],
    QUATERNION_BY_TIP_FORCE: real "quaternion_by_tip_force" [4, 3],
    FORCE_BY_TIP_FORCE: real "tendon_force_by_tip_force" [3],
});

impl Quantity for LoadedJacobian {
    type Scratch = ArmPose;

    fn compute(&self, at: &At<'_>, pose: &mut ArmPose, out: &mut Row<'_, '_>) -> Result<()> {
        let loads = at.loads.unwrap_or_else(Loads::none);
        let equilibrium = at.loaded(loads, pose)?;
        let problem = LoadedProblem::new(
            at.arm,
            at.stiffness,
            at.tendon_length,
            loads,
            at.model.collisions(),
        );
        let derivatives = problem.derivatives(&equilibrium)?;
        // Row-major slots; `dP/dF_tip` is the tip compliance, symmetric, so nalgebra's
        // column-major storage of it is row-major too.
        for (slot, values) in [
            (
                Self::POSITION_BY_STIFFNESS,
                &derivatives.position_by_stiffness[..],
            ),
            (
                Self::POSITION_BY_TENDON,
                derivatives.position_by_tendon.as_slice(),
            ),
            (
                Self::QUATERNION_BY_STIFFNESS,
                &derivatives.quaternion_by_stiffness,
            ),
            (
                Self::QUATERNION_BY_TENDON,
                &derivatives.quaternion_by_tendon,
            ),
            (Self::FORCE_BY_STIFFNESS, &derivatives.force_by_stiffness),
            (
                Self::FORCE_BY_TENDON,
                std::slice::from_ref(&derivatives.force_by_tendon),
            ),
            (
                Self::POSITION_BY_TIP_FORCE,
                derivatives.position_by_tip_force.as_slice(),
            ),
            (
                Self::QUATERNION_BY_TIP_FORCE,
                &derivatives.quaternion_by_tip_force,
            ),
            (Self::FORCE_BY_TIP_FORCE, &derivatives.force_by_tip_force),
        ] {
            out.get(slot).copy_from_slice(values);
        }
        write_pose_fields(
            pose,
            out,
            [Self::POSITION, Self::QUATERNION, Self::TENDON_FORCE],
        );
        Ok(())
    }
}
