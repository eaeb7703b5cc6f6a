//! Property-based tests of the core (proptest). `PROPTEST_CASES` sets the number of cases per
//! property (default 64 here, to keep CI fast; `PROPTEST_CASES=5000 cargo test --release
//! properties` for a long local run).

use nalgebra::Vector2;
use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;
use stiffarm::derivatives::Sensitivity;
use stiffarm::Configuration;

use stiffarm::control::{ControlMethod, ControllerSettings, RateLimit, StiffnessController};
use stiffarm::derivatives::{jacobian, JacobianOut, JacobianScratch};
use stiffarm::kinematics::{forward, ArmPose};
use stiffarm::model::{ArmGeometry, Collisions, LengthModel, Model};
use stiffarm::paper::SegmentPose;

fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(64)
}

/// `cases()` per property; failures kept beside this file (the library's `src/` layout rule
/// does not apply to `tests/`).
fn config() -> ProptestConfig {
    ProptestConfig {
        cases: cases(),
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct(
            "tests/properties.regressions",
        ))),
        ..ProptestConfig::default()
    }
}

/// A random arm, stiffness and a taut, admissible tendon.
fn arm_strategy() -> impl Strategy<Value = (ArmGeometry, Vec<f64>, f64)> {
    (1usize..=4, prop::sample::select(vec![3usize, 4, 6, 8])).prop_flat_map(|(n, m)| {
        (
            prop::collection::vec(5.0f64..40.0, n),
            prop::collection::vec(2.0f64..30.0, n),
            prop::collection::vec(1.0f64..4.0, n),
            prop::collection::vec(0.2f64..3.0, n * m),
            0.5f64..0.97,
        )
            .prop_filter_map(
                "tendon admissible",
                move |(rest, radius, factor, k, share)| {
                    let plate: Vec<f64> = radius.iter().zip(&factor).map(|(r, f)| r * f).collect();
                    let arm = ArmGeometry::new(m, &rest, &radius, &plate).ok()?;
                    let tendon = rest.iter().sum::<f64>() * share;
                    // Away from a full fold (|s| -> 1, possible only where d > 2 R_o): there
                    // z = d sqrt(1 - |s|^2) amplifies rounding without bound, and invariants
                    // hold only to that amplified precision. (Found by these properties.)
                    for options in [
                        Model::paper(),
                        Model::new(LengthModel::Paper, Collisions::Exact).unwrap(),
                        Model::new(LengthModel::Exact, Collisions::Exact).unwrap(),
                    ] {
                        let mut pose = ArmPose::new(&arm);
                        forward(&Configuration::new(&arm, &k, tendon, options), &mut pose).ok()?;
                        if pose.segments.iter().any(|s| s.s.norm() > 0.95) {
                            return None;
                        }
                    }
                    Some((arm, k, tendon))
                },
            )
    })
}

fn modes() -> impl Strategy<Value = Model> {
    prop::sample::select(vec![
        Model::new(LengthModel::Paper, Collisions::Project).unwrap(),
        Model::new(LengthModel::Paper, Collisions::Exact).unwrap(),
        Model::new(LengthModel::Exact, Collisions::Exact).unwrap(),
    ])
}

