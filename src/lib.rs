//! stiffarm: kinematics and stiffness control of segmented tunable-stiffness continuum
//! manipulators (Sec. II-III of the paper in `../shared/paper`).
//!
//! Pure Rust; the Python bindings live in [`python`] behind the `python` cargo feature, so
//! `cargo test` needs no Python.
//!
//! Units: mm, N/mm, N, N mm. Spring `v` (1-based) sits at `theta_v = 2 pi v / N_v` and is stored
//! at index `v - 1`; segments run from the base (index 0) to the tip.

pub mod arm;
pub mod batch;
pub mod control;
pub mod error;
pub mod exact;
pub mod geometry;
pub mod gradients;
pub mod inverse;
pub mod kernels;
pub mod lengths;
#[cfg(test)]
mod properties;
pub mod qp;
pub mod segment;
pub mod simulate;

#[cfg(feature = "python")]
mod python;

pub use arm::{ArmPose, ForwardOptions, Frame};
pub use error::{Error, Result};
pub use geometry::{ArmGeometry, SegmentGeometry};
pub use lengths::LengthModel;
pub use segment::{RingSums, SegmentPose, Workspace};
