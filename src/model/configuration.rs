//! [`Configuration`]: the inputs of Problem 2.1 for one pose of one arm.

use super::geometry::ArmGeometry;
use super::options::{Model, Quantity};
use crate::error::Result;

/// One configuration of an arm: what every per-configuration function of the core takes
/// (forward kinematics, the derivatives, the Hessian): the arm, every spring's stiffness,
/// the tendon's length and the model of the call.
///
/// ```
/// use stiffarm::{ArmGeometry, Configuration, Model};
/// let arm = ArmGeometry::new(6, &[31.0; 3], &[25.0; 3], &[63.0; 3]).unwrap();
/// let stiffness = [1.0; 18];
/// let configuration = Configuration::new(&arm, &stiffness, 80.0, Model::exact());
/// assert_eq!(configuration.stiffness.len(), arm.n_stiffness());
/// ```
#[derive(Debug, Clone, Copy)]
pub struct Configuration<'a> {
    /// The arm: its segments, rings and spring laws.
    pub arm: &'a ArmGeometry,
    /// `n_segments * n_springs` values, N/mm, segment-major (segment 0 is the base).
    pub stiffness: &'a [f64],
    /// The tendon's length from base to tip, mm.
    pub tendon_length: f64,
    /// The physics of the call: how the lengths are shared and the plates treated.
    pub model: Model,
}

impl<'a> Configuration<'a> {
    /// The configuration of `arm` at `stiffness` (N/mm) and `tendon_length` (mm) under
    /// `model`; checked where it is used (`crate::kinematics::segment_lengths`).
    pub fn new(
        arm: &'a ArmGeometry,
        stiffness: &'a [f64],
        tendon_length: f64,
        model: Model,
    ) -> Self {
        Self {
            arm,
            stiffness,
            tendon_length,
            model,
        }
    }

    /// Whether this configuration's model builds `quantity` for the arm's spring law, with
    /// or without loads ([`Model::supports`]).
    pub fn supports(&self, quantity: Quantity, loaded: bool) -> Result<()> {
        self.model.supports(quantity, self.arm.is_linear(), loaded)
    }
}
