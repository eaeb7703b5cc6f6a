//! The per-configuration kernels of the vectorised API. Every quantity of an arm's pose is a
//! [`Quantity`] that declares its named outputs once ([`declare_outputs!`]); the one generic
//! [`ArmKernel`] runs any of them over `(stiffness [n_segments * n_springs], tendon_length)`
//! inputs, and the binding layer returns the outputs by those names.

use nalgebra::{Vector2, Vector3};

use crate::arm::{forward, forward_loaded, quaternion_parts, segment_lengths, ArmPose};

use crate::batch::{run_rows, ChunkInputs, ChunkOutputs, InputRow, Kernel, Output, OutputRow};
use crate::closed_form_lanes::{forward_lanes, ClosedForm, LanePoses};
use crate::error::{Error, Result};
use crate::geometry::{ArmGeometry, SegmentGeometry};
use crate::gradients::{
    bending_derivatives, control_matrix, control_matrix_derivative, JacobianOut, JacobianScratch,
    PositionJacobian,
};
use crate::hessian::{position_hessian, HessianOut, HessianScratch};
use crate::inverse::{reach_along, SpringBounds};
use crate::lanes::{with_vector_units, F64x4, Mask4, LANES};
use crate::law::SpringLaw;
use crate::loaded::{LoadedEquilibrium, LoadedProblem, Loads, TendonHold};
use crate::model::{Model, Quantity as ModelQuantity};
use crate::segment::{equilibrium_matrices, SegmentPose};
use crate::stability::segment_stability;
use crate::validate::check_stiffness;

/// Declares a quantity's outputs once, in slot order: a slot constant for each, and
/// `declared(arm)` with each output's name, kind (`real` or `flag`) and trailing shape, which
/// may depend on the arm.
macro_rules! declare_outputs {
    ($quantity:ty, |$arm:ident| { $($slot:ident: $kind:ident $name:literal [$($dim:expr),*]),+ $(,)? }) => {
        impl $quantity {
            declare_outputs!(@slots 0usize; $($slot),+);
        }

        impl Declared for $quantity {
            fn declared($arm: &ArmGeometry) -> Vec<Output> {
                vec![$(Output::$kind($name, &[$($dim),*])),+]
            }
        }
    };
    (@slots $index:expr; $first:ident $(, $rest:ident)*) => {
        pub(crate) const $first: usize = $index;
        declare_outputs!(@slots $index + 1usize; $($rest),*);
    };
    (@slots $index:expr;) => {};
}

/// A quantity's outputs, in slot order ([`declare_outputs!`] implements it).
pub(crate) trait Declared {
    fn declared(arm: &ArmGeometry) -> Vec<Output>;
}

/// The exact and loaded solvers work in dense matrices over every segment's coordinates,
/// which nalgebra allocates as it goes (an abort when the memory is not there): before the
/// first configuration, the most they take together is asked for once and given back, so
/// that an arm too long for this machine is a [`Error::OutOfMemory`] instead. Measured peaks
/// are about `14 z^2` values for a loaded Jacobian (200 segments: 41 MB) and `14 z^2 + 2 z
/// theta` for the exact Hessian (300 segments: 117 MB beside its output), `z = 3 n`
/// coordinates, `theta = n m + 1` parameters; 1.5 times that is asked. Arms under 8 MB of it
/// ask nothing.
fn reserve_dense_working_memory(arm: &ArmGeometry) -> Result<()> {
    let coordinates = 3 * arm.n_segments();
    let parameters = arm.n_stiffness() + 1;
    let values = coordinates
        .saturating_mul(coordinates)
        .saturating_mul(21)
        .saturating_add(coordinates.saturating_mul(parameters).saturating_mul(3));
    if values < (1 << 20) {
        return Ok(());
    }
    let mut probe: Vec<f64> = Vec::new();
    probe
        .try_reserve_exact(values)
        .map_err(|_| Error::OutOfMemory {
            bytes: values.saturating_mul(std::mem::size_of::<f64>()),
        })
}

/// Working memory sized for an arm.
pub(crate) trait ForArm {
    fn for_arm(arm: &ArmGeometry) -> Result<Self>
    where
        Self: Sized;
}

impl ForArm for ArmPose {
    fn for_arm(arm: &ArmGeometry) -> Result<Self> {
        Ok(ArmPose::new(arm))
    }
}

