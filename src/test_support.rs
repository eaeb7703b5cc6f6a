//! What the core's unit tests share: the paper's arms and rings, and one small deterministic
//! random generator (so the tests need no extra crates).

use nalgebra::Vector2;

use crate::geometry::{ArmGeometry, SegmentGeometry};
use crate::model::Collisions;
use crate::segment::SegmentPose;

/// A random-arm derivative test covered both cases: at least 5 free poses and, where the mode
/// has a plate limit, at least 5 on it. `mode` names the mode in the message.
pub(crate) fn assert_free_and_limited(
    mode: &str,
    workspace: Collisions,
    free: usize,
    limited: usize,
) {
    assert!(free >= 5, "{mode}: free {free}");
    if workspace != Collisions::None {
        assert!(limited >= 5, "{mode}: at the limit {limited}");
    }
}

/// Fig. 3's ring, N/mm.
pub(crate) const FIG3: [f64; 6] = [1.93, 0.83, 0.62, 0.50, 0.60, 0.60];

/// Table I, configuration II, base segment first, N/mm.
pub(crate) const TABLE1_II: [f64; 18] = [
    1.62, 1.60, 1.60, 0.58, 0.52, 0.52, //
    2.08, 1.83, 2.35, 1.94, 2.19, 1.86, //
    1.02, 1.37, 1.41, 1.42, 1.41, 1.27,
];

/// The paper's hardware arm of `n_segments` segments (`l0 = 31`, `R = 25`, `R_o = 63` mm).
pub(crate) fn hardware_arm(n_segments: usize) -> ArmGeometry {
    ArmGeometry::new(
        6,
        &vec![31.0; n_segments],
        &vec![25.0; n_segments],
        &vec![63.0; n_segments],
    )
    .expect("the paper's geometry is valid")
}

/// The unit directions of an evenly spaced ring of `n` springs turned by `offset` (rad).
pub(crate) fn even_ring(n: usize, offset: f64) -> Vec<[f64; 2]> {
    (0..n)
        .map(|j| {
            let t = std::f64::consts::TAU * j as f64 / n as f64 + offset;
            [t.cos(), t.sin()]
        })
        .collect()
}

/// A linear congruential generator of uniform numbers.
pub(crate) struct Rng(pub u64);

impl Rng {
    pub(crate) fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
}

/// Eq. 13 of one segment at length `d` (mm) and bending `s`, N mm.
pub(crate) fn segment_energy(
    geometry: &SegmentGeometry,
    stiffness: &[f64],
    directions: &[[f64; 2]],
    length: f64,
    s: Vector2<f64>,
) -> f64 {
    SegmentPose {
        length,
        s,
        at_limit: false,
    }
    .energy(geometry, stiffness, directions)
}
