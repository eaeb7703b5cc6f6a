//! The whole arm: segment lengths under the tendon, each segment's equilibrium, and the
//! composition of plate frames into the end-effector pose (Eq. 5, base first).

use nalgebra::{Matrix3, Quaternion, Vector2, Vector3};

#[cfg(test)]
use crate::convex::{solve_arm_program, SegmentProblem};
use crate::error::{Error, Result};
use crate::exact::{solve_by_force_search, solve_segments_by_force_search};
use crate::geometry::ArmGeometry;
use crate::lanes::{matrix_product, matrix_vector, quaternion_product, Rows3};
use crate::law_segment::LawSegment;
use crate::lengths::springs_in_series;
use crate::loaded::{LoadedEquilibrium, LoadedProblem, Loads};
use crate::model::Collisions;
use crate::model::LengthModel;
use crate::model::{Model, Quantity};
use crate::ring::{check_conditioning, RingSums};
use crate::segment::{solve, SegmentPose};
use crate::tension::axial_force;

/// A plate frame in the global (base) frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Orientation of the plate in the base frame.
    pub rotation: Matrix3<f64>,
    /// Centre of the plate, mm.
    pub origin: Vector3<f64>,
    /// The same rotation as a quaternion `[w, x, y, z]`, kept to avoid a matrix-to-quaternion
    /// conversion.
    pub orientation: Quaternion<f64>,
}

impl Frame {
    /// This plate's frame followed by a segment and its top plate of `thickness` (mm): base
    /// first, `T_global,i = T_global,i-1 * T(S_i)` (the documented reading of Eq. 5), the plate a
    /// rigid offset along its normal. `first`: this frame is the base (identity), taken as is.
    fn then(&self, segment: &SegmentPose, thickness: f64, first: bool) -> Frame {
        let (rotation, chord, orientation) = segment.frame_parts();
        let tip = chord + rotation.column(2) * thickness;
        if first {
            return Frame {
                rotation,
                origin: tip,
                orientation,
            };
        }
        // Written once over `Real` for this and the four-lane forward (`closed_form_lanes`), which
        // must agree bit for bit.
        let previous = rows_of(&self.rotation);
        let turned = matrix_vector(&previous, &[tip.x, tip.y, tip.z]);
        let [w, x, y, z] = quaternion_product(
            &quaternion_parts(&self.orientation),
            &quaternion_parts(&orientation),
        );
        Frame {
            rotation: from_rows(&matrix_product(&previous, &rows_of(&rotation))),
            origin: self.origin + Vector3::from(turned),
            orientation: Quaternion::new(w, x, y, z),
        }
    }

    /// The base frame.
    pub fn identity() -> Self {
        Frame {
            rotation: Matrix3::identity(),
            origin: Vector3::zeros(),
            orientation: Quaternion::identity(),
        }
    }
}

/// `check_pose`: a taut tendon's segment lengths sum to it within this relative tolerance plus
/// this many units of the rest length's last digit (shared with `closed_form_lanes`).
pub(crate) const LENGTH_SUM_TOLERANCE: f64 = 1e-9;
pub(crate) const LENGTH_SUM_ROUNDING: f64 = 16.0;

/// A rotation's rows.
fn rows_of(m: &Matrix3<f64>) -> Rows3<f64> {
    std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]))
}

/// The rotation with rows `rows`.
fn from_rows(rows: &Rows3<f64>) -> Matrix3<f64> {
    Matrix3::from_fn(|r, c| rows[r][c])
}

/// `[w, x, y, z]` (the library's quaternion order).
pub(crate) fn quaternion_parts(q: &Quaternion<f64>) -> [f64; 4] {
    [q.w, q.i, q.j, q.k]
}

/// The full equilibrium of one configuration. Allocated once by [`ArmPose::new`] and
/// overwritten by every [`forward`], so batch loops do not allocate.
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
    axial_stiffness: Vec<f64>,
    lengths: Vec<f64>,
    /// Whether the lengths (and `bending`) came from the whole-arm program of `lengths='exact'`.
    by_program: bool,
    bending: Vec<Vector2<f64>>,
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

    /// Segment lengths `d_i` (mm) of the last [`segment_lengths`] or forward solve.
    pub fn lengths(&self) -> &[f64] {
        &self.lengths
    }

    /// The end-effector (last plate) frame.
    pub fn tip(&self) -> &Frame {
        self.frames.last().expect("an arm has at least one segment")
    }
}

