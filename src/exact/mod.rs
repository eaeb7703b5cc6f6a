//! Exact physics where the paper approximates (the docs' physics page): the minimum of the
//! energy under the paper's constraints where the closed form takes a shortcut, and what those
//! constraints hide.
//!
//! - `disc.rs`: [`disc_minimum`], the bending that minimises a segment's energy (Eq. 13) on its
//!   collision disc `|s| <= sigma(d) = min(d / (2 R_o), 1)` (Eq. 3), instead of the radial
//!   projection, and [`DiscKkt`], its optimality system, which differentiates it.
//! - `lengths.rs`: the segment lengths that minimise the whole arm's energy under the tendon
//!   (a monotone search on the tendon force), instead of springs in series with
//!   `K_eq = sum k` (Eq. 17-18).
//! - `law_segment.rs`: [`LawSegment`], one segment's minimum under a stiffening spring law.
//! - `stability.rs`: [`segment_stability`], the energy's gradient and Hessian in the twist
//!   and shear that the no-torsion, no-shear constraints (Sec. II-A) forbid.

mod disc;
mod law_segment;
mod lengths;
mod stability;

pub use disc::{disc_minimum, DiscKkt};
pub use law_segment::{LawMinimum, LawSegment};
pub use lengths::{
    solve_by_force_search, solve_segments_by_force_search, LinearSegment, ReducedSegment,
};
pub use stability::{segment_stability, SegmentStability};
