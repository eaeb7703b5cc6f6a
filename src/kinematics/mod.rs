//! Forward kinematics (Problem 2.1) of the whole arm in every model: from one configuration
//! (every spring's stiffness and the tendon length) to the equilibrium pose, by the paper's
//! closed form (`crate::paper`), the exact minimum (`crate::exact`) or, under loads or a
//! nonlinear law, the loaded equilibrium (`crate::loaded`), as the [`crate::model::Model`]
//! says.
//!
//! - `segment.rs`: [`solve_segment`], one segment's bending at a fixed length (Eq. 14), with
//!   the plate-collision limit (Eq. 3) treated as the model says.
//! - `lengths.rs`: [`segment_lengths`], the lengths under the tendon (Eq. 6, 17-18, or the
//!   exact minimum's).
//! - `forward.rs`: [`forward`] and [`forward_loaded`], the whole pose with its frames
//!   composed (Eq. 5), and the checks every pose passes.
//! - `pose.rs`: [`ArmPose`], the equilibrium they write.

mod forward;
mod lengths;
mod pose;
mod segment;

pub(crate) use forward::misses_the_tendon;
pub use forward::{forward, forward_loaded, forward_loaded_pose};
#[cfg(test)]
pub(crate) use lengths::law_lengths_by_force_search_for_tests;
pub use lengths::segment_lengths;
pub use pose::ArmPose;
pub use segment::solve_segment;
pub(crate) use segment::{beyond_limit, onto_limit};
