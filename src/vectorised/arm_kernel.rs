//! The one generic kernel of an arm's quantities: every quantity of a pose is a [`Quantity`]
//! that declares its named outputs once ([`declare_outputs!`]), and [`ArmKernel`] runs any of
//! them over `(stiffness [n_segments * n_springs], tendon_length)` inputs (and a loaded call's
//! `(tip_force, gravity)`), with the working memory each needs.

use nalgebra::{Vector2, Vector3};

use super::kernel::{run_rows, Chunk, Kernel, Output, Row};
use crate::derivatives::{HessianScratch, JacobianScratch, PositionJacobian};
use crate::error::{Error, Result};
use crate::kinematics::{forward, forward_loaded, forward_loaded_pose, ArmPose};
use crate::loaded::{LoadedEquilibrium, Loads};
use crate::model::{ArmGeometry, Configuration, Model, Quantity as ModelQuantity};
use crate::paper::quaternion_parts;

/// Declares a quantity's outputs once, in slot order: a slot constant for each, and
/// `declared(arm)` with each output's name, kind (`real` or `flag`) and trailing shape, which
/// may depend on the arm.
macro_rules! declare_outputs {
    ($quantity:ty, |$arm:ident| { $($slot:ident: $kind:ident $name:literal [$($dim:expr),*]),+ $(,)? }) => {
        impl $quantity {
            declare_outputs!(@slots 0usize; $($slot),+);
        }

        impl Declared for $quantity {
            fn declared($arm: &ArmGeometry) -> Vec<Output> {
                vec![$(Output::$kind($name, &[$($dim),*])),+]
            }
        }
    };
    (@slots $index:expr; $first:ident $(, $rest:ident)*) => {
        pub(crate) const $first: usize = $index;
        declare_outputs!(@slots $index + 1usize; $($rest),*);
    };
    (@slots $index:expr;) => {};
}
pub(super) use declare_outputs;

/// A quantity's outputs, in slot order ([`declare_outputs!`] implements it).
pub(crate) trait Declared {
    fn declared(arm: &ArmGeometry) -> Vec<Output>;
}

/// The exact and loaded solvers work in dense matrices over every segment's coordinates,
/// which nalgebra allocates as it goes (an abort when the memory is not there): before the
/// first configuration, the most they take together is asked for once and given back, so
/// that an arm too long for this machine is a [`Error::OutOfMemory`] instead. Measured peaks
/// are about `14 z^2` values for a loaded Jacobian (200 segments: 41 MB) and `14 z^2 + 2 z
/// theta` for the exact Hessian (300 segments: 117 MB beside its output), `z = 3 n`
/// coordinates, `theta = n m + 1` parameters; 1.5 times that is asked. Arms under 8 MB of it
/// ask nothing.
fn reserve_dense_working_memory(arm: &ArmGeometry) -> Result<()> {
    let coordinates = 3 * arm.n_segments();
    let parameters = arm.n_stiffness() + 1;
    let values = coordinates
        .saturating_mul(coordinates)
        .saturating_mul(21)
        .saturating_add(coordinates.saturating_mul(parameters).saturating_mul(3));
    if values < (1 << 20) {
        return Ok(());
    }
    let mut probe: Vec<f64> = Vec::new();
    probe
        .try_reserve_exact(values)
        .map_err(|_| Error::OutOfMemory {
            bytes: values.saturating_mul(std::mem::size_of::<f64>()),
        })
}

/// Working memory sized for an arm.
pub(crate) trait ForArm {
    fn for_arm(arm: &ArmGeometry) -> Result<Self>
    where
        Self: Sized;
}

impl ForArm for ArmPose {
    fn for_arm(arm: &ArmGeometry) -> Result<Self> {
        Ok(ArmPose::new(arm))
    }
}

impl ForArm for (ArmPose, Vec<Vector2<f64>>) {
    fn for_arm(arm: &ArmGeometry) -> Result<Self> {
        Ok((ArmPose::new(arm), vec![Vector2::zeros(); arm.n_springs()]))
    }
}

impl ForArm for (ArmPose, PositionJacobian) {
    fn for_arm(arm: &ArmGeometry) -> Result<Self> {
        Ok((ArmPose::new(arm), PositionJacobian::new(arm)))
    }
}

impl ForArm for (ArmPose, HessianScratch) {
    fn for_arm(arm: &ArmGeometry) -> Result<Self> {
        Ok((ArmPose::new(arm), HessianScratch::new(arm)?))
    }
}

impl ForArm for (ArmPose, JacobianScratch) {
    fn for_arm(arm: &ArmGeometry) -> Result<Self> {
        Ok((ArmPose::new(arm), JacobianScratch::new(arm)))
    }
}

/// One configuration of a call with its loads; it reads as its [`Configuration`].
pub(crate) struct At<'a> {
    pub configuration: Configuration<'a>,
    /// The tip force and gravity of a loaded call.
    pub loads: Option<Loads>,
}

