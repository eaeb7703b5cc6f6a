//! The kernels of the pose itself: `forward`, everything a `Pose` reports (four configurations
//! at a time on the vector units where the closed forms cover them, `closed_form_lanes`), and
//! `frames`, every plate's transform.

use super::arm_kernel::{
    declare_outputs, write_tip, ArmKernel, At, Declared, Quantity, STIFFNESS, TENDON_LENGTH,
};
use super::closed_form_lanes::{forward_lanes, ClosedForm, LanePoses};
use super::kernel::{run_rows, Chunk, InputRow, Output, Row};
use super::lanes::{with_vector_units, F64x4, Mask4, LANES};
use crate::error::Result;
use crate::kinematics::ArmPose;
use crate::model::{ArmGeometry, SpringLaw};
use crate::paper::SegmentPose;

/// `forward`: everything a `Pose` reports.
pub(crate) struct Forward;

declare_outputs!(Forward, |arm| {
    POSITION: real "position" [3],
    QUATERNION: real "quaternion" [4],
    SEGMENT_TIPS: real "segment_tips" [arm.n_segments(), 3],
    SEGMENT_LENGTHS: real "segment_lengths" [arm.n_segments()],
    TENDON_FORCE: real "tendon_force" [],
    ENERGY: real "energy" [],
    AT_LIMIT: flag "at_limit" [arm.n_segments()],
    SPRING_LENGTHS: real "spring_lengths" [arm.n_segments(), arm.n_springs()],
    SPRING_FORCES: real "spring_forces" [arm.n_segments(), arm.n_springs()],
    POTENTIAL: real "potential" [],
});

impl Quantity for Forward {
    type Scratch = ArmPose;

    fn compute(&self, at: &At<'_>, pose: &mut ArmPose, out: &mut Row<'_, '_>) -> Result<()> {
        at.forward(pose)?;
        Forward::write(at, pose, out);
        Ok(())
    }

    /// The closed forms (the paper model, and the exact modes where no limit binds; linear
    /// springs, no load) four configurations at a time on the vector units
    /// (`closed_form_lanes`), bit for bit as `compute`; the rows they do not cover, the rest of
    /// the chunk and every other model one by one through `compute`.
    fn compute_chunk(
        kernel: &ArmKernel<'_, Self>,
        pose: &mut ArmPose,
        chunk: &mut Chunk<'_, '_>,
    ) -> Result<()> {
        let (arm, rows) = (kernel.arm, chunk.inputs.rows);
        let model = match ClosedForm::of(arm, kernel.options) {
            Some(model) if !kernel.loaded => model,
            _ => return run_rows(kernel, pose, chunk, 0..rows),
        };
        let blocks = rows / LANES;
        if blocks == 0 {
            return run_rows(kernel, pose, chunk, 0..rows);
        }
        // The lanes never fail: the rows they leave are computed afterwards, in order, so the
        // lowest failing row still reports first.
        let (inputs, mut left) = (chunk.inputs, Vec::new());
        with_vector_units(
            #[inline(always)]
            || {
                let mut fields = Forward::fields(chunk);
                let mut lanes = LanePoses::new();
                for first in (0..blocks).map(|block| block * LANES) {
                    let rows: [InputRow<'_>; LANES] =
                        std::array::from_fn(|lane| inputs.row(first + lane));
                    let stiffness = rows.each_ref().map(|row| row.get(STIFFNESS));
                    let tendon_length = F64x4::from_fn(|lane| rows[lane].scalar(TENDON_LENGTH));
                    let general = forward_lanes(arm, model, stiffness, tendon_length, &mut lanes);
                    Forward::write_lanes(arm, &lanes, general, first, &mut fields);
                    left.extend(
                        (0..LANES)
                            .filter(|&lane| general.lane(lane))
                            .map(|l| first + l),
                    );
                }
            },
        );
        for row in left.into_iter().chain(blocks * LANES..rows) {
            run_rows(kernel, pose, chunk, row..row + 1)?;
        }
        Ok(())
    }
}

/// A chunk's rows of each `forward` field asked for (`None` for the others).
struct ForwardFields<'c> {
    position: Option<&'c mut [f64]>,
    quaternion: Option<&'c mut [f64]>,
    segment_tips: Option<&'c mut [f64]>,
    segment_lengths: Option<&'c mut [f64]>,
    tendon_force: Option<&'c mut [f64]>,
    energy: Option<&'c mut [f64]>,
    potential: Option<&'c mut [f64]>,
    spring_lengths: Option<&'c mut [f64]>,
    spring_forces: Option<&'c mut [f64]>,
    at_limit: Option<&'c mut [bool]>,
}

