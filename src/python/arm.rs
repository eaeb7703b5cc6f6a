//! `ArmCore`: the validated geometry and the vectorised functions over it. The Python class
//! `stiffarm.Arm` wraps it and documents the public API.

use numpy::{PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyTuple;

use super::batch::{run_vectorised, ArrayArg, OutputSpec};
use super::errors::to_py_err;
use crate::arm::ForwardOptions;
use crate::batch::Kernel;
use crate::convex::QpOutcome;
use crate::error::Error;
use crate::geometry::ArmGeometry;
use crate::inverse::{ring_for_tip, solve_arm_stiffness, ReachKernel, TendonChoice};
use crate::kernels::{
    ControlMatrixKernel, EquilibriumKernel, ForwardKernel, FramesKernel, JacobianKernel,
    LandscapeKernel, TipSensitivityKernel,
};

#[pyclass(frozen, module = "stiffarm._core")]
pub struct ArmCore {
    pub(super) geometry: ArmGeometry,
}

fn parse_options(lengths: &str, workspace: &str) -> PyResult<ForwardOptions> {
    Ok(ForwardOptions {
        lengths: lengths.parse().map_err(|e| to_py_err(e, &[]))?,
        workspace: workspace.parse().map_err(|e| to_py_err(e, &[]))?,
    })
}

impl ArmCore {
    /// Run a `(stiffness, tendon_length)` kernel with one output of trailing shape `shape`.
    fn single_output<'py, K: Kernel + Send>(
        &self,
        py: Python<'py>,
        kernel: K,
        stiffness: PyReadonlyArrayDyn<'py, f64>,
        tendon_length: PyReadonlyArrayDyn<'py, f64>,
        shape: &[usize],
    ) -> PyResult<Bound<'py, PyAny>> {
        run_vectorised(
            py,
            kernel,
            &self.stiffness_tendon(stiffness, tendon_length),
            &[OutputSpec::real(shape)],
        )?
        .get_item(0)
    }

    /// The `(stiffness, tendon_length)` arguments. A one-segment arm also takes stiffness as
    /// `(..., n_springs)`: unless its second-to-last axis has length 1, that is how it is read.
    fn stiffness_tendon<'py>(
        &self,
        stiffness: PyReadonlyArrayDyn<'py, f64>,
        tendon_length: PyReadonlyArrayDyn<'py, f64>,
    ) -> [ArrayArg<'py>; 2] {
        let (n_segments, n_springs) = (self.geometry.n_segments(), self.geometry.n_springs());
        let shape = stiffness.shape();
        let ring_only = n_segments == 1 && (shape.len() < 2 || shape[shape.len() - 2] != 1);
        let core_shape = if ring_only {
            vec![n_springs]
        } else {
            vec![n_segments, n_springs]
        };
        [
            ArrayArg {
                name: "stiffness",
                array: stiffness,
                core_shape,
            },
            ArrayArg {
                name: "tendon_length",
                array: tendon_length,
                core_shape: vec![],
            },
        ]
    }
}

#[pymethods]
impl ArmCore {
    /// `spring_angles`: `n_springs` or `n_segments * n_springs` values (rad) or `None` for the
    /// default ring; `ring_offset` and `plate_thickness` one value per segment.
    #[new]
    #[allow(clippy::too_many_arguments)]
    fn new(
        n_springs: i64,
        rest_length: Vec<f64>,
        spring_radius: Vec<f64>,
        plate_radius: Vec<f64>,
        spring_angles: Option<Vec<f64>>,
        ring_offset: Vec<f64>,
        plate_thickness: Vec<f64>,
    ) -> PyResult<Self> {
        let n_springs = usize::try_from(n_springs).map_err(|_| {
            to_py_err(
                Error::InvalidArgument {
                    argument: "n_springs",
                    message: format!("got {n_springs}, allowed: an integer >= 3"),
                },
                &[],
            )
        })?;
        let build = || -> crate::error::Result<ArmGeometry> {
            let geometry =
                ArmGeometry::new(n_springs, &rest_length, &spring_radius, &plate_radius)?;
            let angles =
                spring_angles.unwrap_or_else(|| geometry.spring_angles()[..n_springs].to_vec());
            geometry
                .with_spring_angles(&angles, &ring_offset)?
                .with_plate_thickness(&plate_thickness)
        };
        build()
            .map(|geometry| ArmCore { geometry })
            .map_err(|e| to_py_err(e, &[]))
    }

