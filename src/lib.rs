//! stiffarm: kinematics and stiffness control of segmented tunable-stiffness continuum
//! manipulators (Sec. II-III of *Forward Kinematics and Control of a Segmented
//! Tunable-Stiffness 3-D Continuum Manipulator*).
//!
//! Pure Rust; the Python bindings live in the `python` module behind the `python` cargo feature, so
//! `cargo test` needs no Python.
//!
//! Units: mm, N/mm, N, N mm. Spring `v` (1-based) is stored at index `j = v - 1` and by default
//! sits at `theta = 2 pi j / N_v` (spring 1 on +x; the paper prints `2 pi v / N_v`, the same
//! ring turned by one spring); segments run from the base (index 0) to the tip.
//!
//! # Where the paper is
//!
//! Each module uses only those above it in this list (`.ci/module_cycles.py` checks that no
//! import runs the other way round):
//!
//! - [`error`], [`interrupt`], [`jet`] and the crate's `memory`: the one error type, stopping a
//!   long computation, second-order jets (values with their exact gradient and Hessian), and
//!   memory asked for before it is used.
//! - [`model`]: the arm (Sec. II: segments, rings, plates, the collision limit of Eq. 3), its
//!   spring law, the [`Model`] of a call, every input's allowed range.
//! - [`solvers`]: the convex programs (clarabel, and an active-set solver for small QPs).
//! - [`paper`]: the paper's closed form (Sec. III): ring sums (Eq. 15-17), one segment's pose
//!   and energy (Eq. 11-16, 32-35), springs in series (Eq. 17-18), the tendon force, the frames
//!   (Eq. 5).
//! - [`exact`]: exact physics where the paper approximates: the minimum on the collision disc,
//!   the exact lengths, nonlinear spring laws, the stability the constraints hide.
//! - [`loaded`]: the equilibrium under a tip force and gravity, and its derivatives.
//! - [`kinematics`]: forward kinematics (Problem 2.1) of the whole arm in every model.
//! - [`derivatives`]: the control matrix (Eq. 19), the tip sensitivity (Eq. 26), the Jacobian,
//!   `dM/dK`, the Hessian.
//! - [`control`]: the stiffness controller (Sec. IV, Eq. 20-31), its simulation, and the direct
//!   stiffness solves (Problem 2.2).
//! - [`measurement`]: what a motion-capture tracker sees of the arm (a calibration's
//!   measurement model) and its Jacobian in every parameter a calibration may free.
//! - `vectorised` (crate-internal): the batch driver and the kernels of the vectorised API,
//!   and the four-lane closed form; `python`: the binding layer over them.

#![warn(missing_docs)]

pub mod control;
pub mod derivatives;
pub mod error;
pub mod exact;
pub mod interrupt;
pub mod jet;
pub mod kinematics;
pub mod loaded;
pub mod measurement;
mod memory;
pub mod model;
pub mod paper;
pub mod solvers;
#[cfg(test)]
mod test_support;
// The batch driver and the kernels serve the Python binding (and their own tests).
#[cfg_attr(not(feature = "python"), allow(dead_code, unused_imports))]
pub(crate) mod vectorised;

#[cfg(feature = "python")]
mod python;

pub use error::{Error, Result};
pub use kinematics::ArmPose;
pub use model::{ArmGeometry, Collisions, Configuration, LengthModel, Model, SegmentGeometry};
pub use paper::{Frame, RingSums, SegmentPose};
pub use vectorised::{set_threads, threads};