impl Forward {
    /// Copy out the fields of `pose` asked for (its segments, frames, tendon force, energy and
    /// potential; the pose is computed whole either way).
    fn write(at: &At<'_>, pose: &ArmPose, out: &mut Row<'_, '_>) {
        let arm = at.arm;
        if out.wants(Self::POSITION) || out.wants(Self::QUATERNION) {
            let [position, quaternion] = out.get_disjoint([Self::POSITION, Self::QUATERNION]);
            write_tip(pose, position, quaternion);
        }
        if out.wants(Self::SEGMENT_TIPS) {
            for (slot, frame) in out
                .get(Self::SEGMENT_TIPS)
                .chunks_exact_mut(3)
                .zip(&pose.frames[1..])
            {
                slot.copy_from_slice(frame.origin.as_slice());
            }
        }
        if out.wants(Self::SEGMENT_LENGTHS) {
            for (slot, segment) in out
                .get(Self::SEGMENT_LENGTHS)
                .iter_mut()
                .zip(&pose.segments)
            {
                *slot = segment.length;
            }
        }
        out.get(Self::TENDON_FORCE)[0] = pose.tendon_force;
        out.get(Self::ENERGY)[0] = pose.energy;
        out.get(Self::POTENTIAL)[0] = pose.potential;
        if out.wants(Self::AT_LIMIT) {
            for (slot, segment) in out.flags(Self::AT_LIMIT).iter_mut().zip(&pose.segments) {
                *slot = segment.at_limit;
            }
        }
        if !(out.wants(Self::SPRING_LENGTHS) || out.wants(Self::SPRING_FORCES)) {
            return;
        }
        let [lengths, forces] = out.get_disjoint([Self::SPRING_LENGTHS, Self::SPRING_FORCES]);
        write_springs(arm, at.stiffness, &pose.segments, lengths, forces);
    }

    /// The chunk's rows of the fields asked for.
    fn fields<'c>(outputs: &'c mut Chunk<'_, '_>) -> ForwardFields<'c> {
        let (reals, [at_limit]) = outputs.wanted(
            [
                Self::POSITION,
                Self::QUATERNION,
                Self::SEGMENT_TIPS,
                Self::SEGMENT_LENGTHS,
                Self::TENDON_FORCE,
                Self::ENERGY,
                Self::POTENTIAL,
                Self::SPRING_LENGTHS,
                Self::SPRING_FORCES,
            ],
            [Self::AT_LIMIT],
        );
        let [position, quaternion, segment_tips, segment_lengths, tendon_force, energy, potential, spring_lengths, spring_forces] =
            reals;
        ForwardFields {
            position,
            quaternion,
            segment_tips,
            segment_lengths,
            tendon_force,
            energy,
            potential,
            spring_lengths,
            spring_forces,
            at_limit,
        }
    }

    /// Rows `first..first + LANES` of a chunk from the lanes' poses, but the lanes in
    /// `general` (the same values [`Forward::write`] copies from a pose).
    #[inline(always)]
    fn write_lanes(
        arm: &ArmGeometry,
        lanes: &LanePoses,
        general: Mask4,
        first: usize,
        fields: &mut ForwardFields<'_>,
    ) {
        let (n_segments, n_springs) = (arm.n_segments(), arm.n_springs());
        let last = n_segments - 1;
        let row =
            |field: &mut Option<&mut [f64]>, values: &[F64x4]| put(field, values, first, general);
        row(&mut fields.position, &lanes.origin[last]);
        row(&mut fields.quaternion, &lanes.orientation[last]);
        row(
            &mut fields.segment_tips,
            lanes.origin[..n_segments].as_flattened(),
        );
        row(&mut fields.segment_lengths, &lanes.length[..n_segments]);
        row(
            &mut fields.tendon_force,
            std::slice::from_ref(&lanes.tendon_force),
        );
        row(&mut fields.energy, std::slice::from_ref(&lanes.energy));
        row(&mut fields.potential, std::slice::from_ref(&lanes.energy));
        if let Some(out) = fields.at_limit.as_deref_mut() {
            for lane in (0..LANES).filter(|&lane| !general.lane(lane)) {
                let row = &mut out[n_segments * (first + lane)..n_segments * (first + lane + 1)];
                for (slot, flag) in row.iter_mut().zip(&lanes.at_limit) {
                    *slot = flag.lane(lane);
                }
            }
        }
        let size = n_segments * n_springs;
        for i in 0..n_segments {
            let (offset, springs) = (i * n_springs, ..n_springs);
            for (field, values) in [
                (
                    &mut fields.spring_lengths,
                    &lanes.spring_lengths[i][springs],
                ),
                (&mut fields.spring_forces, &lanes.spring_forces[i][springs]),
            ] {
                put_at((field, size, offset), values, first, general);
            }
        }
    }
}

