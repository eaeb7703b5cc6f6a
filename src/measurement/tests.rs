//! The measurement model's Jacobian against central differences of its own predictions, on a
//! three-segment arm under a tip force and gravity with a polynomial law and thick plates.

use nalgebra::{Vector3, Vector4};

use super::*;
use crate::model::SpringLaw;
use crate::test_support::{Rng, TABLE1_II};

const LAW: [f64; 2] = [0.01, -1e-4];

fn arm_with(rest: [f64; 3], law: &[f64]) -> ArmGeometry {
    ArmGeometry::new(6, &rest, &[25.0; 3], &[63.0; 3])
        .unwrap()
        .with_plate_thickness(&[2.0, 0.0, 3.0])
        .unwrap()
        .with_spring_laws(&[SpringLaw::polynomial(law).unwrap()])
        .unwrap()
        .with_plate_masses(&[0.05])
        .unwrap()
}

fn random_tracker(rng: &mut Rng) -> Tracker {
    let mut vector = |scale: f64| {
        Vector3::new(
            rng.uniform(-scale, scale),
            rng.uniform(-scale, scale),
            rng.uniform(-scale, scale),
        )
    };
    let registration_reference = frames::from_rotation_vector(&vector(1.5));
    let marker_reference = frames::from_rotation_vector(&vector(1.5));
    Tracker {
        registration_reference,
        registration_rotation: vector(0.3),
        translation: vector(200.0),
        marker_offset: vector(12.0),
        marker_reference,
        marker_rotation: vector(0.3),
        tendon_offset: 1.5,
    }
}

fn seen(
    arm: &ArmGeometry,
    tracker: &Tracker,
    stiffness: &[f64],
    reading: f64,
    force: Vector3<f64>,
) -> [f64; PREDICTIONS] {
    let model = MeasurementModel::new(
        arm,
        Model::exact(),
        Some(Vector3::new(0.0, 0.0, -9.81)),
        tracker.clone(),
        &[],
        &LAW,
    )
    .unwrap();
    let sample = Sample {
        stiffness,
        tendon_reading: reading,
        tip_force: Some(force),
    };
    let mut out = [0.0; PREDICTIONS];
    let mut scratch = MeasurementScratch::new(arm);
    model
        .predict(&sample, &mut scratch, &mut out, None)
        .unwrap();
    out
}

#[test]
fn the_jacobian_is_the_central_differences_of_the_predictions() {
    let columns_given = [
        GeometryColumn {
            parameter: GeometryParameter::RestLength,
            index: 1,
            step: 1e-5,
            central: true,
        },
        GeometryColumn {
            parameter: GeometryParameter::SpringLaw,
            index: 0,
            step: 1e-8,
            central: true,
        },
    ];
    let arm = arm_with([31.0; 3], &LAW);
    let n = arm.n_stiffness();
    for seed in 0..4 {
        let mut rng = Rng(100 + seed);
        let tracker = random_tracker(&mut rng);
        let stiffness: Vec<f64> = TABLE1_II
            .iter()
            .map(|k| k * rng.uniform(0.8, 1.2))
            .collect();
        let reading = rng.uniform(60.0, 80.0);
        let force = Vector3::new(
            rng.uniform(-0.5, 0.5),
            rng.uniform(-0.5, 0.5),
            rng.uniform(-0.5, 0.5),
        );
        let model = MeasurementModel::new(
            &arm,
            Model::exact(),
            Some(Vector3::new(0.0, 0.0, -9.81)),
            tracker.clone(),
            &columns_given,
            &LAW,
        )
        .unwrap();
        let columns = model.columns();
        let width = columns.count();
        let mut jacobian = vec![f64::NAN; PREDICTIONS * width];
        let mut predictions = [0.0; PREDICTIONS];
        let sample = Sample {
            stiffness: &stiffness,
            tendon_reading: reading,
            tip_force: Some(force),
        };
        let mut scratch = MeasurementScratch::new(&arm);
        model
            .predict(&sample, &mut scratch, &mut predictions, Some(&mut jacobian))
            .unwrap();
        assert_eq!(
            predictions,
            seen(&arm, &tracker, &stiffness, reading, force)
        );

        // Every column, differenced here by changing the inputs themselves.
        let h = 1e-6;
        let mut expected: Vec<[f64; PREDICTIONS]> = Vec::with_capacity(width);
        let difference = |plus: [f64; PREDICTIONS], minus: [f64; PREDICTIONS], span: f64| {
            std::array::from_fn(|r| (plus[r] - minus[r]) / span)
        };
        for k in 0..n {
            let mut up = stiffness.clone();
            let mut down = stiffness.clone();
            up[k] += h;
            down[k] -= h;
            expected.push(difference(
                seen(&arm, &tracker, &up, reading, force),
                seen(&arm, &tracker, &down, reading, force),
                2.0 * h,
            ));
        }
        type Field = fn(&mut Tracker) -> &mut Vector3<f64>;
        let fields: [Field; 4] = [
            |t| &mut t.registration_rotation,
            |t| &mut t.translation,
            |t| &mut t.marker_offset,
            |t| &mut t.marker_rotation,
        ];
        for field in fields {
            for a in 0..3 {
                let (mut up, mut down) = (tracker.clone(), tracker.clone());
                field(&mut up)[a] += h;
                field(&mut down)[a] -= h;
                expected.push(difference(
                    seen(&arm, &up, &stiffness, reading, force),
                    seen(&arm, &down, &stiffness, reading, force),
                    2.0 * h,
                ));
            }
        }
        let (mut up, mut down) = (tracker.clone(), tracker.clone());
        up.tendon_offset += h;
        down.tendon_offset -= h;
        expected.push(difference(
            seen(&arm, &up, &stiffness, reading, force),
            seen(&arm, &down, &stiffness, reading, force),
            2.0 * h,
        ));
        // The geometry, with arms built here and a larger step.
        let g = 1e-4;
        expected.push(difference(
            seen(
                &arm_with([31.0, 31.0 + g, 31.0], &LAW),
                &tracker,
                &stiffness,
                reading,
                force,
            ),
            seen(
                &arm_with([31.0, 31.0 - g, 31.0], &LAW),
                &tracker,
                &stiffness,
                reading,
                force,
            ),
            2.0 * g,
        ));
        let law = |c: f64| [c, LAW[1]];
        let (high, low) = (law(LAW[0] + 1e-6), law(LAW[0] - 1e-6));
        expected.push(difference(
            seen(
                &arm_with([31.0; 3], &high),
                &tracker,
                &stiffness,
                reading,
                force,
            ),
            seen(
                &arm_with([31.0; 3], &low),
                &tracker,
                &stiffness,
                reading,
                force,
            ),
            high[0] - low[0],
        ));
        assert_eq!(expected.len(), width);
        for (column, central) in expected.iter().enumerate() {
            let scale = central.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for row in 0..PREDICTIONS {
                let analytic = jacobian[row * width + column];
                assert!(
                    (analytic - central[row]).abs() <= 1e-5 * scale + 1e-8,
                    "seed {seed}, column {column}, row {row}: {analytic} vs {}",
                    central[row]
                );
            }
        }
    }
}

