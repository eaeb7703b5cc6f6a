//! The tip plate's pose at one configuration, and its derivatives, from the core's forward
//! kinematics and Jacobian: the same engines `Arm.forward` and `Arm.jacobian` use (the loaded
//! equilibrium and its implicit differentiation under loads or a nonlinear law, the closed
//! forms' chain rule otherwise).

use nalgebra::{DMatrix, SMatrix};

use super::tracker::{PlateDerivatives, PlatePose, FORCE, POSITION, PREDICTIONS, QUATERNION};
use crate::derivatives::{jacobian, JacobianOut, JacobianScratch};
use crate::error::Result;
use crate::kinematics::{forward, forward_loaded, ArmPose};
use crate::loaded::{LoadedProblem, Loads, Sensitivity};
use crate::model::{Configuration, Quantity};

/// The plate of `pose`.
fn plate_of(pose: &ArmPose) -> PlatePose {
    let tip = pose.tip();
    let q = tip.orientation;
    PlatePose {
        position: tip.origin,
        quaternion: nalgebra::Vector4::new(q.w, q.i, q.j, q.k),
        tendon_force: pose.tendon_force,
    }
}

/// The plate's pose at `configuration` under `loads` (a loaded call when `Some`), as
/// `Arm.forward` computes it.
pub fn plate_pose(
    configuration: &Configuration<'_>,
    loads: Option<Loads>,
    pose: &mut ArmPose,
) -> Result<PlatePose> {
    configuration.supports(Quantity::Forward, loads.is_some())?;
    match loads {
        Some(loads) => {
            forward_loaded(configuration, loads, pose)?;
        }
        None => forward(configuration, pose)?,
    }
    Ok(plate_of(pose))
}

/// Working memory of [`plate_jacobian`].
pub struct PlateScratch {
    pose: ArmPose,
    jacobian: JacobianScratch,
    /// `dP/dk`, `dq/dk`, `dT/dk` of the closed forms' chain rule, row-major.
    by_stiffness: [Vec<f64>; 3],
}

impl PlateScratch {
    /// Memory for `arm`'s configurations.
    pub fn new(arm: &crate::model::ArmGeometry) -> Self {
        let n = arm.n_stiffness();
        PlateScratch {
            pose: ArmPose::new(arm),
            jacobian: JacobianScratch::new(arm),
            by_stiffness: [vec![0.0; 3 * n], vec![0.0; 4 * n], vec![0.0; n]],
        }
    }

    /// The pose of the last solve.
    pub fn pose(&mut self) -> &mut ArmPose {
        &mut self.pose
    }
}

/// The plate's pose at `configuration` and its derivatives in every stiffness, the tendon's
/// length and (under a tip force) that force, as `Arm.jacobian` computes them: through the
/// loaded equilibrium's stationarity under loads or a nonlinear law, the closed forms' chain
/// rule otherwise.
pub fn plate_jacobian(
    configuration: &Configuration<'_>,
    loads: Option<Loads>,
    scratch: &mut PlateScratch,
) -> Result<(PlatePose, PlateDerivatives)> {
    let arm = configuration.arm;
    let n = arm.n_stiffness();
    configuration.supports(Quantity::Jacobian, loads.is_some())?;
    let mut rows = [0.0; PREDICTIONS];
    if loads.is_some() || !arm.is_linear() {
        let loads = loads.unwrap_or_else(Loads::none);
        let equilibrium = forward_loaded(configuration, loads, &mut scratch.pose)?;
        let problem = LoadedProblem::new(
            arm,
            configuration.stiffness,
            configuration.tendon_length,
            loads,
            configuration.model.collisions(),
        );
        let d = problem.derivatives(&equilibrium)?;
        let mut by_stiffness = DMatrix::zeros(PREDICTIONS, n);
        let mut by_force = SMatrix::<f64, PREDICTIONS, 3>::zeros();
        for k in 0..n {
            for r in 0..3 {
                by_stiffness[(POSITION + r, k)] = d.position_by_stiffness[r * n + k];
            }
            for r in 0..4 {
                by_stiffness[(QUATERNION + r, k)] = d.quaternion_by_stiffness[r * n + k];
            }
            by_stiffness[(FORCE, k)] = d.force_by_stiffness[k];
        }
        for r in 0..3 {
            rows[POSITION + r] = d.position_by_tendon[r];
            for c in 0..3 {
                by_force[(POSITION + r, c)] = d.position_by_tip_force[(r, c)];
            }
        }
        for r in 0..4 {
            rows[QUATERNION + r] = d.quaternion_by_tendon[r];
            for c in 0..3 {
                by_force[(QUATERNION + r, c)] = d.quaternion_by_tip_force[3 * r + c];
            }
        }
        rows[FORCE] = d.force_by_tendon;
        for c in 0..3 {
            by_force[(FORCE, c)] = d.force_by_tip_force[c];
        }
        let derivatives = PlateDerivatives {
            by_stiffness,
            by_tendon: rows,
            by_tip_force: Some(by_force),
        };
        return Ok((plate_of(&scratch.pose), derivatives));
    }
    let [position, quaternion, force] = &mut scratch.by_stiffness;
    let (mut p_l, mut q_l, mut t_l) = ([0.0; 3], [0.0; 4], [0.0; 1]);
    jacobian(
        configuration,
        &mut scratch.pose,
        &mut scratch.jacobian,
        JacobianOut {
            position: Sensitivity::new(position, &mut p_l),
            quaternion: Sensitivity::new(quaternion, &mut q_l),
            force: Sensitivity::new(force, &mut t_l),
        },
    )?;
    let by_stiffness = DMatrix::from_fn(PREDICTIONS, n, |r, k| match r {
        FORCE => force[k],
        r if r >= QUATERNION => quaternion[(r - QUATERNION) * n + k],
        r => position[r * n + k],
    });
    rows[POSITION..POSITION + 3].copy_from_slice(&p_l);
    rows[QUATERNION..QUATERNION + 4].copy_from_slice(&q_l);
    rows[FORCE] = t_l[0];
    let derivatives = PlateDerivatives {
        by_stiffness,
        by_tendon: rows,
        by_tip_force: None,
    };
    Ok((plate_of(&scratch.pose), derivatives))
}
