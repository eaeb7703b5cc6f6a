//! The equilibrium under loads: a tip force and gravity on the plates, under any
//! stiffening spring law. The pose minimises the total potential
//! `Phi = sum_i sum_v k_v W(delta_v) - F . P_tip - sum_i m_i g . c_i` (N mm; `c_i` the centre
//! of segment `i`'s top plate) over every segment's length and bending at once, under the
//! paper's constraints (no torsion, no shear: Sec. II-A), the plate limit (Eq. 3) and the
//! one-sided tendon `sum d <= l_t`. Loads couple the segments through the frames (Eq. 5), so
//! there is no per-segment reduction as without them.
//!
//! Method (`solve`): a feasible active-set Newton method with exact first and second
//! derivatives. Each segment is free, coordinates `(d, s_x, s_y)`; held by its plate limit,
//! `(d, angle)` with `s = sigma(d) (cos, sin)`, which satisfies Eq. 3 identically; or closed
//! (`d = 0`, its plates together, no coordinates). A taut tendon is the linear equality
//! `sum d = l_t`, handled by eliminating one length. Steps stop at the first constraint they
//! meet (which becomes active); at a stationary point a constraint whose multiplier has the
//! wrong sign (a plate pulling, a tendon pushing) is released. Loads are applied by
//! continuation from the unloaded pose: the equilibrium is the one the arm reaches when they
//! grow quasi-statically, and a branch ends only where it folds (buckling, snap-through).
//! The answer has a positive definite reduced Hessian (a stable equilibrium) or is an error.
//! The segment frames and energies are written once in second-order jets (`crate::jet`), and
//! the chain of frames gives the loads' Hessian exactly (`derivatives` differentiates the
//! result implicitly). The solve works in a [`LoadedWorkspace`] that a batch reuses from one
//! configuration to the next (`workspace`), so its iterations do not allocate.

mod derivatives;
mod evaluate;
mod problem;
mod second_order;
mod solve;
mod workspace;

pub use derivatives::LoadedDerivatives;
pub use problem::{LoadedEquilibrium, LoadedProblem, Loads, TendonHold};
pub use second_order::{HessianOut, Sensitivity};
pub use workspace::LoadedWorkspace;
