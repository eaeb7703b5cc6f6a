//! Per-configuration kernels of the vectorised API: each takes the inputs
//! `(stiffness [n_segments * n_springs], tendon_length [1])` and writes flat outputs whose
//! trailing shapes the binding layer documents.

use crate::arm::{ArmPose, ForwardOptions};
use crate::batch::{InputRow, Kernel, OutputRow};
use crate::error::{Error, Result};
use crate::geometry::ArmGeometry;
use crate::geometry::{check_stiffness, SegmentGeometry};
use crate::gradients::{bending_derivatives, control_matrix, JacobianOut, JacobianScratch};
use crate::segment::{equilibrium_matrices, SegmentPose};
use nalgebra::Vector2;

/// Input slots shared by every kernel here.
const STIFFNESS: usize = 0;
const TENDON: usize = 1;

/// `forward`: the pose and everything a `Pose` reports.
pub struct ForwardKernel<'a> {
    pub arm: &'a ArmGeometry,
    pub options: ForwardOptions,
}

impl ForwardKernel<'_> {
    /// Output slots, in the order of [`Kernel::output_sizes`].
    pub const POSITION: usize = 0;
    pub const QUATERNION: usize = 1;
    pub const SEGMENT_TIPS: usize = 2;
    pub const SEGMENT_LENGTHS: usize = 3;
    pub const TENDON_FORCE: usize = 4;
    pub const ENERGY: usize = 5;
    pub const AT_LIMIT: usize = 6;
    pub const SPRING_LENGTHS: usize = 7;
    pub const SPRING_FORCES: usize = 8;
}

impl Kernel for ForwardKernel<'_> {
    type Scratch = ArmPose;

    fn scratch(&self) -> ArmPose {
        self.arm.new_pose()
    }

    fn output_sizes(&self) -> Vec<usize> {
        let n = self.arm.n_segments();
        vec![
            3,
            4,
            3 * n,
            n,
            1,
            1,
            n,
            self.arm.n_stiffness(),
            self.arm.n_stiffness(),
        ]
    }

    fn run(
        &self,
        pose: &mut ArmPose,
        inputs: &InputRow<'_>,
        out: &mut OutputRow<'_, '_>,
    ) -> Result<()> {
        self.arm.forward(
            inputs.get(STIFFNESS),
            inputs.scalar(TENDON),
            self.options,
            pose,
        )?;
        let tip = pose.tip();
        out.get(Self::POSITION)
            .copy_from_slice(tip.origin.as_slice());
        let q = tip.orientation;
        out.get(Self::QUATERNION)
            .copy_from_slice(&[q.w, q.i, q.j, q.k]);
        for (slot, frame) in out
            .get(Self::SEGMENT_TIPS)
            .chunks_exact_mut(3)
            .zip(&pose.frames[1..])
        {
            slot.copy_from_slice(frame.origin.as_slice());
        }
        for (slot, segment) in out
            .get(Self::SEGMENT_LENGTHS)
            .iter_mut()
            .zip(&pose.segments)
        {
            *slot = segment.length;
        }
        out.get(Self::TENDON_FORCE)[0] = pose.tendon_force;
        out.get(Self::ENERGY)[0] = pose.energy;
        for (slot, segment) in out.get(Self::AT_LIMIT).iter_mut().zip(&pose.segments) {
            *slot = if segment.at_limit { 1.0 } else { 0.0 };
        }
        let n_springs = self.arm.n_springs();
        let stiffness = inputs.get(STIFFNESS);
        let [lengths, forces] = out.get_disjoint([Self::SPRING_LENGTHS, Self::SPRING_FORCES]);
        for (i, (segment, geometry)) in pose.segments.iter().zip(self.arm.segments()).enumerate() {
            let ring = i * n_springs..(i + 1) * n_springs;
            for (((length, force), &k), &direction) in lengths[ring.clone()]
                .iter_mut()
                .zip(&mut forces[ring.clone()])
                .zip(&stiffness[ring])
                .zip(self.arm.directions(i))
            {
                *length = segment.spring_length(geometry, direction);
                // Compression positive: k (l0 - |l_v|), N.
                *force = k * (geometry.rest_length - *length);
            }
        }
        Ok(())
    }
}

