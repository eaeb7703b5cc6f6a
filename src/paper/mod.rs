//! The paper's model in closed form (Sec. II-III): one ring's stiffness sums, one segment's
//! equilibrium and pose at a fixed length, the segment lengths as springs in series under the
//! tendon, the tendon force, and the plate frames composed into the end-effector pose.
//!
//! - `ring.rs`: [`RingSums`], a ring's `A`, `b` and `K_eq` (Eq. 15-17), with the free bending
//!   of Eq. 14 and the relaxed axial stiffness `K_eff` they give.
//! - `segment.rs`: [`SegmentPose`], one segment's tip, quaternion and rotation (Eq. 11-12,
//!   32-33), spring vectors and lengths (Eq. 34-35) and energy (Eq. 13); the matrices `A`, `B`
//!   of Eq. 15-16 ([`equilibrium_matrices`]).
//! - `lengths.rs`: the segment lengths as springs in series (Eq. 17-18), the shortest tendon
//!   they admit, and their derivatives.
//! - `tension.rs`: the tendon force as the tension of the reported pose, `F = -dE/dl_t`, and
//!   its response for the Jacobian.
//! - `frames.rs`: [`Frame`], the plates' frames composed base first (Eq. 5).
//! - `real.rs`: `Real`, the number type all of the closed form's arithmetic is written in once:
//!   `f64` for one configuration, four lanes side by side for the vectorised forward, the same
//!   bits either way.
//!
//! The plate-collision limit itself (Eq. 3) is the segment geometry's
//! ([`crate::model::SegmentGeometry::max_inclination_sine`]); what each model does at it,
//! the paper's radial projection (Sec. III-A) among them, is [`crate::kinematics::solve_segment`].

mod frames;
mod lengths;
mod real;
mod ring;
mod segment;
mod tension;

pub use frames::Frame;
pub(crate) use frames::{quaternion_parts, Placement};
pub(crate) use lengths::{
    axial_admissible, series_compliance, series_force, series_length, tendon_admissible,
};
pub use lengths::{shortest_tendon, springs_in_series, springs_in_series_derivatives};
pub(crate) use real::{squared, Real};
pub use ring::{check_conditioning, RingSums, MAX_CONDITION};
pub(crate) use ring::{direct_forms_hold, free_bending, RingMoments};
pub use segment::{bending_scale, equilibrium_matrices, SegmentPose};
pub(crate) use segment::{bending_shortening, EnergySum};
pub use tension::{axial_force, axial_response, SegmentState};
pub(crate) use tension::{free_pull, tension_share, CompressionSums};