impl ForArm for (ArmPose, Vec<Vector2<f64>>) {
    fn for_arm(arm: &ArmGeometry) -> Result<Self> {
        Ok((ArmPose::new(arm), vec![Vector2::zeros(); arm.n_springs()]))
    }
}

impl ForArm for (ArmPose, PositionJacobian) {
    fn for_arm(arm: &ArmGeometry) -> Result<Self> {
        Ok((ArmPose::new(arm), PositionJacobian::new(arm)))
    }
}

impl ForArm for (ArmPose, HessianScratch) {
    fn for_arm(arm: &ArmGeometry) -> Result<Self> {
        Ok((ArmPose::new(arm), HessianScratch::new(arm)?))
    }
}

impl ForArm for (ArmPose, JacobianScratch) {
    fn for_arm(arm: &ArmGeometry) -> Result<Self> {
        Ok((ArmPose::new(arm), JacobianScratch::new(arm)))
    }
}

/// One configuration of a call: the arm, the model options, and its inputs.
pub(crate) struct At<'a> {
    pub arm: &'a ArmGeometry,
    pub options: Model,
    /// `n_segments * n_springs` values, N/mm.
    pub stiffness: &'a [f64],
    /// mm.
    pub tendon_length: f64,
    /// The tip force and gravity of a loaded call.
    pub loads: Option<Loads>,
}

impl At<'_> {
    /// The equilibrium of this configuration, into `pose`.
    fn forward(&self, pose: &mut ArmPose) -> Result<()> {
        match self.loads {
            Some(loads) => self.loaded(loads, pose).map(|_| ()),
            None => forward(
                self.arm,
                self.stiffness,
                self.tendon_length,
                self.options,
                pose,
            ),
        }
    }

    /// The equilibrium under `loads`, into `pose`, with what its derivatives need.
    fn loaded(&self, loads: Loads, pose: &mut ArmPose) -> Result<LoadedEquilibrium> {
        forward_loaded(
            self.arm,
            self.stiffness,
            self.tendon_length,
            self.options,
            loads,
            pose,
        )
    }

    /// The loaded-model equilibrium of this configuration (no load if the call has none).
    fn equilibrium(&self, pose: &mut ArmPose) -> Result<LoadedEquilibrium> {
        self.loaded(self.loads.unwrap_or_else(Loads::none), pose)
    }
}

/// The outputs of one configuration.
type Row<'a, 'b> = OutputRow<'a, 'b>;

/// One quantity of an arm's equilibrium, computed per configuration.
pub(crate) trait Quantity: Declared + Sync {
    type Scratch: ForArm;
    fn compute(
        &self,
        at: &At<'_>,
        scratch: &mut Self::Scratch,
        out: &mut Row<'_, '_>,
    ) -> Result<()>;

    /// The rows of one chunk ([`Kernel::run_chunk`]): one [`Quantity::compute`] each unless
    /// the quantity computes several at once.
    fn compute_chunk(
        kernel: &ArmKernel<'_, Self>,
        scratch: &mut Self::Scratch,
        inputs: &ChunkInputs<'_>,
        outputs: &mut ChunkOutputs<'_, '_>,
    ) -> Result<()>
    where
        Self: Sized,
    {
        run_rows(kernel, scratch, inputs, outputs, 0..inputs.rows)
    }
}

/// The inputs of an [`ArmKernel`], in order.
const STIFFNESS: usize = 0;
const TENDON_LENGTH: usize = 1;
const TIP_FORCE: usize = 2;
const GRAVITY: usize = 3;

/// Any [`Quantity`] over `(stiffness, tendon_length)` inputs, and in a loaded call also
/// `(tip_force, gravity)` (N and m/s^2, `(3,)` each, base frame).
pub(crate) struct ArmKernel<'a, Q> {
    pub arm: &'a ArmGeometry,
    pub options: Model,
    pub quantity: Q,
    pub loaded: bool,
}

