//! The segment lengths under the tendon (Eq. 6), in each length model: the paper's springs in
//! series (Eq. 17-18), the exact energy minimum's closed form with `K_eff` or its force search,
//! and under a nonlinear spring law Newton's method on the whole arm.

use super::pose::ArmPose;
use super::segment::solve_segment;
use crate::error::{Error, Result};
use crate::exact::{solve_by_force_search, solve_segments_by_force_search, LawSegment};
use crate::loaded::{LoadedProblem, Loads};
use crate::model::validate::count_error;
use crate::model::{ArmGeometry, Collisions, Configuration, LengthModel, Quantity};
use crate::paper::{
    axial_admissible, check_conditioning, springs_in_series, tendon_admissible, RingSums,
    SegmentPose,
};

/// Validate one configuration and fill the ring sums, the segment lengths under the tendon
/// and the tendon force of `pose`. `stiffness` holds `n_segments * n_springs` values, N/mm,
/// segment-major (segment 0 is the base); `tendon_length` is in mm.
///
/// With `lengths = Exact` the closed form (Eq. 18 with `K_eff`) holds while every length
/// stays positive and, for `workspace = Exact`, no collision cone binds; otherwise the
/// whole-arm program is solved and its bending kept in `pose` for [`forward`](super::forward).
pub fn segment_lengths(configuration: &Configuration<'_>, pose: &mut ArmPose) -> Result<()> {
    let &Configuration { arm, model, .. } = configuration;
    if configuration.stiffness.len() != arm.n_stiffness() {
        return Err(count_error(
            "stiffness",
            configuration.stiffness.len(),
            &format!("n_segments * n_springs = {}", arm.n_stiffness()),
        ));
    }
    arm.validate_stiffness(configuration.stiffness)?;
    // Checked here for every length model: the law's and the loaded solves do not go through
    // Eq. 18's closed form, which refuses it too.
    if !tendon_admissible(configuration.tendon_length) {
        return Err(Error::invalid(
            "tendon_length",
            "",
            configuration.tendon_length,
            "finite and > 0 mm",
        ));
    }
    configuration.supports(Quantity::Forward, false)?;
    if !arm.is_linear() {
        arm.laws_stiffen(model.collisions() == Collisions::Exact)?;
    }
    pose.by_program = false;
    for (i, ring) in configuration
        .stiffness
        .chunks_exact(arm.n_springs())
        .enumerate()
    {
        pose.sums[i] = RingSums::new(ring, arm.directions(i));
        check_conditioning(&pose.sums[i], i)?;
        pose.axial_stiffness[i] = match model.lengths() {
            LengthModel::Paper => pose.sums[i].total,
            LengthModel::Exact => pose.sums[i].effective_axial_stiffness(),
        };
        if !axial_admissible(pose.axial_stiffness[i]) {
            // Never a pose that contradicts its own tendon: say the precision is gone.
            return Err(Error::Solver(format!(
                "segment {}'s axial stiffness is not representable for this ring (got {}); \
                 its stiffness ratios are too extreme for double precision",
                i + 1,
                pose.axial_stiffness[i]
            )));
        }
    }
    let rest = arm.segments().iter().map(|s| s.rest_length);
    match model.lengths() {
        LengthModel::Paper => {
            // The tension of the pose follows from the bending (see `forward`).
            pose.series_force = springs_in_series(
                rest,
                &pose.axial_stiffness,
                configuration.tendon_length,
                &mut pose.lengths,
            )?;
            pose.tendon_force = pose.series_force;
        }
        LengthModel::Exact if !arm.is_linear() => law_lengths(
            arm,
            configuration.stiffness,
            configuration.tendon_length,
            model.collisions(),
            pose,
        ),
        LengthModel::Exact => {
            exact_lengths(arm, configuration.tendon_length, model.collisions(), pose)?
        }
    }
    Ok(())
}