/// Any f64, the awkward ones included.
fn any_value() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(0.0),
        Just(-0.0),
        Just(f64::MIN_POSITIVE),
        Just(f64::MAX),
        -1e6f64..1e6,
        1e-12f64..1e-6,
    ]
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn every_input_returns_finite_results_or_an_error(
        m in 0usize..10,
        rest in any_value(), radius in any_value(), plate in any_value(),
        k in prop::collection::vec(any_value(), 0..12), tendon in any_value(),
        options in modes(),
    ) {
        if let Ok(arm) = ArmGeometry::new(m, &[rest], &[radius], &[plate]) {
            let mut pose = ArmPose::new(&arm);
            if forward(&Configuration::new(&arm, &k, tendon, options), &mut pose).is_ok() {
                let tip = pose.tip();
                prop_assert!(tip.origin.iter().all(|v| v.is_finite()));
                prop_assert!(pose.energy.is_finite() && pose.tendon_force.is_finite());
                prop_assert!(pose.segments.iter().all(|s| s.length.is_finite() && s.s.norm() <= 1.0));
            }
        }
    }

    #[test]
    fn rolling_every_ring_turns_the_arm_about_z((arm, k, tendon) in arm_strategy(), options in modes()) {
        let m = arm.n_springs();
        let rolled: Vec<f64> = k.chunks_exact(m).flat_map(|ring| {
            let mut r = ring.to_vec();
            r.rotate_right(1);
            r
        }).collect();
        let (mut a, mut b) = (ArmPose::new(&arm), ArmPose::new(&arm));
        forward(&Configuration::new(&arm, &k, tendon, options), &mut a).unwrap();
        forward(&Configuration::new(&arm, &rolled, tendon, options), &mut b).unwrap();
        let angle = std::f64::consts::TAU / m as f64;
        let turn = nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::z_axis(), angle);
        let scale = 1.0 + a.tip().origin.norm();
        prop_assert!((turn * a.tip().origin - b.tip().origin).norm() < 1e-7 * scale);
    }

    #[test]
    fn a_common_stiffness_factor_changes_nothing_but_the_force(
        (arm, k, tendon) in arm_strategy(), factor in 0.1f64..10.0, options in modes(),
    ) {
        let scaled: Vec<f64> = k.iter().map(|v| v * factor).collect();
        let (mut a, mut b) = (ArmPose::new(&arm), ArmPose::new(&arm));
        forward(&Configuration::new(&arm, &k, tendon, options), &mut a).unwrap();
        forward(&Configuration::new(&arm, &scaled, tendon, options), &mut b).unwrap();
        prop_assert!((a.tip().origin - b.tip().origin).norm() < 1e-7 * (1.0 + tendon));
        prop_assert!((b.tendon_force - factor * a.tendon_force).abs() <= 1e-7 * (1.0 + b.tendon_force));
    }

    #[test]
    fn lengths_sum_to_the_taut_tendon((arm, k, tendon) in arm_strategy(), options in modes()) {
        let mut pose = ArmPose::new(&arm);
        forward(&Configuration::new(&arm, &k, tendon, options), &mut pose).unwrap();
        let total: f64 = pose.segments.iter().map(|s| s.length).sum();
        prop_assert!((total - tendon).abs() < 1e-9 * tendon);
    }

    #[test]
    fn the_bending_is_an_energy_minimum_on_the_disc(
        (arm, k, tendon) in arm_strategy(), dx in -1.0f64..1.0, dy in -1.0f64..1.0,
    ) {
        // collisions="exact": no feasible perturbation of a segment's bending lowers Eq. 13.
        let options = Model::new(LengthModel::Paper, Collisions::Exact).unwrap();
        let mut pose = ArmPose::new(&arm);
        forward(&Configuration::new(&arm, &k, tendon, options), &mut pose).unwrap();
        let m = arm.n_springs();
        for (i, segment) in pose.segments.iter().enumerate() {
            let geometry = &arm.segments()[i];
            let ring = &k[i * m..(i + 1) * m];
            let best = segment.energy(geometry, ring, arm.directions(i));
            let limit = geometry.max_inclination_sine(segment.length);
            let mut s = segment.s + Vector2::new(dx, dy) * (0.05 * limit);
            if s.norm() > limit {
                s *= limit / s.norm();
            }
            let other = SegmentPose { s, ..*segment };
            prop_assert!(other.energy(geometry, ring, arm.directions(i)) >= best - 1e-9 * (1.0 + best));
        }
    }

    #[test]
    fn the_jacobian_matches_central_differences((arm, k, tendon) in arm_strategy()) {
        let options = Model::paper();
        let n = arm.n_stiffness();
        let (mut pk, mut pl, mut qk, mut ql) = (vec![0.0; 3 * n], [0.0; 3], vec![0.0; 4 * n], [0.0; 4]);
        let mut pose = ArmPose::new(&arm);
        let solved = jacobian(&Configuration::new(&arm, &k, tendon, options), &mut pose, &mut JacobianScratch::new(&arm), JacobianOut { position: Sensitivity::new(&mut pk, &mut pl), quaternion: Sensitivity::new(&mut qk, &mut ql), force: Sensitivity::new(&mut vec![0.0; n], &mut [0.0]) });
        // A segment folded flat (|s| = 1, possible where d > 2 R_o) has no derivative; the
        // Jacobian says so rather than divide by zero. (Found by this property.)
        prop_assume!(!matches!(solved.as_ref().map_err(|e| e.root()), Err(stiffarm::error::Error::NotDifferentiable { .. })));
        solved.unwrap();
        let tip = |k: &[f64]| {
            let mut p = ArmPose::new(&arm);
            forward(&Configuration::new(&arm, k, tendon, options), &mut p).map(|_| (p.tip().origin, p.segments.iter().map(|s| s.at_limit).collect::<Vec<_>>()))
        };
        let base = tip(&k).unwrap();
        let scale = pk.iter().fold(0.0f64, |a, v| a.max(v.abs())).max(1e-6);
        for c in 0..n {
            let h = 1e-6 * k[c];
            let (mut up, mut down) = (k.clone(), k.clone());
            up[c] += h;
            down[c] -= h;
            let (a, b) = (tip(&up).unwrap(), tip(&down).unwrap());
            if a.1 != base.1 || b.1 != base.1 {
                continue; // the step crossed the kink where a plate limit starts to bind
            }
            let fd = (a.0 - b.0) / (2.0 * h);
            for r in 0..3 {
                prop_assert!((pk[r * n + c] - fd[r]).abs() < 1e-5 * scale);
            }
        }
    }

    #[test]
    fn controller_steps_respect_bounds_and_rates(
        k in prop::collection::vec(0.3f64..1.2, 6), x in -1.0f64..1.0, y in -1.0f64..1.0,
        z in 4.0f64..9.0, dt in 1e-3f64..0.5, rate_limit in 0.01f64..2.0,
        method in prop::sample::select(vec![ControlMethod::Pinv, ControlMethod::Qp, ControlMethod::Lyapunov]),
    ) {
        let arm = ArmGeometry::new(6, &[10.0], &[8.0], &[8.0]).unwrap();
        let controller = StiffnessController::new(arm, ControllerSettings {
            method, gain: 1.0, rate_limit: RateLimit::PerSecond(rate_limit), damping: None, uniformity: 0.5,
            k_min: vec![0.3; 6], k_max: vec![1.2; 6], tendon_limits: None,
            model: Default::default(), stiffness_task: None,
        }).unwrap();
        let mut scratch = controller.new_scratch();
        let mut rate = vec![0.0; 6];
        let target = nalgebra::Vector3::new(x, y, z);
        if controller.step(&mut scratch, &k, 0.0, &target, dt, None, &mut rate).is_ok() {
            for (v, r) in k.iter().zip(&rate) {
                prop_assert!(r.abs() <= rate_limit * (1.0 + 1e-12));
                let next = v + dt * r;
                prop_assert!((0.3 * (1.0 - 1e-12)..=1.2 * (1.0 + 1e-12)).contains(&next));
            }
        }
    }
}
