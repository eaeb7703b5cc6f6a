//! The stiffness that brings the end effector to a target (Problem 2.2): by control, step by
//! step, or directly.
//!
//! - `controller.rs`: [`StiffnessController`], the paper's controller of one segment
//!   (Sec. IV, Eq. 20-21, 27) and its extension to several.
//! - `rates.rs`: one step's rates as a small QP (bounds within a horizon, the rate limit, the
//!   damped fit, the plate-limit barrier, the null-space drift).
//! - `shaping.rs`: [`StiffnessTask`], the tip stiffness as a second task in the freedom the
//!   position task leaves.
//! - `simulate.rs`: [`simulate`], the quasi-static closed loop (Sec. IV-A, V-B).
//! - `inverse.rs`: the direct solves: the ring that holds a tip at a fixed length
//!   ([`ring_for_tip`]), the reachable boundary ([`reach_along`]), the whole arm's stiffness
//!   for a target ([`solve_arm_stiffness`]).

mod controller;
mod inverse;
mod rates;
mod shaping;
mod simulate;

pub use controller::{
    auto_rate_limit, ControlScratch, ControllerSettings, RateLimit, StepInfo, StiffnessController,
};
pub use inverse::{
    reach_along, ring_for_tip, solve_arm_stiffness, ArmSolution, ArmSolve, SpringBounds,
    TendonChoice,
};
pub use rates::{ControlMethod, BOUND_HORIZON, DEFAULT_DAMPING};
pub use shaping::{DriftStep, StiffnessResiduals, StiffnessTask};
pub use simulate::{
    several_segments_unreachable, simulate, simulate_checked, single_segment_unreachable, Observer,
    Outcome, Progress, SimulationSettings, Trajectory, DEFAULT_MAX_RECORDS, MAX_STEPS,
};