/// Rows `first..first + LANES` of one field (`values.len()` values per configuration) from the
/// lanes, but those in `general`.
#[inline(always)]
fn put(field: &mut Option<&mut [f64]>, values: &[F64x4], first: usize, general: Mask4) {
    put_at((field, values.len(), 0), values, first, general);
}

/// [`put`] into part of a field: `(field, its values per configuration, where in each
/// configuration's values these start)`.
#[inline(always)]
fn put_at(
    (field, size, offset): (&mut Option<&mut [f64]>, usize, usize),
    values: &[F64x4],
    first: usize,
    general: Mask4,
) {
    if let Some(out) = field.as_deref_mut() {
        let block = &mut out[size * first..size * (first + LANES)];
        for (lane, row) in block.chunks_exact_mut(size).enumerate() {
            if !general.lane(lane) {
                for (slot, value) in row[offset..offset + values.len()].iter_mut().zip(values) {
                    *slot = value.0[lane];
                }
            }
        }
    }
}

/// Spring lengths (Eq. 35, mm) and forces (N, compression positive) of one configuration.
fn write_springs(
    arm: &ArmGeometry,
    stiffness: &[f64],
    segments: &[SegmentPose],
    lengths: &mut [f64],
    forces: &mut [f64],
) {
    let n_springs = arm.n_springs();
    for (i, (segment, geometry)) in segments.iter().zip(arm.segments()).enumerate() {
        let ring = i * n_springs..(i + 1) * n_springs;
        let law = arm.law(i);
        let linear = matches!(law, SpringLaw::Linear);
        for (((length, force), &k), &direction) in lengths[ring.clone()]
            .iter_mut()
            .zip(&mut forces[ring.clone()])
            .zip(&stiffness[ring])
            .zip(arm.directions(i))
        {
            *length = segment.spring_length(geometry, direction);
            // Compression positive: k f(l0 - |l_v|), N (k (l0 - |l_v|) for linear springs,
            // written inline: the law's general evaluation was a tenth of a forward).
            let compression = geometry.rest_length - *length;
            *force = k * if linear {
                compression
            } else {
                law.evaluate(compression).0
            };
        }
    }
}

/// `frames`: the `n_segments + 1` plate transforms as row-major 4x4 matrices, base first.
pub(crate) struct Frames;

declare_outputs!(Frames, |arm| {
    FRAMES: real "frames" [arm.n_segments() + 1, 4, 4],
});

impl Quantity for Frames {
    type Scratch = ArmPose;