#[test]
fn a_step_without_an_arm_is_a_zero_column_and_a_bound_a_one_sided_one() {
    // A spring circle stepped beyond its plate has no arm; a thickness at 0 steps up only.
    let arm = ArmGeometry::new(6, &[31.0; 2], &[25.0, 63.0], &[63.0; 2]).unwrap();
    let columns = [
        GeometryColumn {
            parameter: GeometryParameter::SpringRadius,
            index: 1,
            step: 1e-5,
            central: true,
        },
        GeometryColumn {
            parameter: GeometryParameter::PlateThickness,
            index: 0,
            step: 1e-5,
            central: false,
        },
    ];
    let tracker = Tracker {
        registration_reference: Vector4::new(1.0, 0.0, 0.0, 0.0),
        registration_rotation: Vector3::zeros(),
        translation: Vector3::zeros(),
        marker_offset: Vector3::zeros(),
        marker_reference: Vector4::new(1.0, 0.0, 0.0, 0.0),
        marker_rotation: Vector3::zeros(),
        tendon_offset: 0.0,
    };
    let model = MeasurementModel::new(&arm, Model::exact(), None, tracker, &columns, &[]).unwrap();
    let width = model.columns().count();
    let stiffness = &TABLE1_II[..12];
    let sample = Sample {
        stiffness,
        tendon_reading: 50.0,
        tip_force: None,
    };
    let mut jacobian = vec![f64::NAN; PREDICTIONS * width];
    let mut predictions = [0.0; PREDICTIONS];
    let mut scratch = MeasurementScratch::new(&arm);
    model
        .predict(&sample, &mut scratch, &mut predictions, Some(&mut jacobian))
        .unwrap();
    let geometry = model.columns().geometry();
    let column =
        |c: usize| -> Vec<f64> { (0..PREDICTIONS).map(|r| jacobian[r * width + c]).collect() };
    assert!(column(geometry).iter().all(|&v| v == 0.0));
    // A thicker base plate lifts and carries the tip along its normal: dz/dt ~ 1 here.
    let thickness = column(geometry + 1);
    assert!(
        thickness[2] > 0.5 && thickness[2] <= 1.0 + 1e-6,
        "{thickness:?}"
    );
    let thicker = arm.clone().with_plate_thickness(&[1e-5, 0.0]).unwrap();
    let unloaded = |arm: &ArmGeometry| {
        let model = MeasurementModel::new(
            arm,
            Model::exact(),
            None,
            model.frames.tracker().clone(),
            &[],
            &[],
        )
        .unwrap();
        let mut out = [0.0; PREDICTIONS];
        model
            .predict(&sample, &mut MeasurementScratch::new(arm), &mut out, None)
            .unwrap();
        out
    };
    let (high, low) = (unloaded(&thicker), unloaded(&arm));
    for row in 0..PREDICTIONS {
        assert!(
            (thickness[row] - (high[row] - low[row]) / 1e-5).abs() < 1e-12,
            "{row}"
        );
    }
    // Bad steps and indices are named.
    let bad = [GeometryColumn {
        parameter: GeometryParameter::RingOffset,
        index: 2,
        step: 1e-7,
        central: true,
    }];
    let error = MeasurementModel::new(
        &arm,
        Model::exact(),
        None,
        model.frames.tracker().clone(),
        &bad,
        &[],
    )
    .err()
    .unwrap();
    assert_eq!(error.argument(), Some("geometry_index"));
}
