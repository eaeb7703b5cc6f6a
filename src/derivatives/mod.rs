//! Analytical derivatives of the equilibrium (Sec. IV and beyond): the control matrix and the
//! tip sensitivity of one segment, the whole arm's Jacobian, the derivative of `M`, and the
//! tip position's Hessian.
//!
//! - `segment.rs`: [`control_matrix`], the paper's `M` (Eq. 19), and
//!   [`bending_derivatives`], `ds/dk` and `ds/dd` at a fixed length (Eq. 25-26, and the slide
//!   along the plate limit where it binds).
//! - `jacobian.rs`: [`jacobian`], the end-effector pose's and the tendon force's derivatives
//!   in every stiffness and the tendon length, composed through the frames (Eq. 5);
//!   [`position_jacobian`] and [`plate_limit_margins`] for the controller.
//! - `control_matrix_derivative.rs`: [`control_matrix_derivative`], `dM/dK` at equilibrium.
//! - `hessian.rs`: [`position_hessian`], the tip position's second derivatives: Eq. 14 and 18
//!   differentiated twice in the paper model, the loaded equilibrium's implicit derivatives
//!   (`crate::loaded`) in the exact one.

mod control_matrix_derivative;
mod hessian;
mod jacobian;
mod segment;

pub use crate::loaded::{HessianOut, Sensitivity};
pub use control_matrix_derivative::control_matrix_derivative;
pub use hessian::{position_hessian, HessianScratch};
pub use jacobian::{
    jacobian, plate_limit_margins, position_jacobian, JacobianOut, JacobianScratch,
    PositionJacobian,
};
pub use segment::{bending_derivatives, control_matrix};
