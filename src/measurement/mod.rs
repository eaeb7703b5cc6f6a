//! The measurement model of a calibration: what a motion-capture tracker sees of an arm (the
//! tracked marker's position and axes in the tracker's frame, and the tendon force) at each
//! sample, and the Jacobian of those predictions in every parameter a calibration may free.
//!
//! - `frames.rs`: the rotation algebra (quaternion products, the exponential of a rotation
//!   vector and its left Jacobian, the derivative of a rotated vector).
//! - `tracker.rs`: [`Tracker`], the registration, marker and encoder zero, and the chain rule
//!   from the tip plate's pose to the predictions ([`Columns`] lays out the Jacobian).
//! - `plate.rs`: the tip plate's pose and its derivatives in stiffness, tendon and tip force
//!   from the core's forward kinematics and Jacobian.
//! - `geometry.rs`: [`GeometryColumn`], the geometry and law columns, central differences of
//!   the predictions with the stepped arms built once per [`MeasurementModel`].
//!
//! Analytic: the stiffness, the tendon offset, the registration (through the tip force the
//! arm feels, too), the marker's point and axes. Differenced: the geometry (rest length,
//! spring radius, plate thickness, ring offset per segment) and the polynomial law's
//! coefficients.

pub mod frames;
mod geometry;
mod plate;
#[cfg(test)]
mod tests;
mod tracker;

use nalgebra::Vector3;

use geometry::{is_bad_input, write_quotient, Differenced};
pub use geometry::{GeometryColumn, GeometryParameter};
pub use plate::{plate_jacobian, plate_pose, PlateScratch};
pub use tracker::{Columns, PlateDerivatives, PlatePose, Tracker, TrackerFrames, PREDICTIONS};

use crate::error::{Error, Result};
use crate::kinematics::ArmPose;
use crate::loaded::Loads;
use crate::model::{validate, ArmGeometry, Configuration, Model};

/// One sample's inputs.
#[derive(Debug, Clone, Copy)]
pub struct Sample<'a> {
    /// The setting's stiffness, `n_segments * n_springs` N/mm, segment-major.
    pub stiffness: &'a [f64],
    /// The tendon encoder's reading, mm (the tendon is this plus the tracker's offset).
    pub tendon_reading: f64,
    /// A known force on the end effector, N, in the tracker's frame.
    pub tip_force: Option<Vector3<f64>>,
}

/// The measurement model of one call: the arm, the physics, gravity (m/s^2, base frame),
/// the tracker, and the geometry columns to difference with their stepped arms.
pub struct MeasurementModel<'a> {
    arm: &'a ArmGeometry,
    model: Model,
    gravity: Option<Vector3<f64>>,
    frames: TrackerFrames,
    differenced: Vec<Differenced>,
}

/// Working memory of [`MeasurementModel::predict`].
pub struct MeasurementScratch {
    plate: PlateScratch,
    /// The pose of a stepped arm (every stepped arm has the arm's segments).
    stepped: ArmPose,
}

impl MeasurementScratch {
    /// Memory for `arm`'s samples.
    pub fn new(arm: &ArmGeometry) -> Self {
        MeasurementScratch {
            plate: PlateScratch::new(arm),
            stepped: ArmPose::new(arm),
        }
    }
}

impl<'a> MeasurementModel<'a> {
    /// The model of `arm` (its shared polynomial law's coefficients `law`, mm^-(j+1), where
    /// a column steps them) seen by `tracker`, its Jacobian's geometry columns `columns`.
    pub fn new(
        arm: &'a ArmGeometry,
        model: Model,
        gravity: Option<Vector3<f64>>,
        tracker: Tracker,
        columns: &[GeometryColumn],
        law: &[f64],
    ) -> Result<Self> {
        check_finite("gravity", gravity.iter().flat_map(|g| g.iter()))?;
        check_finite(
            "registration",
            tracker
                .registration_rotation
                .iter()
                .chain(tracker.translation.iter())
                .chain(tracker.registration_reference.iter()),
        )?;
        check_finite("marker_offset", tracker.marker_offset.iter())?;
        check_finite(
            "marker_rotation",
            tracker
                .marker_rotation
                .iter()
                .chain(tracker.marker_reference.iter()),
        )?;
        check_finite("tendon_offset", std::iter::once(&tracker.tendon_offset))?;
        check_finite("spring_law", law.iter())?;
        let differenced = columns
            .iter()
            .map(|&column| Differenced::new(arm, law, column))
            .collect::<Result<Vec<_>>>()?;
        Ok(MeasurementModel {
            arm,
            model,
            gravity,
            frames: TrackerFrames::new(tracker),
            differenced,
        })
    }

