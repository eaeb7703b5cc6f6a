//! The geometry and spring-law columns of the measurement model's Jacobian: no analytical
//! derivative of the equilibrium in the geometry exists, so each column is a central
//! difference of the predictions, the arm stepped either way built once per call.

use super::tracker::PREDICTIONS;
use crate::error::{Error, Result};
use crate::model::validate::named_options;
use crate::model::{ArmGeometry, SpringLaw};

/// A parameter of the arm that a calibration may free and the model differences.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GeometryParameter {
    /// A segment's rest length `l0`, mm.
    RestLength,
    /// A segment's spring-circle radius `R`, mm.
    SpringRadius,
    /// A segment's top-plate thickness, mm.
    PlateThickness,
    /// A segment's ring turned about its axis, rad.
    RingOffset,
    /// Coefficient `c[j]` of the polynomial law every segment shares, mm^-(j+1).
    SpringLaw,
}

named_options!(GeometryParameter, "geometry", {
    RestLength => "rest_length",
    SpringRadius => "spring_radius",
    PlateThickness => "plate_thickness",
    RingOffset => "ring_offset",
    SpringLaw => "spring_law",
});

/// One differenced column: which value, its step (in its units, `> 0`) and whether the
/// difference is central (`false`: one-sided, forward, where a step down would leave the
/// parameter's bounds, e.g. a plate thickness of 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeometryColumn {
    /// The parameter.
    pub parameter: GeometryParameter,
    /// The segment (0-based), or the law's coefficient.
    pub index: usize,
    /// The step.
    pub step: f64,
    /// Central, or one-sided forward.
    pub central: bool,
}

/// A column's stepped arms, built once per call: the difference quotient is
/// `(seen(plus) - seen(minus)) / span`, `minus` `None` for a one-sided column (the unstepped
/// arm). A column whose stepped arm does not exist (a step beyond the arm's allowed range) is
/// 0, as a failed step is.
pub(crate) struct Differenced {
    pub(crate) arms: Option<(ArmGeometry, Option<ArmGeometry>)>,
    pub(crate) span: f64,
}

/// The value a column steps, and the arm with that value changed to `value`.
struct Stepper<'a> {
    arm: &'a ArmGeometry,
    law: &'a [f64],
    column: GeometryColumn,
}

impl Stepper<'_> {
    fn value(&self) -> f64 {
        let segment = |i: usize| self.arm.segments()[i];
        let GeometryColumn { index, .. } = self.column;
        match self.column.parameter {
            GeometryParameter::RestLength => segment(index).rest_length,
            GeometryParameter::SpringRadius => segment(index).spring_radius,
            GeometryParameter::PlateThickness => segment(index).plate_thickness,
            // The ring's turn is stepped from where it is: a difference needs no origin.
            GeometryParameter::RingOffset => 0.0,
            GeometryParameter::SpringLaw => self.law[index],
        }
    }

    /// The arm rebuilt from its parts with the column's value at `value` (through the
    /// builders, so every check of a new arm applies).
    fn arm_at(&self, value: f64) -> Result<ArmGeometry> {
        let arm = self.arm;
        let (n, m) = (arm.n_segments(), arm.n_springs());
        let mut rest: Vec<f64> = arm.segments().iter().map(|s| s.rest_length).collect();
        let mut radius: Vec<f64> = arm.segments().iter().map(|s| s.spring_radius).collect();
        let plate: Vec<f64> = arm.segments().iter().map(|s| s.plate_radius).collect();
        let mut thickness: Vec<f64> = arm.segments().iter().map(|s| s.plate_thickness).collect();
        let mut angles = arm.spring_angles().to_vec();
        let mut laws: Vec<SpringLaw> = (0..n).map(|i| arm.law(i).clone()).collect();
        let index = self.column.index;
        match self.column.parameter {
            GeometryParameter::RestLength => rest[index] = value,
            GeometryParameter::SpringRadius => radius[index] = value,
            GeometryParameter::PlateThickness => thickness[index] = value,
            GeometryParameter::RingOffset => {
                for angle in &mut angles[index * m..(index + 1) * m] {
                    *angle += value;
                }
            }
            GeometryParameter::SpringLaw => {
                let mut coefficients = self.law.to_vec();
                coefficients[index] = value;
                laws = vec![SpringLaw::polynomial(&coefficients)?];
            }
        }
        let masses: Vec<f64> = (0..n).map(|i| arm.plate_mass(i)).collect();
        ArmGeometry::new(m, &rest, &radius, &plate)?
            .with_spring_angles(&angles, &vec![0.0; n])?
            .with_plate_thickness(&thickness)?
            .with_spring_laws(&laws)?
            .with_plate_masses(&masses)
    }
}

impl Differenced {
    /// The stepped arms of `column` of `arm`, whose shared polynomial law has coefficients
    /// `law` (mm^-(j+1); needed by the law's columns).
    pub(crate) fn new(arm: &ArmGeometry, law: &[f64], column: GeometryColumn) -> Result<Self> {
        let limit = match column.parameter {
            GeometryParameter::SpringLaw => law.len(),
            _ => arm.n_segments(),
        };
        if column.index >= limit {
            return Err(Error::InvalidArgument {
                argument: "geometry_index",
                message: format!(
                    "got {} for {}, allowed: 0 <= index < {limit}",
                    column.index,
                    column.parameter.name()
                ),
            });
        }
        if !(column.step.is_finite() && column.step > 0.0) {
            return Err(Error::invalid(
                "geometry_step",
                column.parameter.name().to_string(),
                column.step,
                "finite and > 0 (the parameter's units)",
            ));
        }
        let stepper = Stepper { arm, law, column };
        let value = stepper.value();
        let (high, low) = if column.central {
            (value + column.step, value - column.step)
        } else {
            (value + column.step, value)
        };
        let plus = stepper.arm_at(high);
        let minus = if column.central {
            stepper.arm_at(low).map(Some)
        } else {
            Ok(None)
        };
        let arms = match (plus, minus) {
            (Ok(plus), Ok(minus)) => Some((plus, minus)),
            // A step out of the arm's allowed range (a spring circle beyond its plate, a law
            // that stops stiffening): a column of zeros, as a failed step.
            (Err(error), _) | (_, Err(error)) if is_bad_input(&error) => None,
            (Err(error), _) | (_, Err(error)) => return Err(error),
        };
        Ok(Differenced {
            arms,
            span: high - low,
        })
    }
}

/// Whether `error` says the input has no answer (a pose, an arm, a derivative) rather than
/// that a computation failed or was stopped: a step that meets it makes its column 0.
pub(crate) fn is_bad_input(error: &Error) -> bool {
    !matches!(
        error.root(),
        Error::Solver(_) | Error::Interrupted | Error::OutOfMemory { .. }
    )
}

/// One difference quotient, `(plus - minus) / span`, into column `column` of a
/// `PREDICTIONS x width` row-major Jacobian.
pub(crate) fn write_quotient(
    plus: &[f64; PREDICTIONS],
    minus: &[f64; PREDICTIONS],
    span: f64,
    column: usize,
    width: usize,
    jacobian: &mut [f64],
) {
    for row in 0..PREDICTIONS {
        jacobian[row * width + column] = (plus[row] - minus[row]) / span;
    }
}
