//! What the core's unit tests share: the paper's arms and rings, random arms for the derivative
//! tests, and one small deterministic random generator (so the tests need no extra crates).

use nalgebra::Vector2;

use crate::kinematics::ArmPose;
use crate::model::{ArmGeometry, Collisions, LengthModel, SegmentGeometry, SpringLaw};
use crate::paper::SegmentPose;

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

/// A random arm: 1-4 segments, uneven rings now and then, thick plates now and then.
pub(crate) fn random_arm(
    rng: &mut Rng,
    trial: usize,
    plate_factor: (f64, f64),
) -> (ArmGeometry, Vec<f64>, f64) {
    let n = 1 + trial % 4;
    let m = [3, 4, 5, 6, 8][trial % 5];
    let rest: Vec<f64> = (0..n).map(|_| rng.uniform(10.0, 40.0)).collect();
    let radius: Vec<f64> = (0..n).map(|_| rng.uniform(3.0, 20.0)).collect();
    let plate: Vec<f64> = radius
        .iter()
        .map(|r| r * rng.uniform(plate_factor.0, plate_factor.1))
        .collect();
    let mut arm = ArmGeometry::new(m, &rest, &radius, &plate).unwrap();
    if trial % 3 == 1 {
        let angles: Vec<f64> = (0..n * m)
            .map(|j| std::f64::consts::TAU * ((j % m) as f64 + rng.uniform(-0.3, 0.3)) / m as f64)
            .collect();
        let offsets: Vec<f64> = (0..n).map(|_| rng.uniform(-1.0, 1.0)).collect();
        arm = arm.with_spring_angles(&angles, &offsets).unwrap();
    }
    if trial % 2 == 1 {
        let thickness: Vec<f64> = (0..n).map(|_| rng.uniform(0.0, 6.0)).collect();
        arm = arm.with_plate_thickness(&thickness).unwrap();
    }
    let k: Vec<f64> = (0..n * m).map(|_| rng.uniform(0.3, 2.0)).collect();
    let tendon = rest.iter().sum::<f64>() * rng.uniform(0.3, 0.95);
    (arm, k, tendon)
}

/// A random arm of `n` segments of six springs with plates up to 4 mm thick, under `law`
/// (with plate masses up to 0.1 kg where `masses`), its stiffness and a tendon shorter than
/// the rest lengths' sum (taut): the loaded path's test arm.
pub(crate) fn loaded_arm(
    rng: &mut Rng,
    n: usize,
    law: SpringLaw,
    masses: bool,
) -> (ArmGeometry, Vec<f64>, f64) {
    let rest: Vec<f64> = (0..n).map(|_| rng.uniform(20.0, 35.0)).collect();
    let radius: Vec<f64> = (0..n).map(|_| rng.uniform(10.0, 25.0)).collect();
    let plates: Vec<f64> = radius.iter().map(|r| r * rng.uniform(1.0, 2.5)).collect();
    let thickness: Vec<f64> = (0..n).map(|_| rng.uniform(0.0, 4.0)).collect();
    let mass: Vec<f64> = (0..n)
        .map(|_| if masses { rng.uniform(0.0, 0.1) } else { 0.0 })
        .collect();
    let arm = ArmGeometry::new(6, &rest, &radius, &plates)
        .unwrap()
        .with_plate_thickness(&thickness)
        .unwrap()
        .with_plate_masses(&mass)
        .unwrap()
        .with_spring_laws(&[law])
        .unwrap();
    let stiffness: Vec<f64> = (0..6 * n).map(|_| rng.uniform(0.3, 3.0)).collect();
    let tendon = arm.rest_length_total() * rng.uniform(0.5, 0.95);
    (arm, stiffness, tendon)
}

/// The five mode pairs (`lengths="exact"` with `workspace="project"` is refused).
pub(crate) const EVERY_MODE: [(LengthModel, Collisions); 5] = [
    (LengthModel::Paper, Collisions::Project),
    (LengthModel::Paper, Collisions::None),
    (LengthModel::Paper, Collisions::Exact),
    (LengthModel::Exact, Collisions::None),
    (LengthModel::Exact, Collisions::Exact),
];

/// Whether central differences can check a pose: no segment close to folding or closed,
/// and none at the kinks where a limit is about to (de)activate (FD would straddle them).
pub(crate) fn differentiable_away_from_kinks(arm: &ArmGeometry, pose: &ArmPose) -> bool {
    let unfolded = pose
        .segments
        .iter()
        .all(|s| s.s.norm() <= 0.95 && s.length > 1e-6);
    let near_kink = pose.segments.iter().zip(arm.segments()).any(|(s, g)| {
        let limit = g.max_inclination_sine(s.length);
        s.at_limit != (s.s.norm() >= limit * (1.0 - 1e-9))
            || (!s.at_limit && s.s.norm() > limit * 0.999)
    });
    unfolded && !near_kink
}