/// `frames`: the `n_segments + 1` plate transforms as row-major 4x4 matrices, base first.
pub struct FramesKernel<'a> {
    pub arm: &'a ArmGeometry,
    pub options: ForwardOptions,
}

impl Kernel for FramesKernel<'_> {
    type Scratch = ArmPose;

    fn scratch(&self) -> ArmPose {
        self.arm.new_pose()
    }

    fn output_sizes(&self) -> Vec<usize> {
        vec![16 * (self.arm.n_segments() + 1)]
    }

    fn run(
        &self,
        pose: &mut ArmPose,
        inputs: &InputRow<'_>,
        out: &mut OutputRow<'_, '_>,
    ) -> Result<()> {
        self.arm.forward(
            inputs.get(STIFFNESS),
            inputs.scalar(TENDON),
            self.options,
            pose,
        )?;
        for (slot, frame) in out.get(0).chunks_exact_mut(16).zip(&pose.frames) {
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
pub struct EquilibriumKernel<'a> {
    pub arm: &'a ArmGeometry,
    pub options: ForwardOptions,
}

impl Kernel for EquilibriumKernel<'_> {
    type Scratch = ArmPose;

    fn scratch(&self) -> ArmPose {
        self.arm.new_pose()
    }

    fn output_sizes(&self) -> Vec<usize> {
        let n = self.arm.n_segments();
        vec![4 * n, 2 * n]
    }

    fn run(
        &self,
        pose: &mut ArmPose,
        inputs: &InputRow<'_>,
        out: &mut OutputRow<'_, '_>,
    ) -> Result<()> {
        self.arm.segment_lengths(
            inputs.get(STIFFNESS),
            inputs.scalar(TENDON),
            self.options,
            pose,
        )?;
        let n = self.arm.n_segments();
        for i in 0..n {
            let (a, b) =
                equilibrium_matrices(&pose.sums[i], &self.arm.segments()[i], pose.lengths()[i]);
            out.get(0)[4 * i..4 * i + 4].copy_from_slice(&[
                a[(0, 0)],
                a[(0, 1)],
                a[(1, 0)],
                a[(1, 1)],
            ]);
            out.get(1)[2 * i..2 * i + 2].copy_from_slice(&[b.x, b.y]);
        }
        Ok(())
    }
}

/// `control_matrix`: the paper's `M` (Eq. 19) of every segment at its pose, `(n, 2, m)`.
pub struct ControlMatrixKernel<'a> {
    pub arm: &'a ArmGeometry,
    pub options: ForwardOptions,
}

impl Kernel for ControlMatrixKernel<'_> {
    type Scratch = ArmPose;

    fn scratch(&self) -> ArmPose {
        self.arm.new_pose()
    }

    fn output_sizes(&self) -> Vec<usize> {
        vec![2 * self.arm.n_stiffness()]
    }

    fn run(
        &self,
        pose: &mut ArmPose,
        inputs: &InputRow<'_>,
        out: &mut OutputRow<'_, '_>,
    ) -> Result<()> {
        self.arm.forward(
            inputs.get(STIFFNESS),
            inputs.scalar(TENDON),
            self.options,
            pose,
        )?;
        let block = 2 * self.arm.n_springs();
        for (i, ((slot, geometry), segment)) in out
            .get(0)
            .chunks_exact_mut(block)
            .zip(self.arm.segments())
            .zip(&pose.segments)
            .enumerate()
        {
            control_matrix(geometry, self.arm.directions(i), segment, slot);
        }
        Ok(())
    }
}

