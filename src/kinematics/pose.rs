//! The equilibrium of one configuration as the forward solve leaves it: every segment's pose
//! and ring sums, the plate frames, the tendon force and the energy, with what the solve keeps
//! for its derivatives.

use nalgebra::Vector2;

use crate::loaded::LoadedWorkspace;
use crate::model::ArmGeometry;
use crate::paper::{Frame, RingSums, SegmentPose};

/// The full equilibrium of one configuration. Allocated once by [`ArmPose::new`] and
/// overwritten by every [`forward`](super::forward), so batch loops do not allocate.
#[derive(Debug, Clone)]
pub struct ArmPose {
    /// Per segment, base to tip.
    pub segments: Vec<SegmentPose>,
    /// Per segment, the ring sums `A`, `b`, `K_eq` (Eq. 15-17).
    pub sums: Vec<RingSums>,
    /// `n_segments + 1` plate frames: the base plate (identity), then each segment's top plate.
    pub frames: Vec<Frame>,
    /// Tendon force `F = -dE/dl_t` (N), the tension that holds this pose; 0 when the tendon
    /// is slack.
    pub tendon_force: f64,
    /// `lengths='paper'`: the springs-in-series force of Eq. 18, `(sum l0 - l_t) / sum 1/K_eq`
    /// (N), which sets the lengths but is not the tension of the pose; `lengths='exact'`: the
    /// tendon force.
    pub series_force: f64,
    /// Total energy, the sum of Eq. 13 over segments (N mm).
    pub energy: f64,
    /// The total potential, N mm: `energy` less the work of the loads (`energy` without).
    pub potential: f64,
    pub(super) axial_stiffness: Vec<f64>,
    pub(super) lengths: Vec<f64>,
    /// Whether the lengths (and `bending`) came from the whole-arm program of `lengths='exact'`.
    pub(super) by_program: bool,
    pub(super) bending: Vec<Vector2<f64>>,
    /// The working memory of the whole-arm Newton solve (loads, a nonlinear law), grown on
    /// its first use and kept for the next configuration.
    pub(super) loaded: LoadedWorkspace,
}

impl ArmPose {
    /// A zeroed pose with room for this arm's segments.
    pub fn new(arm: &ArmGeometry) -> ArmPose {
        let n = arm.n_segments();
        ArmPose {
            segments: vec![SegmentPose::straight(0.0); n],
            sums: vec![RingSums::new(&[], &[]); n],
            frames: vec![Frame::identity(); n + 1],
            tendon_force: 0.0,
            series_force: 0.0,
            energy: 0.0,
            potential: 0.0,
            axial_stiffness: vec![0.0; n],
            lengths: vec![0.0; n],
            by_program: false,
            bending: vec![Vector2::zeros(); n],
            loaded: LoadedWorkspace::default(),
        }
    }

    /// Whether the last solve needed the whole-arm program of `lengths='exact'`.
    pub fn solved_by_program(&self) -> bool {
        self.by_program
    }

    /// Axial stiffness of each segment in the last solve's length model (N/mm): `K_eq,i =
    /// sum_v k_{i,v}` (Eq. 17) for `lengths='paper'`, `K_eff,i` for `'exact'`.
    pub fn axial_stiffness(&self) -> &[f64] {
        &self.axial_stiffness
    }

    /// Segment lengths `d_i` (mm) of the last [`segment_lengths`](super::segment_lengths) or forward solve.
    pub fn lengths(&self) -> &[f64] {
        &self.lengths
    }

    /// The end-effector (last plate) frame.
    pub fn tip(&self) -> &Frame {
        self.frames.last().expect("an arm has at least one segment")
    }
}