impl<'a> std::ops::Deref for At<'a> {
    type Target = Configuration<'a>;

    fn deref(&self) -> &Configuration<'a> {
        &self.configuration
    }
}

impl At<'_> {
    /// Whether this call's model builds `quantity` for the arm's springs (an unloaded
    /// quantity: [`crate::model::Model::supports`]).
    pub(super) fn supports(&self, quantity: ModelQuantity) -> Result<()> {
        self.configuration.supports(quantity, false)
    }

    /// The equilibrium of this configuration into `pose`, once its model is checked to build
    /// `quantity` ([`At::supports`]).
    pub(super) fn forward_for(&self, quantity: ModelQuantity, pose: &mut ArmPose) -> Result<()> {
        self.supports(quantity)?;
        self.forward(pose)
    }

    /// The equilibrium of this configuration, into `pose`.
    pub(super) fn forward(&self, pose: &mut ArmPose) -> Result<()> {
        match self.loads {
            Some(loads) => forward_loaded_pose(&self.configuration, loads, pose),
            None => forward(&self.configuration, pose),
        }
    }

    /// The equilibrium under `loads`, into `pose`, with what its derivatives need.
    pub(super) fn loaded(&self, loads: Loads, pose: &mut ArmPose) -> Result<LoadedEquilibrium> {
        forward_loaded(&self.configuration, loads, pose)
    }

    /// The loaded-model equilibrium of this configuration (no load if the call has none).
    pub(super) fn equilibrium(&self, pose: &mut ArmPose) -> Result<LoadedEquilibrium> {
        self.loaded(self.loads.unwrap_or_else(Loads::none), pose)
    }
}

/// One quantity of an arm's equilibrium, computed per configuration.
pub(crate) trait Quantity: Declared + Sync {
    type Scratch: ForArm;
    fn compute(
        &self,
        at: &At<'_>,
        scratch: &mut Self::Scratch,
        out: &mut Row<'_, '_>,
    ) -> Result<()>;

    /// The rows of one chunk ([`Kernel::run_chunk`]): one [`Quantity::compute`] each unless
    /// the quantity computes several at once.
    fn compute_chunk(
        kernel: &ArmKernel<'_, Self>,
        scratch: &mut Self::Scratch,
        chunk: &mut Chunk<'_, '_>,
    ) -> Result<()>
    where
        Self: Sized,
    {
        let rows = chunk.inputs.rows;
        run_rows(kernel, scratch, chunk, 0..rows)
    }
}

/// The inputs of an [`ArmKernel`], in order.
pub(super) const STIFFNESS: usize = 0;

pub(super) const TENDON_LENGTH: usize = 1;

pub(super) const TIP_FORCE: usize = 2;

pub(super) const GRAVITY: usize = 3;

/// Any [`Quantity`] over `(stiffness, tendon_length)` inputs, and in a loaded call also
/// `(tip_force, gravity)` (N and m/s^2, `(3,)` each, base frame).
pub(crate) struct ArmKernel<'a, Q> {
    pub arm: &'a ArmGeometry,
    pub options: Model,
    pub quantity: Q,
    pub loaded: bool,
}

impl<Q: Quantity> Kernel for ArmKernel<'_, Q> {
    type Scratch = Q::Scratch;

    fn scratch(&self) -> Result<Q::Scratch> {
        if self.loaded || self.options.lengths() == crate::model::LengthModel::Exact {
            reserve_dense_working_memory(self.arm)?;
        }
        Q::Scratch::for_arm(self.arm)
    }

    fn outputs(&self) -> Vec<Output> {
        Q::declared(self.arm)
    }

    fn run(&self, scratch: &mut Q::Scratch, row: &mut Row<'_, '_>) -> Result<()> {
        let inputs = &row.inputs;
        let at = At {
            configuration: Configuration::new(
                self.arm,
                inputs.get(STIFFNESS),
                inputs.scalar(TENDON_LENGTH),
                self.options,
            ),
            loads: self.loaded.then(|| Loads {
                tip_force: Vector3::from_column_slice(inputs.get(TIP_FORCE)),
                gravity: Vector3::from_column_slice(inputs.get(GRAVITY)),
            }),
        };
        self.quantity.compute(&at, scratch, row)
    }

    fn run_chunk(&self, scratch: &mut Q::Scratch, chunk: &mut Chunk<'_, '_>) -> Result<()> {
        Q::compute_chunk(self, scratch, chunk)
    }
}

/// Copy the end-effector position and quaternion `[w, x, y, z]` of `pose`.
pub(super) fn write_tip(pose: &ArmPose, position: &mut [f64], quaternion: &mut [f64]) {
    let tip = pose.tip();
    position.copy_from_slice(tip.origin.as_slice());
    quaternion.copy_from_slice(&quaternion_parts(&tip.orientation));
}