    fn compute(&self, at: &At<'_>, pose: &mut ArmPose, out: &mut Row<'_, '_>) -> Result<()> {
        at.forward(pose)?;
        for (slot, frame) in out.get(Self::FRAMES).chunks_exact_mut(16).zip(&pose.frames) {
            for row in 0..3 {
                for col in 0..3 {
                    slot[4 * row + col] = frame.rotation[(row, col)];
                }
                slot[4 * row + 3] = frame.origin[row];
            }
            slot[12..16].copy_from_slice(&[0.0, 0.0, 0.0, 1.0]);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::batch::run_batch;
    use super::super::derivatives::Jacobian;
    use super::super::kernel::{Input, Kernel, Row};
    use super::super::segments::Equilibrium;
    use super::*;
    use crate::model::Configuration;
    use crate::model::{Collisions, LengthModel, Model};
    use crate::test_support::hardware_arm;

    fn exact_modes() -> Model {
        Model::new(LengthModel::Exact, Collisions::Exact).unwrap()
    }

    fn kernel<Q: Quantity>(arm: &ArmGeometry, options: Model, quantity: Q) -> ArmKernel<'_, Q> {
        ArmKernel {
            arm,
            options,
            quantity,
            loaded: false,
        }
    }

    #[test]
    fn outputs_are_declared_once_with_their_shapes() {
        let arm = ArmGeometry::new(6, &[31.0; 3], &[25.0; 3], &[63.0; 3]).unwrap();
        let outputs = Forward::declared(&arm);
        assert_eq!(outputs[Forward::SPRING_FORCES].name, "spring_forces");
        assert_eq!(outputs[Forward::SPRING_FORCES].shape(), &[3, 6]);
        assert_eq!(outputs[Forward::TENDON_FORCE].size(), 1);
        let jacobian = Jacobian::declared(&arm);
        assert_eq!(
            jacobian[Jacobian::POSITION_BY_STIFFNESS].shape(),
            &[3, 3, 6]
        );
        let mut names: Vec<_> = jacobian.iter().map(|o| o.name).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), jacobian.len());
    }

    /// A kernel run one configuration at a time (the batch driver's default), whatever the
    /// kernel's own chunk path.
    struct OneByOne<'k, K>(&'k K);

    impl<K: Kernel> Kernel for OneByOne<'_, K> {
        type Scratch = K::Scratch;
        fn scratch(&self) -> Result<K::Scratch> {
            self.0.scratch()
        }
        fn outputs(&self) -> Vec<Output> {
            self.0.outputs()
        }
        fn run(&self, scratch: &mut K::Scratch, row: &mut Row<'_, '_>) -> Result<()> {
            self.0.run(scratch, row)
        }
    }

    /// Random rings with some at the collision limit, slack tendons, rings near and past the
    /// dominant-spring ratio of the pivoted solve, and a uniform ring at its rest length (zero
    /// bending).
    fn mixed_inputs(arm: &ArmGeometry, n: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
        let mut rng = crate::test_support::Rng(seed);
        let rest = arm.rest_length_total();
        let mut stiffness = Vec::new();
        let mut tendon = Vec::new();
        for row in 0..n {
            for _ in 0..arm.n_segments() {
                let ring: Vec<f64> = (0..arm.n_springs())
                    .map(|v| match row % 7 {
                        5 => 1.0,
                        6 if v == 1 => [0.9e4, 2e4][row % 2],
                        _ => rng.uniform(0.2, 3.0),
                    })
                    .collect();
                stiffness.extend(ring);
            }
            tendon.push(match row % 7 {
                5 => rest,
                4 => rest * rng.uniform(1.0, 1.3),
                _ => rest * rng.uniform(0.6, 1.0),
            });
        }
        (stiffness, tendon)
    }

    #[test]
    fn closed_form_lanes_are_the_general_path_bit_for_bit() {
        let thick = hardware_arm(3)
            .with_plate_thickness(&[2.0, 3.0, 1.5])
            .unwrap();
        let eight_springs = ArmGeometry::new(8, &[40.0, 31.0], &[20.0, 25.0], &[50.0, 63.0])
            .unwrap()
            .with_spring_angles(&[0.0, 0.7, 1.5, 2.2, 3.2, 3.9, 4.6, 5.5], &[0.0, 0.3])
            .unwrap();
        let arms = [
            hardware_arm(1),
            hardware_arm(2),
            thick,
            hardware_arm(5),
            eight_springs,
        ];
        for (a, arm) in arms.iter().enumerate() {
            // 4 * 50 + 3 rows: whole blocks of lanes and a tail.
            let n = 203;
            let (k, t) = mixed_inputs(arm, n, 7 + a as u64);
            let inputs = [Input::full(&k, arm.n_stiffness()), Input::full(&t, 1)];
            for options in [Model::paper(), exact_modes()] {
                let forward = kernel(arm, options, Forward);
                let lanes = run_batch(&forward, n, &inputs).unwrap();
                let general = run_batch(&OneByOne(&forward), n, &inputs).unwrap();
                for (slot, (ours, theirs)) in lanes.iter().zip(&general).enumerate() {
                    for (row, (x, y)) in ours.iter().zip(theirs).enumerate() {
                        assert!(
                            x.to_bits() == y.to_bits(),
                            "arm {a}, {options:?}, output {slot}, value {row}: {x} != {y}"
                        );
                    }
                }
                // The mix reached the limit (in the exact modes: the force search's rows) and
                // slack tendons.
                let limited = lanes[Forward::AT_LIMIT]
                    .iter()
                    .filter(|&&f| f == 1.0)
                    .count();
                assert!(
                    limited > 0 && limited < lanes[Forward::AT_LIMIT].len(),
                    "arm {a}"
                );
                assert!(lanes[Forward::TENDON_FORCE].contains(&0.0));
            }
        }
    }

    #[test]
    fn closed_form_lanes_cover_ordinary_rings_and_leave_the_rest() {
        let arm = hardware_arm(3);
        let (k, t) = mixed_inputs(&arm, 8, 3);
        let rows: Vec<&[f64]> = k.chunks_exact(arm.n_stiffness()).collect();
        let mut poses = LanePoses::new();
        // Rows 0-3: random rings; rows 4-7: slack, uniform at rest, dominant spring, random.
        let first = forward_lanes(
            &arm,
            ClosedForm::Paper,
            [rows[0], rows[1], rows[2], rows[3]],
            F64x4::from_fn(|lane| t[lane]),
            &mut poses,
        );
        assert_eq!(first, super::super::lanes::Mask4::splat(false));
        let second = forward_lanes(
            &arm,
            ClosedForm::Paper,
            [rows[4], rows[5], rows[6], rows[7]],
            F64x4::from_fn(|lane| t[4 + lane]),
            &mut poses,
        );
        // Only the ring with a spring 2e4 times the softest goes to the general path.
        assert_eq!(second.to_array(), [false, false, true, false]);
        let mut bad = rows[0].to_vec();
        bad[4] = f64::NAN;
        let invalid = forward_lanes(
            &arm,
            ClosedForm::Paper,
            [rows[0], &bad, rows[1], rows[2]],
            F64x4::from_fn(|lane| [t[0], t[1], -1.0, t[2]][lane]),
            &mut poses,
        );
        assert_eq!(invalid.to_array(), [false, true, true, false]);
        // Arms beyond the lanes' room take the general path whole.
        let (paper, exact) = (Model::paper(), exact_modes());
        assert_eq!(ClosedForm::of(&arm, paper), Some(ClosedForm::Paper));
        assert_eq!(ClosedForm::of(&arm, exact), Some(ClosedForm::ExactFree));
        let none = Model::new(LengthModel::Paper, Collisions::None).unwrap();
        assert_eq!(ClosedForm::of(&arm, none), None);
        assert_eq!(ClosedForm::of(&hardware_arm(9), paper), None);
        let many_springs = ArmGeometry::new(20, &[31.0], &[25.0], &[63.0]).unwrap();
        assert_eq!(ClosedForm::of(&many_springs, paper), None);
    }

    #[test]
    fn the_lanes_are_the_same_bits_on_the_baseline_instruction_set() {
        // `with_vector_units` picks AVX2 where the processor has it; the baseline build of the
        // same lanes must agree bit for bit.
        let arm = hardware_arm(3)
            .with_plate_thickness(&[1.0, 2.0, 0.5])
            .unwrap();
        let (k, t) = mixed_inputs(&arm, 64, 9);
        let rows: Vec<&[f64]> = k.chunks_exact(arm.n_stiffness()).collect();
        for model in [ClosedForm::Paper, ClosedForm::ExactFree] {
            for first in (0..64).step_by(LANES) {
                let stiffness = std::array::from_fn(|lane| rows[first + lane]);
                let tendon = F64x4::from_fn(|lane| t[first + lane]);
                let (mut baseline, mut wide) = (LanePoses::new(), LanePoses::new());
                let plain = forward_lanes(&arm, model, stiffness, tendon, &mut baseline);
                let vector = with_vector_units(
                    #[inline(always)]
                    || forward_lanes(&arm, model, stiffness, tendon, &mut wide),
                );
                assert_eq!(plain, vector);
                let bits = |poses: &LanePoses| {
                    let mut all: Vec<u64> = Vec::new();
                    for i in 0..arm.n_segments() {
                        let values = [poses.length[i], poses.bending[i][0], poses.bending[i][1]]
                            .into_iter()
                            .chain(poses.origin[i])
                            .chain(poses.orientation[i])
                            .chain(poses.spring_forces[i]);
                        all.extend(values.flat_map(|v| v.0.map(f64::to_bits)));
                    }
                    all.extend(poses.energy.0.map(f64::to_bits));
                    all.extend(poses.tendon_force.0.map(f64::to_bits));
                    all
                };
                assert_eq!(bits(&baseline), bits(&wide), "{model:?}, rows from {first}");
            }
        }
    }

    #[test]
    fn a_failing_row_in_the_lanes_reports_its_own_index() {
        let arm = hardware_arm(2);
        let (mut k, t) = mixed_inputs(&arm, 12, 5);
        k[9 * arm.n_stiffness() + 2] = -1.0;
        k[10 * arm.n_stiffness()] = f64::NAN;
        let inputs = [Input::full(&k, arm.n_stiffness()), Input::full(&t, 1)];
        let forward = kernel(&arm, Model::paper(), Forward);
        let lanes = run_batch(&forward, 12, &inputs).unwrap_err();
        let general = run_batch(&OneByOne(&forward), 12, &inputs).unwrap_err();
        assert_eq!(lanes.to_string(), general.to_string());
        assert_eq!(lanes.batch_index(), Some(9), "{lanes}");
    }

    #[test]
    fn forward_kernel_writes_every_output() {
        let arm = ArmGeometry::new(6, &[31.0], &[25.0], &[63.0]).unwrap();
        let k = [
            1.93, 0.83, 0.62, 0.50, 0.60, 0.60, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0,
        ];
        let tendon = [11.0, 31.0];
        let out = run_batch(
            &kernel(&arm, Model::paper(), Forward),
            2,
            &[Input::full(&k, 6), Input::full(&tendon, 1)],
        )
        .unwrap();
        // First configuration: at the collision limit and bent to -x; second straight.
        assert_eq!(out[Forward::AT_LIMIT], vec![1.0, 0.0]);
        assert!(out[Forward::POSITION][0] < 0.0);
        assert_eq!(&out[Forward::POSITION][3..], &[0.0, 0.0, 31.0]);
        assert_eq!(out[Forward::SEGMENT_LENGTHS], vec![11.0, 31.0]);
        // Spring lengths of the straight segment all equal the rest length.
        assert!(out[Forward::SPRING_LENGTHS][6..].iter().all(|&l| l == 31.0));
    }

    #[test]
    fn frames_end_at_the_position_and_matrices_satisfy_eq14() {
        let arm = ArmGeometry::new(4, &[20.0, 25.0], &[5.0, 6.0], &[9.0, 9.0]).unwrap();
        let k = [1.0, 2.0, 3.0, 4.0, 4.0, 1.0, 1.0, 2.0];
        let options = Model::new(LengthModel::Paper, Collisions::None).unwrap();
        let inputs = [Input::full(&k, 8), Input::full(&[40.0], 1)];
        let frames = run_batch(&kernel(&arm, options, Frames), 1, &inputs).unwrap();
        let forward = run_batch(&kernel(&arm, options, Forward), 1, &inputs).unwrap();
        let last = &frames[Frames::FRAMES][32..48];
        assert_eq!([last[3], last[7], last[11]], forward[Forward::POSITION][..]);
        let matrices = run_batch(&kernel(&arm, options, Equilibrium), 1, &inputs).unwrap();
        let mut pose = ArmPose::new(&arm);
        crate::kinematics::forward(&Configuration::new(&arm, &k, 40.0, options), &mut pose)
            .unwrap();
        for i in 0..2 {
            let a = &matrices[Equilibrium::A][4 * i..4 * i + 4];
            let b = &matrices[Equilibrium::B][2 * i..2 * i + 2];
            let xi = pose.segments[i].xi();
            assert!((a[0] * xi.x + a[1] * xi.y + b[0]).abs() < 1e-12);
            assert!((a[2] * xi.x + a[3] * xi.y + b[1]).abs() < 1e-12);
        }
    }
}
