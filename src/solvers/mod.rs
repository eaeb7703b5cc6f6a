//! The convex programs the library solves: the controller's bounded least squares (Eq. 21),
//! the direct stiffness solves and the whole-arm energy program of the exact lengths.
//!
//! - `convex.rs`: the one adapter for clarabel: [`BoxQp`], [`RepeatedBoxQp`] and the
//!   whole-arm SOCP ([`solve_arm_program`], the exact force search's oracle).
//! - `active_set.rs`: an exact active-set solver for the controller's small dense box QPs,
//!   clarabel their fallback.

mod active_set;
mod convex;

pub use convex::{solve_arm_program, BoxQp, QpOutcome, RepeatedBoxQp, SegmentProblem};
