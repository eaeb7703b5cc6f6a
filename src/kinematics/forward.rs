//! The whole arm: segment lengths under the tendon, each segment's equilibrium, and the
//! composition of plate frames into the end-effector pose (Eq. 5, base first).

use super::lengths::{searched_pose, segment_lengths};
use super::pose::ArmPose;
use super::segment::solve_segment;
use crate::error::{Error, Result};
use crate::loaded::{LoadedEquilibrium, LoadedProblem, Loads};
use crate::model::validate::check_finite;
use crate::model::{ArmGeometry, Collisions, Configuration, LengthModel, Quantity};
use crate::paper::{axial_force, series_compliance, tension_share, Real, SegmentPose};

/// `check_pose`: a taut tendon's segment lengths sum to it within this relative tolerance plus
/// this many units of the rest length's last digit.
const LENGTH_SUM_TOLERANCE: f64 = 1e-9;
const LENGTH_SUM_ROUNDING: f64 = 16.0;

/// Forward kinematics (Problem 2.1) of one configuration, written into `pose`; checked as
/// [`segment_lengths`] says.
pub fn forward(configuration: &Configuration<'_>, pose: &mut ArmPose) -> Result<()> {
    let &Configuration { arm, model, .. } = configuration;
    // The four-lane forward of the closed forms (`crate::vectorised`) follows this path's
    // steps and checks with the same generic arithmetic (`crate::paper`'s `Real`); a step
    // added here needs its lanes there too (the tests compare the two bit for bit).
    segment_lengths(configuration, pose)?;
    pose.energy = 0.0;
    // lengths='paper': F = -dE/dl_t = sum_i f_i dd_i/dl_t with dd_i/dl_t = 1/(K_i C) (Eq. 18).
    let compliance = series_compliance(pose.axial_stiffness.iter().copied());
    let mut tension = 0.0;
    for (i, (geometry, ring)) in arm
        .segments()
        .iter()
        .zip(configuration.stiffness.chunks_exact(arm.n_springs()))
        .enumerate()
    {
        let segment = if pose.by_program {
            searched_pose(arm, i, model.collisions(), pose)?
        } else {
            solve_segment(
                &pose.sums[i],
                geometry,
                pose.lengths[i],
                model.collisions(),
                i,
            )?
        };
        let directions = arm.directions(i);
        if model.collisions() == Collisions::None {
            check_springs_above_zero(arm, i, &segment)?;
        }
        pose.energy += if arm.is_linear() {
            segment.energy(geometry, ring, directions)
        } else {
            // sum_v k_v W(l0 - |l_v|) under the segment's law.
            ring.iter()
                .zip(directions)
                .map(|(&k, &e)| {
                    let compression = geometry.rest_length - segment.spring_length(geometry, e);
                    k * arm.law(i).evaluate(compression).2
                })
                .sum::<f64>()
        };
        if model.lengths() == LengthModel::Paper && pose.series_force > 0.0 {
            let pull = axial_force(&pose.sums[i], geometry, ring, directions, &segment);
            tension += tension_share(pull, pose.axial_stiffness[i], compliance);
        }
        pose.frames[i + 1] = pose.frames[i].then(&segment, geometry.plate_thickness, i == 0);
        pose.segments[i] = segment;
    }
    if model.lengths() == LengthModel::Paper {
        pose.tendon_force = tension;
    }
    pose.potential = pose.energy;
    check_pose(arm, configuration.tendon_length, pose)
}

/// The equilibrium of one configuration under `loads` (a tip force and gravity on the
/// plate masses), written into `pose`: the minimum of the total potential
/// (`crate::loaded`), started from the unloaded equilibrium. Needs `lengths='exact'`.
pub fn forward_loaded(
    configuration: &Configuration<'_>,
    loads: Loads,
    pose: &mut ArmPose,
) -> Result<LoadedEquilibrium> {
    let problem = solve_loaded(configuration, loads, pose)?;
    Ok(problem.equilibrium(&mut pose.loaded))
}

