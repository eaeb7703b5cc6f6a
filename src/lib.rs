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

#![warn(missing_docs)]

pub mod active_set;
pub mod arm;
// The batch driver and the kernels serve the Python binding (and their own tests).
#[cfg_attr(not(feature = "python"), allow(dead_code))]
pub(crate) mod batch;
#[cfg_attr(not(feature = "python"), allow(dead_code))]
pub(crate) mod closed_form_lanes;
pub mod control;
pub mod convex;
pub mod disc;
pub mod error;
pub mod exact;
pub mod geometry;
pub mod gradients;
pub mod hessian;
pub mod interrupt;
pub mod inverse;
pub mod jet;
#[cfg_attr(not(feature = "python"), allow(dead_code))]
pub(crate) mod kernels;
pub(crate) mod lanes;
pub mod law;
pub mod law_segment;
pub mod lengths;
pub mod loaded;
mod memory;
pub mod model;
// One step's rate QP, used by `control`.
pub(crate) mod rates;
pub mod ring;
pub mod segment;
pub mod shaping;
pub mod simulate;
pub mod stability;
pub mod tension;
#[cfg(test)]
mod test_support;
pub mod validate;

#[cfg(feature = "python")]
mod python;

pub use arm::{ArmPose, Frame};
pub use batch::{set_threads, threads};
pub use error::{Error, Result};
pub use geometry::{ArmGeometry, SegmentGeometry};
pub use model::{Collisions, LengthModel, Model};
pub use ring::RingSums;
pub use segment::SegmentPose;