    /// The arm at the model's parameters.
    pub fn arm(&self) -> &ArmGeometry {
        self.arm
    }

    /// The layout of a sample's Jacobian.
    pub fn columns(&self) -> Columns {
        Columns {
            n_stiffness: self.arm.n_stiffness(),
            n_geometry: self.differenced.len(),
        }
    }

    /// The loads a sample puts on the arm (base frame), `None` for an unloaded call (neither
    /// a tip force nor gravity).
    fn loads(&self, sample: &Sample<'_>) -> Option<Loads> {
        let tip_force = sample.tip_force.map(|f| self.frames.base_force(&f));
        (tip_force.is_some() || self.gravity.is_some()).then(|| Loads {
            tip_force: tip_force.unwrap_or_else(Vector3::zeros),
            gravity: self.gravity.unwrap_or_else(Vector3::zeros),
        })
    }

    /// What the tracker sees of `arm` at `sample`, as `Arm.forward` poses it.
    fn seen_by(
        &self,
        arm: &ArmGeometry,
        sample: &Sample<'_>,
        pose: &mut ArmPose,
    ) -> Result<[f64; PREDICTIONS]> {
        let tendon = self.frames.tendon_length(sample.tendon_reading);
        let configuration = Configuration::new(arm, sample.stiffness, tendon, self.model);
        let plate = plate_pose(&configuration, self.loads(sample), pose)?;
        Ok(self.frames.seen(&plate))
    }

    /// One sample's predictions (position mm, quaternion, tendon force N: tracker's frame)
    /// into `predictions`, and with `jacobian` (`PREDICTIONS x columns().count()`,
    /// row-major) their Jacobian: analytic columns at the pose `Arm.jacobian` computes, the
    /// geometry columns differenced. A step that leaves the arm without a pose makes its
    /// column 0 for this sample.
    pub fn predict(
        &self,
        sample: &Sample<'_>,
        scratch: &mut MeasurementScratch,
        predictions: &mut [f64; PREDICTIONS],
        jacobian: Option<&mut [f64]>,
    ) -> Result<()> {
        let Some(jacobian) = jacobian else {
            *predictions = self.seen_by(self.arm, sample, scratch.plate.pose())?;
            return Ok(());
        };
        let columns = self.columns();
        let width = columns.count();
        if jacobian.len() != PREDICTIONS * width {
            return Err(Error::InvalidArgument {
                argument: "jacobian",
                message: format!(
                    "got {} values, expected {PREDICTIONS} x {width}",
                    jacobian.len()
                ),
            });
        }
        let tendon = self.frames.tendon_length(sample.tendon_reading);
        let configuration = Configuration::new(self.arm, sample.stiffness, tendon, self.model);
        let loads = self.loads(sample);
        let (plate, derivatives) = plate_jacobian(&configuration, loads, &mut scratch.plate)?;
        *predictions = self.frames.seen(&plate);
        self.frames.chain(
            &plate,
            &derivatives,
            sample.tip_force.as_ref(),
            columns,
            jacobian,
        );
        // A one-sided column steps from the unstepped pose as `Arm.forward` computes it
        // (unloaded under a nonlinear law `Arm.jacobian` solves the loaded equilibrium).
        let mut unstepped = None;
        for (c, column) in self.differenced.iter().enumerate() {
            let at = columns.geometry() + c;
            let quotient = match &column.arms {
                None => None,
                Some((plus, minus)) => {
                    let high = self.seen_by(plus, sample, &mut scratch.stepped);
                    let low = match minus {
                        Some(minus) => self.seen_by(minus, sample, &mut scratch.stepped),
                        None if loads.is_none() && !self.arm.is_linear() => unstepped
                            .get_or_insert_with(|| {
                                self.seen_by(self.arm, sample, &mut scratch.stepped)
                            })
                            .clone(),
                        None => Ok(*predictions),
                    };
                    match (high, low) {
                        (Ok(high), Ok(low)) => Some((high, low)),
                        (Err(error), _) | (_, Err(error)) if is_bad_input(&error) => None,
                        (Err(error), _) | (_, Err(error)) => return Err(error),
                    }
                }
            };
            match quotient {
                Some((high, low)) => write_quotient(&high, &low, column.span, at, width, jacobian),
                None => (0..PREDICTIONS).for_each(|row| jacobian[row * width + at] = 0.0),
            }
        }
        Ok(())
    }
}

/// Every value finite, or the error naming `argument` and the component.
fn check_finite<'v>(argument: &'static str, values: impl Iterator<Item = &'v f64>) -> Result<()> {
    validate::check_finite(
        argument,
        values,
        |index| format!("component {index}"),
        "finite",
    )
}