/// [`forward_loaded`] into `pose` alone, without the equilibrium its derivatives start from
/// (what a batch of poses needs: nothing is allocated per configuration).
pub fn forward_loaded_pose(
    configuration: &Configuration<'_>,
    loads: Loads,
    pose: &mut ArmPose,
) -> Result<()> {
    solve_loaded(configuration, loads, pose).map(|_| ())
}

/// The loaded solve of [`forward_loaded`] in `pose`'s working memory, written into `pose`.
fn solve_loaded<'a>(
    configuration: &Configuration<'a>,
    loads: Loads,
    pose: &mut ArmPose,
) -> Result<LoadedProblem<'a>> {
    let &Configuration { arm, model, .. } = configuration;
    for (argument, vector) in [("tip_force", loads.tip_force), ("gravity", loads.gravity)] {
        let axis = |index: usize| format!("component {}", ["x", "y", "z"][index]);
        let allowed = "finite (N for tip_force, m/s^2 for gravity)";
        check_finite(argument, vector.iter(), axis, allowed)?;
    }
    // The loaded engine is the exact model's minimum of the total potential, with or
    // without a load.
    configuration.supports(Quantity::Forward, true)?;
    forward(configuration, pose)?;
    let problem = LoadedProblem::new(
        arm,
        configuration.stiffness,
        configuration.tendon_length,
        loads,
        model.collisions(),
    );
    problem.solve_in(&pose.segments, pose.tendon_force > 0.0, &mut pose.loaded)?;
    for i in 0..arm.n_segments() {
        let segment = problem.solved_segment(&pose.loaded, i);
        let geometry = &arm.segments()[i];
        if model.collisions() == Collisions::None {
            check_springs_above_zero(arm, i, &segment)?;
        }
        pose.lengths[i] = segment.length;
        pose.bending[i] = segment.s;
        pose.frames[i + 1] = pose.frames[i].then(&segment, geometry.plate_thickness, i == 0);
        pose.segments[i] = segment;
    }
    pose.by_program = true;
    pose.tendon_force = pose.loaded.tendon_force();
    pose.series_force = pose.tendon_force;
    pose.energy = pose.loaded.energy();
    pose.potential = pose.loaded.potential();
    check_pose(arm, configuration.tendon_length, pose)?;
    Ok(problem)
}

/// Without plates (`workspace='none'`) nothing keeps a spring of segment `i` from passing
/// through zero length: such a pose is an error.
fn check_springs_above_zero(arm: &ArmGeometry, i: usize, segment: &SegmentPose) -> Result<()> {
    let geometry = &arm.segments()[i];
    for (v, &direction) in arm.directions(i).iter().enumerate() {
        let length = segment.spring_length(geometry, direction);
        if length < 0.0 {
            return Err(Error::SpringThroughPlate {
                segment: i + 1,
                spring: v + 1,
                length,
            });
        }
    }
    Ok(())
}

/// The checks every pose passes before it is returned: a taut tendon's lengths sum to it,
/// and nothing is NaN or infinite.
fn check_pose(arm: &ArmGeometry, tendon_length: f64, pose: &ArmPose) -> Result<()> {
    let total: f64 = pose.lengths.iter().sum();
    if pose.tendon_force > 0.0 && misses_the_tendon(arm, total, tendon_length) {
        return Err(Error::Solver(format!(
            "the segment lengths sum to {} mm, not the taut tendon's {} mm: double \
             precision is exhausted for this input",
            crate::error::show(total),
            crate::error::show(tendon_length)
        )));
    }
    // A safety net: whatever the input, never hand back NaN or infinity as a pose.
    let tip = pose.tip();
    if !(tip.origin.iter().all(|v| v.is_finite())
        && tip.orientation.coords.iter().all(|v| v.is_finite())
        && pose.energy.is_finite()
        && pose.potential.is_finite()
        && pose.tendon_force.is_finite())
    {
        return Err(Error::Solver(
            "the equilibrium is not representable in floating point for this input (a \
             non-finite value appeared); rescale the stiffness or geometry"
                .into(),
        ));
    }
    Ok(())
}

