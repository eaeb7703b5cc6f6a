//! The kernels of one segment at a time: the paper's `A` and `B` (Eq. 15-16) at each
//! segment's length, the twist and shear stability of each segment's pose, and, over tip
//! positions or directions instead of configurations, the energy landscape (Eq. 13) and the
//! reachable boundary.

use nalgebra::Vector2;

use super::arm_kernel::{declare_outputs, At, Declared, Quantity};
use super::kernel::{InputRow, Kernel, Output, Row};
use crate::control::{reach_along, SpringBounds};
use crate::error::{Error, Result};
use crate::exact::segment_stability;
use crate::kinematics::{segment_lengths, ArmPose};
use crate::model::validate::check_stiffness;
use crate::model::{ArmGeometry, Quantity as ModelQuantity, SegmentGeometry};
use crate::paper::{equilibrium_matrices, SegmentPose};

/// `equilibrium_matrices`: the paper's `A` (2x2, row-major) and `B` (2) of every segment at its
/// length under the tendon (Eq. 15-16).
pub(crate) struct Equilibrium;

declare_outputs!(Equilibrium, |arm| {
    A: real "A" [arm.n_segments(), 2, 2],
    B: real "B" [arm.n_segments(), 2],
});

impl Quantity for Equilibrium {
    type Scratch = ArmPose;

    fn compute(&self, at: &At<'_>, pose: &mut ArmPose, out: &mut Row<'_, '_>) -> Result<()> {
        let arm = at.arm;
        at.supports(ModelQuantity::EquilibriumMatrices)?;
        segment_lengths(&at.configuration, pose)?;
        let [a_out, b_out] = out.get_disjoint([Self::A, Self::B]);
        for i in 0..arm.n_segments() {
            let (a, b) = equilibrium_matrices(&pose.sums[i], &arm.segments()[i], pose.lengths()[i]);
            a_out[4 * i..4 * i + 4].copy_from_slice(&[a[(0, 0)], a[(0, 1)], a[(1, 0)], a[(1, 1)]]);
            b_out[2 * i..2 * i + 2].copy_from_slice(&[b.x, b.y]);
        }
        Ok(())
    }
}

/// `stability`: each segment's energy gradient and Hessian in the twist and shear its
/// constraints forbid (`exact::segment_stability`), with the torsion and shear stiffness the structure
/// must add.
pub(crate) struct Stability;

declare_outputs!(Stability, |arm| {
    TORQUE: real "torque" [arm.n_segments()],
    SHEAR_FORCE: real "shear_force" [arm.n_segments(), 2],
    TORSIONAL: real "torsional_stiffness" [arm.n_segments()],
    SHEAR: real "shear_stiffness" [arm.n_segments(), 2, 2],
    TWIST_SHEAR: real "twist_shear" [arm.n_segments(), 2],
    TORSION_REQUIRED: real "torsion_required" [arm.n_segments()],
    SHEAR_REQUIRED: real "shear_required" [arm.n_segments()],
});

impl Quantity for Stability {
    type Scratch = ArmPose;

    fn compute(&self, at: &At<'_>, pose: &mut ArmPose, out: &mut Row<'_, '_>) -> Result<()> {
        at.forward_for(ModelQuantity::Stability, pose)?;
        let arm = at.arm;
        let m = arm.n_springs();
        let [torque, shear_force, torsional, shear, twist_shear, torsion_required, shear_required] =
            out.get_disjoint([
                Self::TORQUE,
                Self::SHEAR_FORCE,
                Self::TORSIONAL,
                Self::SHEAR,
                Self::TWIST_SHEAR,
                Self::TORSION_REQUIRED,
                Self::SHEAR_REQUIRED,
            ]);
        for i in 0..arm.n_segments() {
            let terms = segment_stability(
                &arm.segments()[i],
                arm.directions(i),
                &at.stiffness[i * m..(i + 1) * m],
                &pose.segments[i],
                i,
            )?;
            let (g, h) = (terms.gradient, terms.hessian);
            torque[i] = g[0];
            shear_force[2 * i..2 * i + 2].copy_from_slice(&[g[1], g[2]]);
            torsional[i] = h[(0, 0)];
            shear[4 * i..4 * i + 4].copy_from_slice(&[h[(1, 1)], h[(1, 2)], h[(2, 1)], h[(2, 2)]]);
            twist_shear[2 * i..2 * i + 2].copy_from_slice(&[h[(0, 1)], h[(0, 2)]]);
            torsion_required[i] = terms.torsion_required();
            shear_required[i] = terms.shear_required();
        }
        Ok(())
    }
}

/// A kernel with one scalar output, `value` of each configuration's inputs.
pub(crate) struct Pointwise<F> {
    name: &'static str,
    value: F,
}

impl<F: Fn(&InputRow<'_>) -> Result<f64> + Sync> Kernel for Pointwise<F> {
    type Scratch = ();

    fn scratch(&self) -> Result<()> {
        Ok(())
    }

    fn outputs(&self) -> Vec<Output> {
        vec![Output::real(self.name, &[])]
    }

    fn run(&self, _: &mut (), row: &mut Row<'_, '_>) -> Result<()> {
        row.get(0)[0] = (self.value)(&row.inputs)?;
        Ok(())
    }
}

/// `energy_landscape`: Eq. 13 of one segment at tip `(x, y)` (mm) and length `d` (mm), with
/// inputs `(ring [n_springs], d, x, y)`. NaN where no pose exists (`x^2 + y^2 > d^2`).
pub(crate) fn landscape<'a>(
    geometry: SegmentGeometry,
    directions: &'a [[f64; 2]],
) -> Pointwise<impl Fn(&InputRow<'_>) -> Result<f64> + Sync + 'a> {
    let value = move |inputs: &InputRow<'_>| -> Result<f64> {
        let ring = inputs.get(0);
        let (d, x, y) = (inputs.scalar(1), inputs.scalar(2), inputs.scalar(3));
        for (index, &k) in ring.iter().enumerate() {
            check_stiffness("stiffness", format!("spring {}", index + 1), k)?;
        }
        if !(d.is_finite() && d > 0.0) {
            return Err(Error::invalid("length", "", d, "finite and > 0 mm"));
        }
        for (name, value) in [("x", x), ("y", y)] {
            if !value.is_finite() {
                return Err(Error::invalid(name, "", value, "finite (mm)"));
            }
        }
        Ok(if x * x + y * y <= d * d {
            let pose = SegmentPose {
                length: d,
                s: Vector2::new(x, y) / d,
                at_limit: false,
            };
            pose.energy(&geometry, ring, directions)
        } else {
            f64::NAN
        })
    };
    Pointwise {
        name: "energy",
        value,
    }
}

/// `reach_boundary`: [`reach_along`] for a batch of directions (input: angle, rad).
pub(crate) fn reach<'a>(
    geometry: SegmentGeometry,
    directions: &'a [[f64; 2]],
    bounds: SpringBounds<'a>,
    length: f64,
) -> Pointwise<impl Fn(&InputRow<'_>) -> Result<f64> + Sync + 'a> {
    Pointwise {
        name: "reach",
        value: move |inputs: &InputRow<'_>| {
            reach_along(&geometry, directions, bounds, length, inputs.scalar(0))
        },
    }
}