impl<Q: Quantity> Kernel for ArmKernel<'_, Q> {
    type Scratch = Q::Scratch;

    fn scratch(&self) -> Result<Q::Scratch> {
        if self.loaded || self.options.lengths() == crate::model::LengthModel::Exact {
            reserve_dense_working_memory(self.arm)?;
        }
        Q::Scratch::for_arm(self.arm)
    }

    fn outputs(&self) -> Vec<Output> {
        Q::declared(self.arm)
    }

    fn run(
        &self,
        scratch: &mut Q::Scratch,
        inputs: &InputRow<'_>,
        out: &mut OutputRow<'_, '_>,
    ) -> Result<()> {
        let at = At {
            arm: self.arm,
            options: self.options,
            stiffness: inputs.get(STIFFNESS),
            tendon_length: inputs.scalar(TENDON_LENGTH),
            loads: self.loaded.then(|| Loads {
                tip_force: Vector3::from_column_slice(inputs.get(TIP_FORCE)),
                gravity: Vector3::from_column_slice(inputs.get(GRAVITY)),
            }),
        };
        self.quantity.compute(&at, scratch, out)
    }

    fn run_chunk(
        &self,
        scratch: &mut Q::Scratch,
        inputs: &ChunkInputs<'_>,
        outputs: &mut ChunkOutputs<'_, '_>,
    ) -> Result<()> {
        Q::compute_chunk(self, scratch, inputs, outputs)
    }
}