/// Whether segment lengths summing to `total` (mm) miss a taut tendon of `tendon_length` (mm)
/// by more than rounding: `d = l0 - F/K` rounds to a few units of `l0`'s last digit, so that
/// much is allowed, no more.
#[inline(always)]
pub(crate) fn misses_the_tendon<T: Real>(arm: &ArmGeometry, total: T, tendon_length: T) -> T::Mask {
    let rounding = LENGTH_SUM_ROUNDING * f64::EPSILON * arm.rest_length_total();
    (total - tendon_length)
        .abs()
        .gt(tendon_length * LENGTH_SUM_TOLERANCE + rounding)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Model;

    fn table1_config2() -> (ArmGeometry, Vec<f64>) {
        (
            crate::test_support::hardware_arm(3),
            crate::test_support::TABLE1_II.to_vec(),
        )
    }

    #[test]
    fn uniform_rings_stand_straight() {
        let arm = ArmGeometry::new(6, &[31.0; 2], &[25.0; 2], &[63.0; 2]).unwrap();
        let mut pose = ArmPose::new(&arm);
        forward(
            &Configuration::new(&arm, &[1.0; 12], 40.0, Model::paper()),
            &mut pose,
        )
        .unwrap();
        let tip = pose.tip();
        assert!(tip.origin.xy().norm() < 1e-12);
        assert!((tip.origin.z - 40.0).abs() < 1e-12);
        assert!((tip.orientation.w - 1.0).abs() < 1e-15);
    }

    #[test]
    fn frames_compose_base_first_eq5() {
        let (arm, k) = table1_config2();
        let mut pose = ArmPose::new(&arm);
        forward(
            &Configuration::new(&arm, &k, 60.0, Model::paper()),
            &mut pose,
        )
        .unwrap();
        // Build T_1 T_2 T_3 as 4x4 matrices and compare with the stored frames.
        let mut total = nalgebra::Matrix4::<f64>::identity();
        for (i, seg) in pose.segments.iter().enumerate() {
            let mut t = nalgebra::Matrix4::identity();
            t.fixed_view_mut::<3, 3>(0, 0).copy_from(&seg.rotation());
            t.fixed_view_mut::<3, 1>(0, 3).copy_from(&seg.tip());
            total *= t;
            let frame = pose.frames[i + 1];
            assert!((total.fixed_view::<3, 1>(0, 3) - frame.origin).norm() < 1e-12);
            assert!((total.fixed_view::<3, 3>(0, 0) - frame.rotation).norm() < 1e-12);
            let from_q = nalgebra::UnitQuaternion::from_quaternion(frame.orientation)
                .to_rotation_matrix()
                .into_inner();
            assert!((from_q - frame.rotation).norm() < 1e-12);
        }
        let lengths: f64 = pose.segments.iter().map(|s| s.length).sum();
        assert!((lengths - 60.0).abs() < 1e-12);
    }

    #[test]
    fn worked_example_paper_lengths() {
        // The physics page's worked example: Table I configuration II, l_t = 40: paper lengths [8.359, 19.097, 12.543].
        let (arm, k) = table1_config2();
        let mut pose = ArmPose::new(&arm);
        forward(
            &Configuration::new(&arm, &k, 40.0, Model::paper()),
            &mut pose,
        )
        .unwrap();
        let expected = [8.359, 19.097, 12.543];
        for (seg, want) in pose.segments.iter().zip(expected) {
            assert!((seg.length - want).abs() < 5e-4, "{} vs {want}", seg.length);
        }
    }

    #[test]
    fn bad_stiffness_names_segment_and_spring() {
        let (arm, mut k) = table1_config2();
        k[7] = -1.0;
        let mut pose = ArmPose::new(&arm);
        let err = forward(
            &Configuration::new(&arm, &k, 40.0, Model::paper()),
            &mut pose,
        )
        .unwrap_err();
        assert!(err.to_string().contains("segment 2, spring 2"), "{err}");
    }
}