/// `lengths='exact'`: the closed form `d_i = l0_i - F / K_eff_i` while every length stays
/// positive and (with the plates) no collision cone binds; otherwise the force search of
/// the whole-arm energy minimum, whose bending is kept in `pose`.
fn exact_lengths(
    arm: &ArmGeometry,
    tendon_length: f64,
    workspace: Collisions,
    pose: &mut ArmPose,
) -> Result<()> {
    let rest = arm.segments().iter().map(|s| s.rest_length);
    let closed_form = match springs_in_series(
        rest,
        &pose.axial_stiffness,
        tendon_length,
        &mut pose.lengths,
    ) {
        Ok(force) => Some(force),
        Err(Error::TendonTooShort { .. }) => None,
        Err(other) => return Err(other),
    };
    let cones_free = closed_form.is_some()
        && (workspace != Collisions::Exact
            || arm.segments().iter().enumerate().all(|(i, geometry)| {
                let d = pose.lengths[i];
                // The test `disc_minimum` makes, so both agree where the squares
                // underflow.
                let free = pose.sums[i].free_bending(geometry, d);
                crate::model::length_2d(free.x, free.y) <= geometry.max_inclination_sine(d)
            }));
    pose.tendon_force = match (closed_form, cones_free) {
        (Some(force), true) => force,
        _ => {
            pose.by_program = true;
            solve_by_force_search(
                &pose.sums,
                arm.segments(),
                workspace == Collisions::Exact,
                tendon_length,
                closed_form.unwrap_or(0.0),
                &mut pose.lengths,
                &mut pose.bending,
            )
        }
    };
    pose.series_force = pose.tendon_force;
    Ok(())
}

/// A nonlinear law: the whole-arm energy minimum, whose bending is kept in `pose`. The
/// problem is convex (each spring's energy convex in its length, the lengths affine in
/// `(d, s)`, the plate cones and the tendon convex sets), so Newton's method on every
/// segment at once (`crate::loaded`, no load), started from the linear springs' exact
/// pose with the same stiffness, finds its one minimum; where that start does not exist
/// (no linear pose) or Newton fails, the force search over law segments does.
fn law_lengths(
    arm: &ArmGeometry,
    stiffness: &[f64],
    tendon_length: f64,
    workspace: Collisions,
    pose: &mut ArmPose,
) {
    if law_lengths_by_newton(arm, stiffness, tendon_length, workspace, pose).is_ok() {
        return;
    }
    law_lengths_by_force_search(arm, stiffness, tendon_length, workspace, pose);
}

fn law_lengths_by_newton(
    arm: &ArmGeometry,
    stiffness: &[f64],
    tendon_length: f64,
    workspace: Collisions,
    pose: &mut ArmPose,
) -> Result<()> {
    exact_lengths(arm, tendon_length, workspace, pose)?;
    // The start, in `pose.segments` (which `forward` writes afresh).
    for i in 0..arm.n_segments() {
        pose.segments[i] = if pose.by_program {
            searched_pose(arm, i, workspace, pose)?
        } else {
            solve_segment(
                &pose.sums[i],
                &arm.segments()[i],
                pose.lengths[i],
                workspace,
                i,
            )?
        };
    }
    let problem = LoadedProblem::new(arm, stiffness, tendon_length, Loads::none(), workspace);
    problem.solve_in(&pose.segments, pose.tendon_force > 0.0, &mut pose.loaded)?;
    for i in 0..arm.n_segments() {
        let segment = problem.solved_segment(&pose.loaded, i);
        pose.lengths[i] = segment.length;
        pose.bending[i] = segment.s;
    }
    pose.by_program = true;
    pose.tendon_force = pose.loaded.tendon_force();
    pose.series_force = pose.tendon_force;
    Ok(())
}

fn law_lengths_by_force_search(
    arm: &ArmGeometry,
    stiffness: &[f64],
    tendon_length: f64,
    workspace: Collisions,
    pose: &mut ArmPose,
) {
    let m = arm.n_springs();
    let segments: Vec<LawSegment<'_>> = (0..arm.n_segments())
        .map(|i| {
            LawSegment::new(
                &arm.segments()[i],
                arm.directions(i),
                &stiffness[i * m..(i + 1) * m],
                arm.law(i),
            )
        })
        .collect();
    pose.by_program = true;
    pose.tendon_force = solve_segments_by_force_search(
        segments.len(),
        |i| &segments[i],
        workspace == Collisions::Exact,
        tendon_length,
        0.0,
        &mut pose.lengths,
        &mut pose.bending,
    );
    pose.series_force = pose.tendon_force;
}

/// The force search of a law's minimum with the plates, written into `pose` (an independent
/// solver the other modules' tests compare Newton's answer with).
#[cfg(test)]
pub(crate) fn law_lengths_by_force_search_for_tests(
    arm: &ArmGeometry,
    stiffness: &[f64],
    tendon_length: f64,
    pose: &mut ArmPose,
) {
    law_lengths_by_force_search(arm, stiffness, tendon_length, Collisions::Exact, pose);
}