/// Copy the end-effector position and quaternion `[w, x, y, z]` of `pose`.
fn write_tip(pose: &ArmPose, position: &mut [f64], quaternion: &mut [f64]) {
    let tip = pose.tip();
    position.copy_from_slice(tip.origin.as_slice());
    quaternion.copy_from_slice(&quaternion_parts(&tip.orientation));
}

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
        inputs: &ChunkInputs<'_>,
        outputs: &mut ChunkOutputs<'_, '_>,
    ) -> Result<()> {
        let arm = kernel.arm;
        let model = match ClosedForm::of(arm, kernel.options) {
            Some(model) if !kernel.loaded => model,
            _ => return run_rows(kernel, pose, inputs, outputs, 0..inputs.rows),
        };
        let blocks = inputs.rows / LANES;
        if blocks == 0 {
            return run_rows(kernel, pose, inputs, outputs, 0..inputs.rows);
        }
        // The lanes never fail: the rows they leave are computed afterwards, in order, so the
        // lowest failing row still reports first.
        let mut left = Vec::new();
        with_vector_units(
            #[inline(always)]
            || {
                let mut fields = Forward::fields(outputs);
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
        for row in left.into_iter().chain(blocks * LANES..inputs.rows) {
            run_rows(kernel, pose, inputs, outputs, row..row + 1)?;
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
    fn fields<'c>(outputs: &'c mut ChunkOutputs<'_, '_>) -> ForwardFields<'c> {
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
            let values = &lanes.spring_lengths[i][springs];
            put_at(
                (&mut fields.spring_lengths, size, offset),
                values,
                first,
                general,
            );
            let values = &lanes.spring_forces[i][springs];
            put_at(
                (&mut fields.spring_forces, size, offset),
                values,
                first,
                general,
            );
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

/// `tip_compliance`: `C = dP/dF` (mm/N), the end effector's displacement per small extra tip
/// force at the (loaded) equilibrium (`LoadedEquilibrium::tip_compliance`).
pub(crate) struct TipCompliance {
    pub hold: TendonHold,
}

declare_outputs!(TipCompliance, |_arm| {
    COMPLIANCE: real "tip_compliance" [3, 3],
});

impl Quantity for TipCompliance {
    type Scratch = ArmPose;

    fn compute(&self, at: &At<'_>, pose: &mut ArmPose, out: &mut Row<'_, '_>) -> Result<()> {
        let equilibrium = at.equilibrium(pose)?;
        // Symmetric: row- and column-major agree.
        out.get(Self::COMPLIANCE)
            .copy_from_slice(equilibrium.tip_compliance(self.hold)?.as_slice());
        Ok(())
    }
}

/// `tip_stiffness`: `K_tip = C^-1` (N/mm), the stiffness the end effector presents there; an
/// error where the tip is rigid along some direction (`C` singular).
pub(crate) struct TipStiffness {
    pub hold: TendonHold,
}

declare_outputs!(TipStiffness, |_arm| {
    STIFFNESS: real "tip_stiffness" [3, 3],
});

impl Quantity for TipStiffness {
    type Scratch = ArmPose;

    fn compute(&self, at: &At<'_>, pose: &mut ArmPose, out: &mut Row<'_, '_>) -> Result<()> {
        let equilibrium = at.equilibrium(pose)?;
        out.get(Self::STIFFNESS)
            .copy_from_slice(equilibrium.tip_stiffness(self.hold)?.as_slice());
        Ok(())
    }
}

/// `tip_stiffness_jacobian`: `dK_tip/dk` (N/mm per N/mm), `[r, c, i, v]` the derivative of
/// `K_tip[r, c]` in spring `v` of segment `i`, the tendon's length held
/// (`LoadedProblem::tip_stiffness_jacobian`; no loads), with `K_tip` itself and the tip's
/// position and `dP/dk` (what a search over the springs at a fixed tip needs, from the same
/// equilibrium).
pub(crate) struct TipStiffnessJacobian {
    pub hold: TendonHold,
}

declare_outputs!(TipStiffnessJacobian, |arm| {
    DERIVATIVE: real "tip_stiffness_jacobian" [3, 3, arm.n_segments(), arm.n_springs()],
    STIFFNESS: real "tip_stiffness" [3, 3],
    POSITION: real "position" [3],
    BY_STIFFNESS: real "position_by_stiffness" [3, arm.n_stiffness()],
});

impl Quantity for TipStiffnessJacobian {
    type Scratch = ArmPose;

    fn compute(&self, at: &At<'_>, pose: &mut ArmPose, out: &mut Row<'_, '_>) -> Result<()> {
        let equilibrium = at.equilibrium(pose)?;
        let workspace = at.options.collisions();
        let problem = LoadedProblem::new(
            at.arm,
            at.stiffness,
            at.tendon_length,
            Loads::none(),
            workspace,
        );
        let wants_motion = out.wants(Self::BY_STIFFNESS);
        let [derivative, stiffness, position, by_stiffness] = out.get_disjoint([
            Self::DERIVATIVE,
            Self::STIFFNESS,
            Self::POSITION,
            Self::BY_STIFFNESS,
        ]);
        let tip = problem.tip_stiffness_jacobian(
            &equilibrium,
            self.hold,
            derivative,
            wants_motion.then_some(by_stiffness),
        )?;
        stiffness.copy_from_slice(tip.as_slice());
        let origin = pose.tip().origin;
        position.copy_from_slice(&[origin.x, origin.y, origin.z]);
        Ok(())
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

/// `equilibrium_matrices`: the paper's `A` (2x2, row-major) and `B` (2) of every segment at its
/// length under the tendon (Eq. 15-16).
pub(crate) struct Equilibrium;

declare_outputs!(Equilibrium, |arm| {
    A: real "A" [arm.n_segments(), 2, 2],
    B: real "B" [arm.n_segments(), 2],
});

impl Quantity for Equilibrium {
    type Scratch = ArmPose;

    fn compute(&self, at: &At<'_>, pose: &mut ArmPose, out: &mut Row<'_, '_>) -> Result<()> {
        let arm = at.arm;
        at.options
            .supports(ModelQuantity::EquilibriumMatrices, arm.is_linear(), false)?;
        segment_lengths(arm, at.stiffness, at.tendon_length, at.options, pose)?;
        let [a_out, b_out] = out.get_disjoint([Self::A, Self::B]);
        for i in 0..arm.n_segments() {
            let (a, b) = equilibrium_matrices(&pose.sums[i], &arm.segments()[i], pose.lengths()[i]);
            a_out[4 * i..4 * i + 4].copy_from_slice(&[a[(0, 0)], a[(0, 1)], a[(1, 0)], a[(1, 1)]]);
            b_out[2 * i..2 * i + 2].copy_from_slice(&[b.x, b.y]);
        }
        Ok(())
    }
}

/// `control_matrix`: the paper's `M` (Eq. 19) of every segment at its pose, `(n, 2, m)`.
pub(crate) struct ControlMatrix;

declare_outputs!(ControlMatrix, |arm| {
    M: real "M" [arm.n_segments(), 2, arm.n_springs()],
});

impl Quantity for ControlMatrix {
    type Scratch = ArmPose;

    fn compute(&self, at: &At<'_>, pose: &mut ArmPose, out: &mut Row<'_, '_>) -> Result<()> {
        let arm = at.arm;
        at.options
            .supports(ModelQuantity::ControlMatrix, arm.is_linear(), false)?;
        at.forward(pose)?;
        let block = 2 * arm.n_springs();
        for (i, slot) in out.get(Self::M).chunks_exact_mut(block).enumerate() {
            control_matrix(
                &arm.segments()[i],
                arm.directions(i),
                &pose.segments[i],
                slot,
            );
        }
        Ok(())
    }
}

/// `control_matrix_derivative`: `dM_i/dk_{i,w}`, the total derivative of every segment's `M`
/// (Eq. 19) at equilibrium in its own ring, through its bending and its length,
/// `(n, 2, m, m)` ([`crate::gradients::control_matrix_derivative`]).
pub(crate) struct ControlMatrixDerivative;

declare_outputs!(ControlMatrixDerivative, |arm| {
    DERIVATIVE: real "dM_dK" [arm.n_segments(), 2, arm.n_springs(), arm.n_springs()],
});

impl Quantity for ControlMatrixDerivative {
    type Scratch = (ArmPose, PositionJacobian);

    fn compute(
        &self,
        at: &At<'_>,
        (pose, work): &mut Self::Scratch,
        out: &mut Row<'_, '_>,
    ) -> Result<()> {
        control_matrix_derivative(
            at.arm,
            at.stiffness,
            at.tendon_length,
            at.options,
            pose,
            work,
            out.get(Self::DERIVATIVE),
        )
    }
}

/// `hessian`: the end-effector position with its gradient and its Hessian in every stiffness
/// (segment-major, `N = n * m`) and the tendon length ([`crate::hessian::position_hessian`]).
pub(crate) struct Hessian;

declare_outputs!(Hessian, |arm| {
    POSITION: real "position" [3],
    BY_STIFFNESS: real "position_by_stiffness" [3, arm.n_stiffness()],
    BY_TENDON: real "position_by_tendon_length" [3],
    BY_STIFFNESS_STIFFNESS: real "position_by_stiffness_stiffness"
        [3, arm.n_stiffness(), arm.n_stiffness()],
    BY_STIFFNESS_TENDON: real "position_by_stiffness_tendon_length" [3, arm.n_stiffness()],
    BY_TENDON_TENDON: real "position_by_tendon_length_tendon_length" [3],
});

impl Quantity for Hessian {
    type Scratch = (ArmPose, HessianScratch);

    fn compute(
        &self,
        at: &At<'_>,
        (pose, scratch): &mut Self::Scratch,
        out: &mut Row<'_, '_>,
    ) -> Result<()> {
        let [position, by_stiffness, by_tendon, by_stiffness_stiffness, by_stiffness_tendon, by_tendon_tendon] =
            out.get_disjoint([
                Self::POSITION,
                Self::BY_STIFFNESS,
                Self::BY_TENDON,
                Self::BY_STIFFNESS_STIFFNESS,
                Self::BY_STIFFNESS_TENDON,
                Self::BY_TENDON_TENDON,
            ]);
        position_hessian(
            at.arm,
            at.stiffness,
            at.tendon_length,
            at.options,
            pose,
            scratch,
            HessianOut {
                by_stiffness,
                by_tendon,
                by_stiffness_stiffness,
                by_stiffness_tendon,
                by_tendon_tendon,
            },
        )?;
        let tip = pose.tip().origin;
        position.copy_from_slice(&[tip.x, tip.y, tip.z]);
        Ok(())
    }
}

/// `stability`: each segment's energy gradient and Hessian in the twist and shear its
/// constraints forbid (`crate::stability`), with the torsion and shear stiffness the structure
/// must add.
pub(crate) struct Stability;

declare_outputs!(Stability, |arm| {
    TORQUE: real "torque" [arm.n_segments()],
    SHEAR_FORCE: real "shear_force" [arm.n_segments(), 2],
    TORSIONAL: real "torsional_stiffness" [arm.n_segments()],
    SHEAR: real "shear_stiffness" [arm.n_segments(), 2, 2],
    TWIST_SHEAR: real "twist_shear" [arm.n_segments(), 2],
    TORSION_REQUIRED: real "torsion_required" [arm.n_segments()],
    SHEAR_REQUIRED: real "shear_required" [arm.n_segments()],
});

impl Quantity for Stability {
    type Scratch = ArmPose;

    fn compute(&self, at: &At<'_>, pose: &mut ArmPose, out: &mut Row<'_, '_>) -> Result<()> {
        let arm = at.arm;
        at.options
            .supports(ModelQuantity::Stability, arm.is_linear(), false)?;
        at.forward(pose)?;
        let m = arm.n_springs();
        let [torque, shear_force, torsional, shear, twist_shear, torsion_required, shear_required] =
            out.get_disjoint([
                Self::TORQUE,
                Self::SHEAR_FORCE,
                Self::TORSIONAL,
                Self::SHEAR,
                Self::TWIST_SHEAR,
                Self::TORSION_REQUIRED,
                Self::SHEAR_REQUIRED,
            ]);
        for i in 0..arm.n_segments() {
            let terms = segment_stability(
                &arm.segments()[i],
                arm.directions(i),
                &at.stiffness[i * m..(i + 1) * m],
                &pose.segments[i],
                i,
            )?;
            let (g, h) = (terms.gradient, terms.hessian);
            torque[i] = g[0];
            shear_force[2 * i..2 * i + 2].copy_from_slice(&[g[1], g[2]]);
            torsional[i] = h[(0, 0)];
            shear[4 * i..4 * i + 4].copy_from_slice(&[h[(1, 1)], h[(1, 2)], h[(2, 1)], h[(2, 2)]]);
            twist_shear[2 * i..2 * i + 2].copy_from_slice(&[h[(0, 1)], h[(0, 2)]]);
            torsion_required[i] = terms.torsion_required();
            shear_required[i] = terms.shear_required();
        }
        Ok(())
    }
}

/// `tip_sensitivity`: `dxi_i/dk_{i,v}` of every segment at its fixed length (Eq. 26 where the
/// collision limit is inactive, the slide along the boundary where it is), `(n, 2, m)`.
pub(crate) struct TipSensitivity;

declare_outputs!(TipSensitivity, |arm| {
    SENSITIVITY: real "tip_sensitivity" [arm.n_segments(), 2, arm.n_springs()],
});

impl Quantity for TipSensitivity {
    type Scratch = (ArmPose, Vec<Vector2<f64>>);

    fn compute(
        &self,
        at: &At<'_>,
        (pose, by_stiffness): &mut Self::Scratch,
        out: &mut Row<'_, '_>,
    ) -> Result<()> {
        let arm = at.arm;
        at.options
            .supports(ModelQuantity::TipSensitivity, arm.is_linear(), false)?;
        at.forward(pose)?;
        let m = arm.n_springs();
        for (i, slot) in out
            .get(Self::SENSITIVITY)
            .chunks_exact_mut(2 * m)
            .enumerate()
        {
            let segment = &pose.segments[i];
            if segment.length <= 0.0 {
                // Closed by the tendon: xi = d s is pinned at 0.
                slot.fill(0.0);
                continue;
            }
            bending_derivatives(
                &pose.sums[i],
                &arm.segments()[i],
                arm.directions(i),
                segment,
                at.options.collisions(),
                by_stiffness,
            );
            // xi = d s at fixed d.
            for (v, ds) in by_stiffness.iter().enumerate() {
                slot[v] = segment.length * ds.x;
                slot[m + v] = segment.length * ds.y;
            }
        }
        Ok(())
    }
}

/// `jacobian`: the pose and the derivatives of its tip and tendon force with respect to every
/// stiffness and the tendon.
pub(crate) struct Jacobian;

declare_outputs!(Jacobian, |arm| {
    POSITION: real "position" [3],
    QUATERNION: real "quaternion" [4],
    TENDON_FORCE: real "tendon_force" [],
    POSITION_BY_STIFFNESS: real "position_by_stiffness" [3, arm.n_segments(), arm.n_springs()],
    POSITION_BY_TENDON: real "position_by_tendon_length" [3],
    QUATERNION_BY_STIFFNESS: real "quaternion_by_stiffness" [4, arm.n_segments(), arm.n_springs()],
    QUATERNION_BY_TENDON: real "quaternion_by_tendon_length" [4],
    FORCE_BY_STIFFNESS: real "tendon_force_by_stiffness" [arm.n_segments(), arm.n_springs()],
    FORCE_BY_TENDON: real "tendon_force_by_tendon_length" [],
});

impl Quantity for Jacobian {
    type Scratch = (ArmPose, JacobianScratch);

    fn compute(
        &self,
        at: &At<'_>,
        (pose, jacobian): &mut Self::Scratch,
        out: &mut Row<'_, '_>,
    ) -> Result<()> {
        let arm = at.arm;
        let [position_by_stiffness, position_by_tendon, quaternion_by_stiffness, quaternion_by_tendon, force_by_stiffness, force_by_tendon] =
            out.get_disjoint([
                Self::POSITION_BY_STIFFNESS,
                Self::POSITION_BY_TENDON,
                Self::QUATERNION_BY_STIFFNESS,
                Self::QUATERNION_BY_TENDON,
                Self::FORCE_BY_STIFFNESS,
                Self::FORCE_BY_TENDON,
            ]);
        crate::gradients::jacobian(
            arm,
            at.stiffness,
            at.tendon_length,
            at.options,
            pose,
            jacobian,
            JacobianOut {
                position_by_stiffness,
                position_by_tendon,
                quaternion_by_stiffness,
                quaternion_by_tendon,
                force_by_stiffness,
                force_by_tendon,
            },
        )?;
        let [position, quaternion] = out.get_disjoint([Self::POSITION, Self::QUATERNION]);
        write_tip(pose, position, quaternion);
        out.get(Self::TENDON_FORCE)[0] = pose.tendon_force;
        Ok(())
    }
}

/// `jacobian` under loads or a nonlinear law: the same derivatives by implicit
/// differentiation of the loaded equilibrium (`LoadedProblem::derivatives`), and the tip's
/// compliance to an extra tip force (the tendon's length held).
pub(crate) struct LoadedJacobian;

declare_outputs!(LoadedJacobian, |arm| {
    POSITION: real "position" [3],
    QUATERNION: real "quaternion" [4],
    TENDON_FORCE: real "tendon_force" [],
    POSITION_BY_STIFFNESS: real "position_by_stiffness" [3, arm.n_segments(), arm.n_springs()],
    POSITION_BY_TENDON: real "position_by_tendon_length" [3],
    QUATERNION_BY_STIFFNESS: real "quaternion_by_stiffness" [4, arm.n_segments(), arm.n_springs()],
    QUATERNION_BY_TENDON: real "quaternion_by_tendon_length" [4],
    FORCE_BY_STIFFNESS: real "tendon_force_by_stiffness" [arm.n_segments(), arm.n_springs()],
    FORCE_BY_TENDON: real "tendon_force_by_tendon_length" [],
    POSITION_BY_TIP_FORCE: real "position_by_tip_force" [3, 3],
    QUATERNION_BY_TIP_FORCE: real "quaternion_by_tip_force" [4, 3],
    FORCE_BY_TIP_FORCE: real "tendon_force_by_tip_force" [3],
});

impl Quantity for LoadedJacobian {
    type Scratch = ArmPose;

    fn compute(&self, at: &At<'_>, pose: &mut ArmPose, out: &mut Row<'_, '_>) -> Result<()> {
        let loads = at.loads.unwrap_or_else(Loads::none);
        let equilibrium = at.loaded(loads, pose)?;
        let problem = LoadedProblem::new(
            at.arm,
            at.stiffness,
            at.tendon_length,
            loads,
            at.options.collisions(),
        );
        let derivatives = problem.derivatives(&equilibrium)?;
        out.get(Self::POSITION_BY_STIFFNESS)
            .copy_from_slice(&derivatives.position_by_stiffness);
        out.get(Self::POSITION_BY_TENDON)
            .copy_from_slice(derivatives.position_by_tendon.as_slice());
        out.get(Self::QUATERNION_BY_STIFFNESS)
            .copy_from_slice(&derivatives.quaternion_by_stiffness);
        out.get(Self::QUATERNION_BY_TENDON)
            .copy_from_slice(&derivatives.quaternion_by_tendon);
        out.get(Self::FORCE_BY_STIFFNESS)
            .copy_from_slice(&derivatives.force_by_stiffness);
        out.get(Self::FORCE_BY_TENDON)[0] = derivatives.force_by_tendon;
        out.get(Self::POSITION_BY_TIP_FORCE)
            .copy_from_slice(derivatives.position_by_tip_force.as_slice());
        out.get(Self::QUATERNION_BY_TIP_FORCE)
            .copy_from_slice(&derivatives.quaternion_by_tip_force);
        out.get(Self::FORCE_BY_TIP_FORCE)
            .copy_from_slice(&derivatives.force_by_tip_force);
        let [position, quaternion] = out.get_disjoint([Self::POSITION, Self::QUATERNION]);
        write_tip(pose, position, quaternion);
        out.get(Self::TENDON_FORCE)[0] = pose.tendon_force;
        Ok(())
    }
}

/// A kernel with one scalar output, `value` of each configuration's inputs.
pub(crate) struct Pointwise<F> {
    name: &'static str,
    value: F,
}

impl<F: Fn(&InputRow<'_>) -> Result<f64> + Sync> Kernel for Pointwise<F> {
    type Scratch = ();

    fn scratch(&self) -> Result<()> {
        Ok(())
    }

    fn outputs(&self) -> Vec<Output> {
        vec![Output::real(self.name, &[])]
    }

    fn run(&self, _: &mut (), inputs: &InputRow<'_>, out: &mut OutputRow<'_, '_>) -> Result<()> {
        out.get(0)[0] = (self.value)(inputs)?;
        Ok(())
    }
}

/// `energy_landscape`: Eq. 13 of one segment at tip `(x, y)` (mm) and length `d` (mm), with
/// inputs `(ring [n_springs], d, x, y)`. NaN where no pose exists (`x^2 + y^2 > d^2`).
pub(crate) fn landscape<'a>(
    geometry: SegmentGeometry,
    directions: &'a [[f64; 2]],
) -> Pointwise<impl Fn(&InputRow<'_>) -> Result<f64> + Sync + 'a> {
    let value = move |inputs: &InputRow<'_>| -> Result<f64> {
        let ring = inputs.get(0);
        let (d, x, y) = (inputs.scalar(1), inputs.scalar(2), inputs.scalar(3));
        for (index, &k) in ring.iter().enumerate() {
            check_stiffness("stiffness", format!("spring {}", index + 1), k)?;
        }
        if !(d.is_finite() && d > 0.0) {
            return Err(Error::invalid("length", "", d, "finite and > 0 mm"));
        }
        for (name, value) in [("x", x), ("y", y)] {
            if !value.is_finite() {
                return Err(Error::invalid(name, "", value, "finite (mm)"));
            }
        }
        Ok(if x * x + y * y <= d * d {
            let pose = SegmentPose {
                length: d,
                s: Vector2::new(x, y) / d,
                at_limit: false,
            };
            pose.energy(&geometry, ring, directions)
        } else {
            f64::NAN
        })
    };
    Pointwise {
        name: "energy",
        value,
    }
}

/// `reach_boundary`: [`reach_along`] for a batch of directions (input: angle, rad).
pub(crate) fn reach<'a>(
    geometry: SegmentGeometry,
    directions: &'a [[f64; 2]],
    bounds: SpringBounds<'a>,
    length: f64,
) -> Pointwise<impl Fn(&InputRow<'_>) -> Result<f64> + Sync + 'a> {
    Pointwise {
        name: "reach",
        value: move |inputs: &InputRow<'_>| {
            reach_along(&geometry, directions, bounds, length, inputs.scalar(0))
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::batch::{run_batch, Input};
    use crate::model::Collisions;
    use crate::model::LengthModel;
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
        fn run(
            &self,
            scratch: &mut K::Scratch,
            inputs: &InputRow<'_>,
            out: &mut OutputRow<'_, '_>,
        ) -> Result<()> {
            self.0.run(scratch, inputs, out)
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
        assert_eq!(first, crate::lanes::Mask4::splat(false));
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
        crate::arm::forward(&arm, &k, 40.0, options, &mut pose).unwrap();
        for i in 0..2 {
            let a = &matrices[Equilibrium::A][4 * i..4 * i + 4];
            let b = &matrices[Equilibrium::B][2 * i..2 * i + 2];
            let xi = pose.segments[i].xi();
            assert!((a[0] * xi.x + a[1] * xi.y + b[0]).abs() < 1e-12);
            assert!((a[2] * xi.x + a[3] * xi.y + b[1]).abs() < 1e-12);
        }
    }
}