/// `tip_sensitivity`: `dxi_i/dk_{i,v}` of every segment at its fixed length (Eq. 26 where the
/// collision limit is inactive, the slide along the boundary where it is), `(n, 2, m)`.
pub struct TipSensitivityKernel<'a> {
    pub arm: &'a ArmGeometry,
    pub options: ForwardOptions,
}

impl Kernel for TipSensitivityKernel<'_> {
    type Scratch = (ArmPose, Vec<nalgebra::Vector2<f64>>);

    fn scratch(&self) -> Self::Scratch {
        (
            self.arm.new_pose(),
            vec![nalgebra::Vector2::zeros(); self.arm.n_springs()],
        )
    }

    fn output_sizes(&self) -> Vec<usize> {
        vec![2 * self.arm.n_stiffness()]
    }

    fn run(
        &self,
        scratch: &mut Self::Scratch,
        inputs: &InputRow<'_>,
        out: &mut OutputRow<'_, '_>,
    ) -> Result<()> {
        let (pose, by_stiffness) = scratch;
        self.arm.forward(
            inputs.get(STIFFNESS),
            inputs.scalar(TENDON),
            self.options,
            pose,
        )?;
        let m = self.arm.n_springs();
        for (i, slot) in out.get(0).chunks_exact_mut(2 * m).enumerate() {
            let segment = &pose.segments[i];
            bending_derivatives(
                &pose.sums[i],
                &self.arm.segments()[i],
                self.arm.directions(i),
                segment,
                self.options.workspace,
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

/// `jacobian`: the pose and its derivatives with respect to every stiffness and the tendon.
pub struct JacobianKernel<'a> {
    pub arm: &'a ArmGeometry,
    pub options: ForwardOptions,
}

impl JacobianKernel<'_> {
    pub const POSITION: usize = 0;
    pub const QUATERNION: usize = 1;
    pub const POSITION_BY_STIFFNESS: usize = 2;
    pub const POSITION_BY_TENDON: usize = 3;
    pub const QUATERNION_BY_STIFFNESS: usize = 4;
    pub const QUATERNION_BY_TENDON: usize = 5;
    pub const TENDON_FORCE: usize = 6;
    pub const FORCE_BY_STIFFNESS: usize = 7;
    pub const FORCE_BY_TENDON: usize = 8;
}

impl Kernel for JacobianKernel<'_> {
    type Scratch = (ArmPose, JacobianScratch);

    fn scratch(&self) -> Self::Scratch {
        (self.arm.new_pose(), self.arm.new_jacobian_scratch())
    }

    fn output_sizes(&self) -> Vec<usize> {
        let columns = self.arm.n_stiffness();
        vec![3, 4, 3 * columns, 3, 4 * columns, 4, 1, columns, 1]
    }

    fn run(
        &self,
        scratch: &mut Self::Scratch,
        inputs: &InputRow<'_>,
        out: &mut OutputRow<'_, '_>,
    ) -> Result<()> {
        let (pose, jacobian) = scratch;
        let [position_by_stiffness, position_by_tendon, quaternion_by_stiffness, quaternion_by_tendon, force_by_stiffness, force_by_tendon] =
            out.get_disjoint([
                Self::POSITION_BY_STIFFNESS,
                Self::POSITION_BY_TENDON,
                Self::QUATERNION_BY_STIFFNESS,
                Self::QUATERNION_BY_TENDON,
                Self::FORCE_BY_STIFFNESS,
                Self::FORCE_BY_TENDON,
            ]);
        self.arm.jacobian(
            inputs.get(STIFFNESS),
            inputs.scalar(TENDON),
            self.options,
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
        let tip = pose.tip();
        out.get(Self::POSITION)
            .copy_from_slice(tip.origin.as_slice());
        let q = tip.orientation;
        out.get(Self::QUATERNION)
            .copy_from_slice(&[q.w, q.i, q.j, q.k]);
        out.get(Self::TENDON_FORCE)[0] = pose.tendon_force;
        Ok(())
    }
}

/// `energy_landscape`: Eq. 13 of one segment at tip `(x, y)` (mm) and length `d` (mm), with
/// inputs `(ring [n_springs], d, x, y)`. NaN where no pose exists (`x^2 + y^2 > d^2`).
pub struct LandscapeKernel<'a> {
    pub geometry: SegmentGeometry,
    pub directions: &'a [[f64; 2]],
}

