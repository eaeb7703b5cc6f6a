//! The measurement model's kernel ([`crate::measurement`]) over a batch of samples: inputs
//! `(stiffness [n_segments * n_springs], tendon_reading)` and, where tip forces are known,
//! `tip_force [3]` (N, tracker's frame); outputs the tracker's predictions and, with
//! `derivatives`, their Jacobians in every column of
//! [`crate::measurement::Columns`].

use nalgebra::Vector3;

use super::kernel::{Kernel, Output, Row};
use crate::error::Result;
use crate::measurement::{MeasurementModel, MeasurementScratch, Sample, PREDICTIONS};

/// The inputs of a [`MeasurementKernel`], in order.
const STIFFNESS: usize = 0;
const TENDON_READING: usize = 1;
const TIP_FORCE: usize = 2;

/// The output slots.
const POSITION: usize = 0;
const QUATERNION: usize = 1;
const TENDON_FORCE: usize = 2;
const POSITION_JACOBIAN: usize = 3;
const QUATERNION_JACOBIAN: usize = 4;
const TENDON_FORCE_JACOBIAN: usize = 5;

/// The measurement model over samples.
pub(crate) struct MeasurementKernel<'a> {
    pub model: MeasurementModel<'a>,
    /// Whether the samples carry a `tip_force` input.
    pub tip_forces: bool,
    /// Whether to compute the Jacobians.
    pub derivatives: bool,
}

impl Kernel for MeasurementKernel<'_> {
    type Scratch = (MeasurementScratch, Vec<f64>);

    fn scratch(&self) -> Result<Self::Scratch> {
        let width = self.model.columns().count();
        let jacobian = vec![
            0.0;
            if self.derivatives {
                PREDICTIONS * width
            } else {
                0
            }
        ];
        Ok((MeasurementScratch::new(self.model.arm()), jacobian))
    }

    fn outputs(&self) -> Vec<Output> {
        let mut outputs = vec![
            Output::real("position", &[3]),
            Output::real("quaternion", &[4]),
            Output::real("tendon_force", &[]),
        ];
        if self.derivatives {
            let width = self.model.columns().count();
            outputs.extend([
                Output::real("position_jacobian", &[3, width]),
                Output::real("quaternion_jacobian", &[4, width]),
                Output::real("tendon_force_jacobian", &[width]),
            ]);
        }
        outputs
    }

    fn run(&self, scratch: &mut Self::Scratch, row: &mut Row<'_, '_>) -> Result<()> {
        let (memory, jacobian) = scratch;
        let inputs = &row.inputs;
        let sample = Sample {
            stiffness: inputs.get(STIFFNESS),
            tendon_reading: inputs.scalar(TENDON_READING),
            tip_force: self
                .tip_forces
                .then(|| Vector3::from_column_slice(inputs.get(TIP_FORCE))),
        };
        let mut predictions = [0.0; PREDICTIONS];
        let wanted = self.derivatives.then_some(jacobian.as_mut_slice());
        self.model
            .predict(&sample, memory, &mut predictions, wanted)?;
        let [position, quaternion, force] = row.get_disjoint([POSITION, QUATERNION, TENDON_FORCE]);
        position.copy_from_slice(&predictions[..3]);
        quaternion.copy_from_slice(&predictions[3..7]);
        force[0] = predictions[7];
        if self.derivatives {
            let width = jacobian.len() / PREDICTIONS;
            let [by_position, by_quaternion, by_force] = row.get_disjoint([
                POSITION_JACOBIAN,
                QUATERNION_JACOBIAN,
                TENDON_FORCE_JACOBIAN,
            ]);
            by_position.copy_from_slice(&jacobian[..3 * width]);
            by_quaternion.copy_from_slice(&jacobian[3 * width..7 * width]);
            by_force.copy_from_slice(&jacobian[7 * width..]);
        }
        Ok(())
    }
}