    #[getter]
    fn n_segments(&self) -> usize {
        self.geometry.n_segments()
    }

    #[getter]
    fn n_springs(&self) -> usize {
        self.geometry.n_springs()
    }

    /// Every ring's spring angles (rad), segment-major, ring offsets included.
    #[getter]
    fn spring_angles(&self) -> Vec<f64> {
        self.geometry.spring_angles().to_vec()
    }

    /// One segment: the chord tip (mm, segment frame) whose top plate's outer face centre is at
    /// `face`; `None` where no pose of positive length has it there.
    fn chord_for_face(&self, segment: usize, face: [f64; 3]) -> PyResult<Option<[f64; 3]>> {
        let geometry = self.segment(segment)?;
        Ok(geometry
            .chord_for_face(nalgebra::Vector3::from(face))
            .map(|p| [p.x, p.y, p.z]))
    }

    /// The top plate's outer face centre (mm) of the segment whose chord tip is `chord`.
    fn face_for_chord(&self, segment: usize, chord: [f64; 3]) -> PyResult<[f64; 3]> {
        let face = self
            .segment(segment)?
            .face_for_chord(nalgebra::Vector3::from(chord));
        Ok([face.x, face.y, face.z])
    }

    /// (position, quaternion, segment_tips, segment_lengths, tendon_force, energy, at_limit,
    /// spring_lengths, spring_forces), each shaped `batch + trailing`.
    fn forward<'py>(
        &self,
        py: Python<'py>,
        stiffness: PyReadonlyArrayDyn<'py, f64>,
        tendon_length: PyReadonlyArrayDyn<'py, f64>,
        lengths: &str,
        workspace: &str,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let options = parse_options(lengths, workspace)?;
        let (n, m) = (self.geometry.n_segments(), self.geometry.n_springs());
        let kernel = ForwardKernel {
            arm: &self.geometry,
            options,
        };
        run_vectorised(
            py,
            kernel,
            &self.stiffness_tendon(stiffness, tendon_length),
            &[
                OutputSpec::real(&[3]),
                OutputSpec::real(&[4]),
                OutputSpec::real(&[n, 3]),
                OutputSpec::real(&[n]),
                OutputSpec::real(&[]),
                OutputSpec::real(&[]),
                OutputSpec::flags(&[n]),
                OutputSpec::real(&[n, m]),
                OutputSpec::real(&[n, m]),
            ],
        )
    }

    /// The `(..., n_segments + 1, 4, 4)` plate transforms, base first.
    fn frames<'py>(
        &self,
        py: Python<'py>,
        stiffness: PyReadonlyArrayDyn<'py, f64>,
        tendon_length: PyReadonlyArrayDyn<'py, f64>,
        lengths: &str,
        workspace: &str,
    ) -> PyResult<Bound<'py, PyAny>> {
        let options = parse_options(lengths, workspace)?;
        let n = self.geometry.n_segments();
        let kernel = FramesKernel {
            arm: &self.geometry,
            options,
        };
        self.single_output(py, kernel, stiffness, tendon_length, &[n + 1, 4, 4])
    }

    /// (A (..., n_segments, 2, 2), B (..., n_segments, 2)) of Eq. 15-16.
    fn equilibrium_matrices<'py>(
        &self,
        py: Python<'py>,
        stiffness: PyReadonlyArrayDyn<'py, f64>,
        tendon_length: PyReadonlyArrayDyn<'py, f64>,
        lengths: &str,
        workspace: &str,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let options = parse_options(lengths, workspace)?;
        let n = self.geometry.n_segments();
        let kernel = EquilibriumKernel {
            arm: &self.geometry,
            options,
        };
        run_vectorised(
            py,
            kernel,
            &self.stiffness_tendon(stiffness, tendon_length),
            &[OutputSpec::real(&[n, 2, 2]), OutputSpec::real(&[n, 2])],
        )
    }

    /// M (..., n_segments, 2, n_springs) of Eq. 19 at the pose.
    fn control_matrix<'py>(
        &self,
        py: Python<'py>,
        stiffness: PyReadonlyArrayDyn<'py, f64>,
        tendon_length: PyReadonlyArrayDyn<'py, f64>,
        lengths: &str,
        workspace: &str,
    ) -> PyResult<Bound<'py, PyAny>> {
        let options = parse_options(lengths, workspace)?;
        let (n, m) = (self.geometry.n_segments(), self.geometry.n_springs());
        let kernel = ControlMatrixKernel {
            arm: &self.geometry,
            options,
        };
        self.single_output(py, kernel, stiffness, tendon_length, &[n, 2, m])
    }

    /// dxi/dK (..., n_segments, 2, n_springs) at fixed segment lengths (Eq. 26).
    fn tip_sensitivity<'py>(
        &self,
        py: Python<'py>,
        stiffness: PyReadonlyArrayDyn<'py, f64>,
        tendon_length: PyReadonlyArrayDyn<'py, f64>,
        lengths: &str,
        workspace: &str,
    ) -> PyResult<Bound<'py, PyAny>> {
        let options = parse_options(lengths, workspace)?;
        let (n, m) = (self.geometry.n_segments(), self.geometry.n_springs());
        let kernel = TipSensitivityKernel {
            arm: &self.geometry,
            options,
        };
        self.single_output(py, kernel, stiffness, tendon_length, &[n, 2, m])
    }

    /// (position, quaternion, dP/dK (..., 3, n, m), dP/dl_t (..., 3), dq/dK (..., 4, n, m),
    /// dq/dl_t (..., 4), F (...), dF/dK (..., n, m), dF/dl_t (...)).
    fn jacobian<'py>(
        &self,
        py: Python<'py>,
        stiffness: PyReadonlyArrayDyn<'py, f64>,
        tendon_length: PyReadonlyArrayDyn<'py, f64>,
        lengths: &str,
        workspace: &str,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let options = parse_options(lengths, workspace)?;
        let (n, m) = (self.geometry.n_segments(), self.geometry.n_springs());
        let kernel = JacobianKernel {
            arm: &self.geometry,
            options,
        };
        run_vectorised(
            py,
            kernel,
            &self.stiffness_tendon(stiffness, tendon_length),
            &[
                OutputSpec::real(&[3]),
                OutputSpec::real(&[4]),
                OutputSpec::real(&[3, n, m]),
                OutputSpec::real(&[3]),
                OutputSpec::real(&[4, n, m]),
                OutputSpec::real(&[4]),
                OutputSpec::real(&[]),
                OutputSpec::real(&[n, m]),
                OutputSpec::real(&[]),
            ],
        )
    }

    /// Eq. 13 of segment `segment` (0-based) over tips `(x, y)` at length `length`; the inputs
    /// broadcast; NaN where no pose exists.
    fn energy_landscape<'py>(
        &self,
        py: Python<'py>,
        ring: PyReadonlyArrayDyn<'py, f64>,
        segment: usize,
        length: PyReadonlyArrayDyn<'py, f64>,
        x: PyReadonlyArrayDyn<'py, f64>,
        y: PyReadonlyArrayDyn<'py, f64>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let geometry = self.segment(segment)?;
        let kernel = LandscapeKernel {
            geometry,
            directions: self.geometry.directions(segment),
        };
        let args = [
            ArrayArg {
                name: "stiffness",
                array: ring,
                core_shape: vec![self.geometry.n_springs()],
            },
            ArrayArg {
                name: "length",
                array: length,
                core_shape: vec![],
            },
            ArrayArg {
                name: "x",
                array: x,
                core_shape: vec![],
            },
            ArrayArg {
                name: "y",
                array: y,
                core_shape: vec![],
            },
        ];
        run_vectorised(py, kernel, &args, &[OutputSpec::real(&[])])?.get_item(0)
    }

    /// The ring (N/mm) closest to `reference` with its free equilibrium at tip `(x, y)` (mm) at
    /// segment length `length` (mm), within `[lower, upper]`; `None` if no such ring exists.
    #[allow(clippy::too_many_arguments)]
    fn ring_for_tip(
        &self,
        py: Python<'_>,
        segment: usize,
        tip: [f64; 2],
        length: f64,
        lower: Vec<f64>,
        upper: Vec<f64>,
        reference: Vec<f64>,
    ) -> PyResult<Option<Vec<f64>>> {
        let geometry = self.segment(segment)?;
        let directions = self.geometry.directions(segment);
        let tip = nalgebra::Vector2::new(tip[0], tip[1]);
        let outcome = py
            .detach(|| {
                ring_for_tip(
                    &geometry, directions, tip, length, &lower, &upper, &reference,
                )
            })
            .map_err(|e| to_py_err(e, &[]))?;
        Ok(match outcome {
            QpOutcome::Solved(k) => Some(k),
            QpOutcome::Infeasible => None,
        })
    }

    /// Reach radius (mm) of segment `segment`'s tip along each angle (rad) at length `length`.
    fn reach_boundary<'py>(
        &self,
        py: Python<'py>,
        segment: usize,
        angles: PyReadonlyArrayDyn<'py, f64>,
        length: f64,
        lower: Vec<f64>,
        upper: Vec<f64>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let geometry = self.segment(segment)?;
        let kernel = ReachKernel {
            geometry,
            directions: self.geometry.directions(segment),
            lower: &lower,
            upper: &upper,
            length,
        };
        let args = [ArrayArg {
            name: "angles",
            array: angles,
            core_shape: vec![],
        }];
        run_vectorised(py, kernel, &args, &[OutputSpec::real(&[])])?.get_item(0)
    }

    /// (stiffness flat, tendon, residual, iterations) of the whole-arm Gauss-Newton solve.
    #[allow(clippy::too_many_arguments)]
    fn solve_arm_stiffness(
        &self,
        py: Python<'_>,
        target: [f64; 3],
        lower: Vec<f64>,
        upper: Vec<f64>,
        reference: Vec<f64>,
        tendon: Option<f64>,
        tendon_limits: (f64, f64, f64),
        lengths: &str,
        workspace: &str,
        tol: f64,
        max_iterations: usize,
    ) -> PyResult<(Vec<f64>, f64, f64, usize)> {
        let options = parse_options(lengths, workspace)?;
        let choice = match tendon {
            Some(l) => TendonChoice::Fixed(l),
            None => TendonChoice::Free {
                low: tendon_limits.0,
                high: tendon_limits.1,
                start: tendon_limits.2,
            },
        };
        let target = nalgebra::Vector3::new(target[0], target[1], target[2]);
        let solution = py
            .detach(|| {
                solve_arm_stiffness(
                    &self.geometry,
                    &target,
                    &lower,
                    &upper,
                    &reference,
                    choice,
                    options,
                    tol,
                    max_iterations,
                )
            })
            .map_err(|e| to_py_err(e, &[]))?;
        Ok((
            solution.stiffness,
            solution.tendon,
            solution.residual,
            solution.iterations,
        ))
    }
}

impl ArmCore {
    fn segment(&self, segment: usize) -> PyResult<crate::geometry::SegmentGeometry> {
        self.geometry
            .segments()
            .get(segment)
            .copied()
            .ok_or_else(|| {
                to_py_err(
                    Error::InvalidArgument {
                        argument: "segment",
                        message: format!(
                            "got {segment}, allowed: 0 <= segment < n_segments = {}",
                            self.geometry.n_segments()
                        ),
                    },
                    &[],
                )
            })
    }
}