impl Kernel for LandscapeKernel<'_> {
    type Scratch = ();

    fn scratch(&self) {}

    fn output_sizes(&self) -> Vec<usize> {
        vec![1]
    }

    fn run(&self, _: &mut (), inputs: &InputRow<'_>, out: &mut OutputRow<'_, '_>) -> Result<()> {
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
        out.get(0)[0] = if x * x + y * y <= d * d {
            let pose = SegmentPose {
                length: d,
                s: Vector2::new(x, y) / d,
                at_limit: false,
            };
            pose.energy(&self.geometry, ring, self.directions)
        } else {
            f64::NAN
        };
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::batch::{run_batch, Input};

    #[test]
    fn forward_kernel_writes_every_output() {
        let arm = ArmGeometry::new(6, &[31.0], &[25.0], &[63.0]).unwrap();
        let k = [
            1.93, 0.83, 0.62, 0.50, 0.60, 0.60, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0,
        ];
        let tendon = [11.0, 31.0];
        let kernel = ForwardKernel {
            arm: &arm,
            options: ForwardOptions::default(),
        };
        let out = run_batch(
            &kernel,
            2,
            &[
                Input { data: &k, size: 6 },
                Input {
                    data: &tendon,
                    size: 1,
                },
            ],
        )
        .unwrap();
        // First configuration: at the collision limit and bent to -x; second straight.
        assert_eq!(out[ForwardKernel::AT_LIMIT], vec![1.0, 0.0]);
        assert!(out[ForwardKernel::POSITION][0] < 0.0);
        assert_eq!(&out[ForwardKernel::POSITION][3..], &[0.0, 0.0, 31.0]);
        assert_eq!(out[ForwardKernel::SEGMENT_LENGTHS], vec![11.0, 31.0]);
        // Spring lengths of the straight segment all equal the rest length.
        assert!(out[ForwardKernel::SPRING_LENGTHS][6..]
            .iter()
            .all(|&l| l == 31.0));
    }

    #[test]
    fn frames_end_at_the_position_and_matrices_satisfy_eq14() {
        let arm = ArmGeometry::new(4, &[20.0, 25.0], &[5.0, 6.0], &[9.0, 9.0]).unwrap();
        let k = [1.0, 2.0, 3.0, 4.0, 4.0, 1.0, 1.0, 2.0];
        let options = ForwardOptions {
            workspace: crate::segment::Workspace::None,
            ..Default::default()
        };
        let inputs = [
            Input { data: &k, size: 8 },
            Input {
                data: &[40.0],
                size: 1,
            },
        ];
        let frames = run_batch(&FramesKernel { arm: &arm, options }, 1, &inputs).unwrap();
        let forward = run_batch(&ForwardKernel { arm: &arm, options }, 1, &inputs).unwrap();
        let last = &frames[0][32..48];
        assert_eq!(
            [last[3], last[7], last[11]],
            forward[ForwardKernel::POSITION][..]
        );
        let matrices = run_batch(&EquilibriumKernel { arm: &arm, options }, 1, &inputs).unwrap();
        let mut pose = arm.new_pose();
        arm.forward(&k, 40.0, options, &mut pose).unwrap();
        for i in 0..2 {
            let a = &matrices[0][4 * i..4 * i + 4];
            let b = &matrices[1][2 * i..2 * i + 2];
            let xi = pose.segments[i].xi();
            assert!((a[0] * xi.x + a[1] * xi.y + b[0]).abs() < 1e-12);
            assert!((a[2] * xi.x + a[3] * xi.y + b[1]).abs() < 1e-12);
        }
    }
}