/// Segment `i`'s pose as the whole-arm force search left it (`lengths='exact'` where a
/// limit binds or a segment closes).
pub(super) fn searched_pose(
    arm: &ArmGeometry,
    i: usize,
    workspace: Collisions,
    pose: &ArmPose,
) -> Result<SegmentPose> {
    let geometry = &arm.segments()[i];
    // The force search lands limited tips on their disc's boundary (to rounding).
    let s = pose.bending[i];
    if workspace == Collisions::None && s.norm() >= 1.0 {
        return Err(Error::NoPose {
            segment: i + 1,
            inclination_sine: s.norm(),
        });
    }
    if workspace == Collisions::None && pose.lengths[i] <= 0.0 {
        // Without plates nothing stops the bending of a closed segment: no pose.
        return Err(Error::NoPose {
            segment: i + 1,
            inclination_sine: f64::INFINITY,
        });
    }
    Ok(SegmentPose {
        length: pose.lengths[i],
        s,
        at_limit: workspace == Collisions::Exact
            && geometry.on_plate_limit(s.norm(), pose.lengths[i]),
    })
}

#[cfg(test)]
mod tests {
    use super::super::forward::forward;
    use super::*;
    use crate::model::Model;
    use crate::solvers::{solve_arm_program, SegmentProblem};
    use nalgebra::Vector2;

    #[test]
    fn a_tendon_of_no_length_is_refused_by_name_in_every_length_model() {
        // The law's and the loaded solves skip Eq. 18's closed form, which refuses it too;
        // without this check they reported a precision failure.
        let linear = crate::test_support::hardware_arm(3);
        let law = crate::model::SpringLaw::polynomial(&[0.02]).unwrap();
        let stiffening = linear.clone().with_spring_laws(&[law]).unwrap();
        let k = crate::test_support::TABLE1_II;
        for (arm, model) in [
            (&linear, Model::paper()),
            (&linear, Model::exact()),
            (&stiffening, Model::exact()),
        ] {
            for tendon in [-0.5, 0.0, f64::NAN] {
                let mut pose = ArmPose::new(arm);
                let error =
                    forward(&Configuration::new(arm, &k, tendon, model), &mut pose).unwrap_err();
                assert_eq!(error.argument(), Some("tendon_length"), "{error}");
            }
        }
    }

