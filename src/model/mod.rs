//! The arm and the model of a call (Sec. II): what an arm is, how its springs pull, which
//! physics a call asks for, and which inputs are allowed.
//!
//! - `geometry.rs`: [`ArmGeometry`] (segments, rings, plates, masses, spring laws; built,
//!   validated and read here) and [`SegmentGeometry`] with the plate-collision limit
//!   `sin(inclination) <= d / (2 R_o)` (Eq. 3).
//! - `configuration.rs`: [`Configuration`], one configuration's inputs (arm, stiffness,
//!   tendon length, model): what every per-configuration function takes.
//! - `law.rs`: [`SpringLaw`], the force of one spring of unit stiffness (linear, Eq. 7, or
//!   stiffening: polynomial or tabulated).
//! - `options.rs`: [`Model`], the physics of a call (how the tendon's shortening is shared,
//!   Eq. 17-18 or the exact minimum; how Eq. 3 is treated), and [`Model::supports`], the one
//!   table of which quantity is built for which model, spring law and loads.
//! - [`validate`]: every input's allowed range, checked once, in one place.

mod configuration;
mod geometry;
mod law;
mod options;
pub mod validate;

pub use configuration::Configuration;
pub(crate) use geometry::SMALLEST_SQUARE;
pub use geometry::{default_spring_angles, length_2d, length_of, ArmGeometry, SegmentGeometry};
pub use law::{SpringLaw, Table, FINITE_OVER, MOST_COEFFICIENTS};
pub use options::{Collisions, LengthModel, Model, Quantity};