/// Validate one configuration and fill the ring sums, the segment lengths under the tendon
/// and the tendon force of `pose`. `stiffness` holds `n_segments * n_springs` values, N/mm,
/// segment-major (segment 0 is the base); `tendon_length` is in mm.
///
/// With `lengths = Exact` the closed form (Eq. 18 with `K_eff`) holds while every length
/// stays positive and, for `workspace = Exact`, no collision cone binds; otherwise the
/// whole-arm program is solved and its bending kept in `pose` for [`forward`].
pub fn segment_lengths(
    arm: &ArmGeometry,
    stiffness: &[f64],
    tendon_length: f64,
    options: Model,
    pose: &mut ArmPose,
) -> Result<()> {
    if stiffness.len() != arm.n_stiffness() {
        return Err(Error::InvalidArgument {
            argument: "stiffness",
            message: format!(
                "got {} values, expected n_segments * n_springs = {}",
                stiffness.len(),
                arm.n_stiffness()
            ),
        });
    }
    arm.validate_stiffness(stiffness)?;
    options.supports(Quantity::Forward, arm.is_linear(), false)?;
    if !arm.is_linear() {
        arm.laws_stiffen(options.collisions() == Collisions::Exact)?;
    }
    pose.by_program = false;
    for (i, ring) in stiffness.chunks_exact(arm.n_springs()).enumerate() {
        pose.sums[i] = RingSums::new(ring, arm.directions(i));
        check_conditioning(&pose.sums[i], i)?;
        pose.axial_stiffness[i] = match options.lengths() {
            LengthModel::Paper => pose.sums[i].total,
            LengthModel::Exact => pose.sums[i].effective_axial_stiffness(),
        };
        if !(pose.axial_stiffness[i] > 0.0 && pose.axial_stiffness[i].is_finite()) {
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
    match options.lengths() {
        LengthModel::Paper => {
            // The tension of the pose follows from the bending (see `forward`).
            pose.series_force = springs_in_series(
                rest,
                &pose.axial_stiffness,
                tendon_length,
                &mut pose.lengths,
            )?;
            pose.tendon_force = pose.series_force;
        }
        LengthModel::Exact if !arm.is_linear() => {
            law_lengths(arm, stiffness, tendon_length, options.collisions(), pose)
        }
        LengthModel::Exact => exact_lengths(arm, tendon_length, options.collisions(), pose)?,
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
                crate::geometry::length_2d(free.x, free.y) <= geometry.max_inclination_sine(d)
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
    let start = (0..arm.n_segments())
        .map(|i| {
            if pose.by_program {
                searched_pose(arm, i, workspace, pose)
            } else {
                solve(
                    &pose.sums[i],
                    &arm.segments()[i],
                    pose.lengths[i],
                    workspace,
                    i,
                )
            }
        })
        .collect::<Result<Vec<SegmentPose>>>()?;
    let problem = LoadedProblem::new(arm, stiffness, tendon_length, Loads::none(), workspace);
    let equilibrium = problem.solve(&start, pose.tendon_force > 0.0)?;
    for (i, segment) in equilibrium.segments.iter().enumerate() {
        pose.lengths[i] = segment.length;
        pose.bending[i] = segment.s;
    }
    pose.by_program = true;
    pose.tendon_force = equilibrium.tendon_force;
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

/// Segment `i`'s pose as the whole-arm force search left it (`lengths='exact'` where a
/// limit binds or a segment closes).
fn searched_pose(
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

/// Forward kinematics (Problem 2.1) of one configuration, written into `pose`.
/// Arguments as in [`segment_lengths`].
pub fn forward(
    arm: &ArmGeometry,
    stiffness: &[f64],
    tendon_length: f64,
    options: Model,
    pose: &mut ArmPose,
) -> Result<()> {
    // Mirrored lane by lane, for batches of the closed forms, in `closed_form_lanes`: a
    // change to this path, its solves or its checks changes that too (the tests compare
    // the two bit for bit).
    segment_lengths(arm, stiffness, tendon_length, options, pose)?;
    pose.energy = 0.0;
    // lengths='paper': F = -dE/dl_t = sum_i f_i dd_i/dl_t with dd_i/dl_t = 1/(K_i C) (Eq. 18).
    let compliance: f64 = pose.axial_stiffness.iter().map(|k| 1.0 / k).sum();
    let mut tension = 0.0;
    for (i, (geometry, ring)) in arm
        .segments()
        .iter()
        .zip(stiffness.chunks_exact(arm.n_springs()))
        .enumerate()
    {
        let segment = if pose.by_program {
            searched_pose(arm, i, options.collisions(), pose)?
        } else {
            solve(
                &pose.sums[i],
                geometry,
                pose.lengths[i],
                options.collisions(),
                i,
            )?
        };
        let directions = arm.directions(i);
        if options.collisions() == Collisions::None {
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
        if options.lengths() == LengthModel::Paper && pose.series_force > 0.0 {
            tension += axial_force(&pose.sums[i], geometry, ring, directions, &segment)
                / (pose.axial_stiffness[i] * compliance);
        }
        pose.frames[i + 1] = pose.frames[i].then(&segment, geometry.plate_thickness, i == 0);
        pose.segments[i] = segment;
    }
    if options.lengths() == LengthModel::Paper {
        pose.tendon_force = tension;
    }
    pose.potential = pose.energy;
    check_pose(arm, tendon_length, pose)
}

/// The equilibrium of one configuration under `loads` (a tip force and gravity on the
/// plate masses), written into `pose`: the minimum of the total potential
/// (`crate::loaded`), started from the unloaded equilibrium. Needs `lengths='exact'`.
pub fn forward_loaded(
    arm: &ArmGeometry,
    stiffness: &[f64],
    tendon_length: f64,
    options: Model,
    loads: Loads,
    pose: &mut ArmPose,
) -> Result<LoadedEquilibrium> {
    for (argument, vector) in [("tip_force", loads.tip_force), ("gravity", loads.gravity)] {
        for (axis, &value) in ["x", "y", "z"].iter().zip(vector.iter()) {
            if !value.is_finite() {
                return Err(Error::invalid(
                    argument,
                    format!("component {axis}"),
                    value,
                    "finite (N for tip_force, m/s^2 for gravity)",
                ));
            }
        }
    }
    // The loaded engine is the exact model's minimum of the total potential, with or
    // without a load.
    options.supports(Quantity::Forward, arm.is_linear(), true)?;
    forward(arm, stiffness, tendon_length, options, pose)?;
    let problem = LoadedProblem::new(arm, stiffness, tendon_length, loads, options.collisions());
    let equilibrium = problem.solve(&pose.segments, pose.tendon_force > 0.0)?;
    for (i, segment) in equilibrium.segments.iter().enumerate() {
        let geometry = &arm.segments()[i];
        if options.collisions() == Collisions::None {
            check_springs_above_zero(arm, i, segment)?;
        }
        pose.lengths[i] = segment.length;
        pose.bending[i] = segment.s;
        pose.frames[i + 1] = pose.frames[i].then(segment, geometry.plate_thickness, i == 0);
        pose.segments[i] = *segment;
    }
    pose.by_program = true;
    pose.tendon_force = equilibrium.tendon_force;
    pose.series_force = equilibrium.tendon_force;
    pose.energy = equilibrium.energy;
    pose.potential = equilibrium.potential;
    check_pose(arm, tendon_length, pose)?;
    Ok(equilibrium)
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
    // d = l0 - F/K rounds to a few units of l0's last digit: allow for that, no more.
    let rounding = LENGTH_SUM_ROUNDING * f64::EPSILON * arm.rest_length_total();
    if pose.tendon_force > 0.0
        && (total - tendon_length).abs() > LENGTH_SUM_TOLERANCE * tendon_length + rounding
    {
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

#[cfg(test)]
mod tests {
    use super::*;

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
        forward(&arm, &[1.0; 12], 40.0, Model::paper(), &mut pose).unwrap();
        let tip = pose.tip();
        assert!(tip.origin.xy().norm() < 1e-12);
        assert!((tip.origin.z - 40.0).abs() < 1e-12);
        assert!((tip.orientation.w - 1.0).abs() < 1e-15);
    }

    #[test]
    fn frames_compose_base_first_eq5() {
        let (arm, k) = table1_config2();
        let mut pose = ArmPose::new(&arm);
        forward(&arm, &k, 60.0, Model::paper(), &mut pose).unwrap();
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
        forward(&arm, &k, 40.0, Model::paper(), &mut pose).unwrap();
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
        let err = forward(&arm, &k, 40.0, Model::paper(), &mut pose).unwrap_err();
        assert!(err.to_string().contains("segment 2, spring 2"), "{err}");
    }
}

#[cfg(test)]
mod exact_tests {
    use super::*;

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
        segment_lengths(&arm, &k, 40.0, options, &mut pose).unwrap();
        assert!(!pose.solved_by_program());
        for (&length, want) in pose.lengths().iter().zip([5.127, 20.410, 14.463]) {
            assert!((length - want).abs() < 5e-4, "{length} vs {want}");
        }
        // Without plates this minimum needs segment 1's spring 4 at about -3.1 mm (through
        // its plate): the length model is right, but no pose has it.
        assert!(matches!(
            forward(&arm, &k, 40.0, options, &mut ArmPose::new(&arm)),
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
            forward(&arm, &k, tendon, options, &mut pose).unwrap();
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
        use crate::law::SpringLaw;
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
            segment_lengths(&arm, &k, tendon, options, &mut by_newton).unwrap();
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