    #[test]
    fn worked_example_exact_lengths() {
        // The physics page's worked example: Table I configuration II, l_t = 40, no plate limit: exact lengths
        // [5.127, 20.410, 14.463] mm.
        let (arm, k) = (
            crate::test_support::hardware_arm(3),
            crate::test_support::TABLE1_II,
        );
        let mut pose = ArmPose::new(&arm);
        let options = Model::new(LengthModel::Exact, Collisions::None).unwrap();
        segment_lengths(&Configuration::new(&arm, &k, 40.0, options), &mut pose).unwrap();
        assert!(!pose.solved_by_program());
        for (&length, want) in pose.lengths().iter().zip([5.127, 20.410, 14.463]) {
            assert!((length - want).abs() < 5e-4, "{length} vs {want}");
        }
        // Without plates this minimum needs segment 1's spring 4 at about -3.1 mm (through
        // its plate): the length model is right, but no pose has it.
        assert!(matches!(
            forward(
                &Configuration::new(&arm, &k, 40.0, options),
                &mut ArmPose::new(&arm)
            ),
            Err(Error::SpringThroughPlate {
                segment: 1,
                spring: 4,
                ..
            })
        ));
        // The same arm through the program (forced by a tendon too short for the closed form
        // would change the answer, so compare the program on this input directly).
        let problems: Vec<SegmentProblem<'_>> = arm
            .segments()
            .iter()
            .zip(k.chunks_exact(6))
            .map(|(geometry, ring)| SegmentProblem {
                geometry,
                stiffness: ring,
                directions: arm.directions(0),
                cone: false,
            })
            .collect();
        let (mut lengths, mut bending) = ([0.0; 3], [Vector2::zeros(); 3]);
        let force = solve_arm_program(&problems, 40.0, &mut lengths, &mut bending).unwrap();
        for (a, b) in lengths.iter().zip(pose.lengths()) {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
        assert!(
            (force - pose.tendon_force).abs() < 1e-6 * pose.tendon_force,
            "{force} vs {}",
            pose.tendon_force
        );
        // The force search (forced here by the plates) agrees with the SOCP oracle.
        let mut rng = crate::test_support::Rng(0x2545F4914F6CDD1D);
        let mut uniform = |lo: f64, hi: f64| rng.uniform(lo, hi);
        let mut searched = 0;
        for trial in 0..40 {
            let n = 1 + trial % 4;
            let rest: Vec<f64> = (0..n).map(|_| uniform(10.0, 40.0)).collect();
            let radius: Vec<f64> = (0..n).map(|_| uniform(3.0, 20.0)).collect();
            let plate: Vec<f64> = radius.iter().map(|r| r * uniform(2.0, 6.0)).collect();
            let arm = ArmGeometry::new(6, &rest, &radius, &plate).unwrap();
            let k: Vec<f64> = (0..6 * n).map(|_| uniform(0.3, 2.0)).collect();
            let tendon = rest.iter().sum::<f64>() * uniform(0.3, 0.9);
            let mut pose = ArmPose::new(&arm);
            let options = Model::new(LengthModel::Exact, Collisions::Exact).unwrap();
            forward(&Configuration::new(&arm, &k, tendon, options), &mut pose).unwrap();
            if !pose.solved_by_program() {
                continue;
            }
            searched += 1;
            let problems: Vec<SegmentProblem<'_>> = arm
                .segments()
                .iter()
                .zip(k.chunks_exact(6))
                .map(|(geometry, ring)| SegmentProblem {
                    geometry,
                    stiffness: ring,
                    directions: arm.directions(0),
                    cone: true,
                })
                .collect();
            let (mut lengths, mut bending) = (vec![0.0; n], vec![Vector2::zeros(); n]);
            let force = solve_arm_program(&problems, tendon, &mut lengths, &mut bending).unwrap();
            let sum: f64 = pose.segments.iter().map(|s| s.length).sum();
            assert!((sum - tendon).abs() < 1e-10 * tendon);
            for i in 0..n {
                assert!(
                    (lengths[i] - pose.segments[i].length).abs() < 1e-5,
                    "{lengths:?} {:?}",
                    pose.segments
                );
                assert!((bending[i] - pose.segments[i].s).norm() < 1e-5);
            }
            assert!(
                (force - pose.tendon_force).abs() < 1e-5 * force.max(1.0),
                "{force} {}",
                pose.tendon_force
            );
        }
        assert!(searched >= 10, "{searched}");
    }

    /// The two solvers of a nonlinear law's minimum, Newton on the whole arm and the force
    /// search over law segments, agree (random arms, polynomial and tabulated laws, free,
    /// on the plate limits and slack), and Newton is the one used.
    #[test]
    fn newton_and_the_force_search_agree_under_a_law() {
        use crate::model::SpringLaw;
        use crate::test_support::Rng;
        let laws = [
            SpringLaw::polynomial(&[0.03, 0.002]).unwrap(),
            SpringLaw::table(&[-30.0, 0.0, 2.0, 5.0, 30.0], &[-25.0, 0.0, 2.4, 7.5, 60.0]).unwrap(),
        ];
        let mut rng = Rng(51);
        let (mut limited, mut newton) = (0, 0);
        let trials = 80;
        for trial in 0..trials {
            let n = 1 + trial % 3;
            let plate = rng.uniform(8.0, 16.0);
            let arm = ArmGeometry::new(6, &vec![20.0; n], &vec![8.0; n], &vec![plate; n])
                .unwrap()
                .with_spring_laws(&[laws[trial % 2].clone()])
                .unwrap();
            let k: Vec<f64> = (0..6 * n).map(|_| rng.uniform(0.05, 3.0)).collect();
            let tendon = 20.0 * n as f64 * rng.uniform(0.35, 1.05);
            let mut by_newton = ArmPose::new(&arm);
            let options = Model::new(LengthModel::Exact, Collisions::Exact).unwrap();
            segment_lengths(
                &Configuration::new(&arm, &k, tendon, options),
                &mut by_newton,
            )
            .unwrap();
            let mut direct = by_newton.clone();
            if law_lengths_by_newton(&arm, &k, tendon, Collisions::Exact, &mut direct).is_ok() {
                newton += 1;
            }
            let mut searched = by_newton.clone();
            law_lengths_by_force_search(&arm, &k, tendon, Collisions::Exact, &mut searched);
            for i in 0..n {
                assert!(
                    (by_newton.lengths[i] - searched.lengths[i]).abs() < 1e-8,
                    "{trial}: {:?} vs {:?}",
                    by_newton.lengths,
                    searched.lengths
                );
                assert!((by_newton.bending[i] - searched.bending[i]).norm() < 1e-8);
                let s = by_newton.bending[i].norm();
                limited += usize::from(arm.segments()[i].on_plate_limit(s, by_newton.lengths[i]));
            }
            assert!(
                (by_newton.tendon_force - searched.tendon_force).abs()
                    < 1e-7 * searched.tendon_force.max(1.0)
            );
        }
        assert!(limited > 10, "{limited}");
        assert!(newton == trials, "Newton solved {newton} of {trials}");
    }
}
