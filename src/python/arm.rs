//! `ArmCore`: the validated geometry and the vectorised functions over it. The Python class
//! `stiffarm.Arm` wraps it and documents the public API.

use numpy::{PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::batch::{run_vectorised, with_interrupts, ArrayArg};
use super::errors::to_py_err;
use super::law::SpringLawCore;
use super::model::PyModel;
use crate::control::{ring_for_tip, solve_arm_stiffness, ArmSolve, SpringBounds, TendonChoice};
use crate::error::Error;
use crate::loaded::TendonHold;
use crate::model::validate::{check_bounds, check_segment_count, per_segment};
use crate::model::{ArmGeometry, Model, Quantity as ModelQuantity, SegmentGeometry};
use crate::solvers::QpOutcome;
use crate::vectorised::{
    landscape, reach, visit_quantity, ArmKernel, Quantity, QuantityVisitor, VECTORISED,
};

/// One vectorised call: its model, whether it is loaded (`(tip_force, gravity)` follow
/// `(stiffness, tendon_length)` in `args`), the outputs wanted and the arrays to write into.
struct Call<'a, 'py> {
    model: Model,
    loaded: bool,
    args: &'a [ArrayArg<'py>],
    wanted: Option<&'a [String]>,
    into: Option<&'a Bound<'py, PyDict>>,
}

#[pyclass(frozen, module = "stiffarm._core")]
pub struct ArmCore {
    pub(super) geometry: ArmGeometry,
}

/// Runs whichever kernel the registry hands it over one call's arguments.
struct Runner<'a, 'py> {
    arm: &'a ArmGeometry,
    py: Python<'py>,
    call: Call<'a, 'py>,
}

impl<'py> QuantityVisitor for Runner<'_, 'py> {
    type Output = PyResult<Bound<'py, PyDict>>;

    fn visit<Q: Quantity + Send>(self, quantity: Q) -> Self::Output {
        let kernel = ArmKernel {
            arm: self.arm,
            options: self.call.model,
            quantity,
            loaded: self.call.loaded,
        };
        run_vectorised(
            self.py,
            kernel,
            self.call.args,
            self.call.wanted,
            self.call.into,
        )
    }
}

impl ArmCore {
    /// Whether the default model builds `quantity`, unloaded, for this arm's springs (the
    /// single-segment and whole-arm tasks that take no model).
    fn supports_unloaded(&self, quantity: ModelQuantity) -> Result<(), Error> {
        Model::default().supports(quantity, self.geometry.is_linear(), false)
    }

    /// One value of every segment's geometry, base first.
    fn per_segment(&self, value: impl Fn(&SegmentGeometry) -> f64) -> Vec<f64> {
        self.geometry.segments().iter().map(value).collect()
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
    /// Every per-segment value (mm, rad) is one value for all segments or `n_segments`
    /// values; `plate_radius` `None` means `spring_radius`; `spring_angles` `n_springs` or
    /// `n_segments * n_springs` values (rad), or `None` for the default ring.
    /// `spring_laws`: one law for every segment or one per segment, or `None` (linear).
    /// `plate_mass`: each segment's top-plate mass, kg, one value or one per segment.
    #[new]
    #[pyo3(signature = (*, n_segments, n_springs, rest_length, spring_radius, plate_radius, plate_thickness, spring_angles, ring_offset, spring_laws=None, plate_mass=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        n_segments: i64,
        n_springs: i64,
        rest_length: Vec<f64>,
        spring_radius: Vec<f64>,
        plate_radius: Option<Vec<f64>>,
        plate_thickness: Vec<f64>,
        spring_angles: Option<Vec<f64>>,
        ring_offset: Vec<f64>,
        spring_laws: Option<Vec<PyRef<'_, SpringLawCore>>>,
        plate_mass: Option<Vec<f64>>,
    ) -> PyResult<Self> {
        let laws: Option<Vec<crate::model::SpringLaw>> =
            spring_laws.map(|laws| laws.iter().map(|law| law.inner.clone()).collect());
        let build = || -> crate::error::Result<ArmGeometry> {
            let n = check_segment_count(n_segments)?;
            let n_springs = usize::try_from(n_springs).map_err(|_| Error::InvalidArgument {
                argument: "n_springs",
                message: format!("got {n_springs}, allowed: an integer >= 3"),
            })?;
            let radius = per_segment("spring_radius", &spring_radius, n)?;
            let plate = match &plate_radius {
                Some(values) => per_segment("plate_radius", values, n)?,
                None => radius.clone(),
            };
            let geometry = ArmGeometry::new(
                n_springs,
                &per_segment("rest_length", &rest_length, n)?,
                &radius,
                &plate,
            )?;
            let angles = spring_angles
                .clone()
                .unwrap_or_else(|| geometry.spring_angles()[..n_springs].to_vec());
            let geometry = geometry
                .with_spring_angles(&angles, &per_segment("ring_offset", &ring_offset, n)?)?
                .with_plate_thickness(&per_segment("plate_thickness", &plate_thickness, n)?)?;
            let geometry = match &laws {
                Some(laws) => geometry.with_spring_laws(laws)?,
                None => geometry,
            };
            match &plate_mass {
                Some(masses) => geometry.with_plate_masses(masses),
                None => Ok(geometry),
            }
        };
        Ok(ArmCore { geometry: build()? })
    }

    /// The arm as built, a dict of lists: each segment's `rest_length`, `spring_radius`,
    /// `plate_radius` and `plate_thickness` (mm) and `plate_mass` (kg), base first, and
    /// `spring_angles` (rad), every ring's, segment-major, ring offsets included.
    fn geometry<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let arm = &self.geometry;
        let geometry = PyDict::new(py);
        geometry.set_item(
            "rest_length",
            self.per_segment(|segment| segment.rest_length),
        )?;
        geometry.set_item(
            "spring_radius",
            self.per_segment(|segment| segment.spring_radius),
        )?;
        geometry.set_item(
            "plate_radius",
            self.per_segment(|segment| segment.plate_radius),
        )?;
        let thickness = self.per_segment(|segment| segment.plate_thickness);
        geometry.set_item("plate_thickness", thickness)?;
        let masses: Vec<f64> = (0..arm.n_segments()).map(|i| arm.plate_mass(i)).collect();
        geometry.set_item("plate_mass", masses)?;
        geometry.set_item("spring_angles", arm.spring_angles())?;
        Ok(geometry)
    }

    /// One segment: the chord tip (mm, segment frame) whose top plate's outer face centre is at
    /// `face`; `None` where no pose of positive length has it there.
    fn chord_for_face(&self, segment: i64, face: [f64; 3]) -> PyResult<Option<[f64; 3]>> {
        let (_, geometry) = self.segment(segment)?;
        Ok(geometry
            .chord_for_face(nalgebra::Vector3::from(face))
            .map(|p| [p.x, p.y, p.z]))
    }

    /// The top plate's outer face centre (mm) of the segment whose chord tip is `chord`.
    fn face_for_chord(&self, segment: i64, chord: [f64; 3]) -> PyResult<[f64; 3]> {
        let face = self
            .segment(segment)?
            .1
            .face_for_chord(nalgebra::Vector3::from(chord));
        Ok([face.x, face.y, face.z])
    }

    /// One quantity of the pose of every configuration, by name (`Model::supports` says
    /// what is built where; `vectorised::VECTORISED` lists them), in `model` (a `Model`).
    /// Returns the quantity's outputs as a dict of arrays shaped `batch + trailing`, under the
    /// names its kernel declares. `tip_force` (N) and `gravity` (m/s^2), each `(..., 3)` in
    /// the base frame, make a loaded call (both or neither), broadcast with the others.
    /// `hold`: `"length"` or `"force"` (the tip quantities). `outputs`: the names to return
    /// (the others come back as `None`, never allocated), or `None` for all.
    #[pyo3(signature = (quantity, stiffness, tendon_length, *, model, tip_force=None, gravity=None, hold="length", outputs=None, out=None))]
    #[allow(clippy::too_many_arguments)]
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        quantity: &str,
        stiffness: PyReadonlyArrayDyn<'py, f64>,
        tendon_length: PyReadonlyArrayDyn<'py, f64>,
        model: &Bound<'py, PyAny>,
        tip_force: Option<PyReadonlyArrayDyn<'py, f64>>,
        gravity: Option<PyReadonlyArrayDyn<'py, f64>>,
        hold: &str,
        outputs: Option<Vec<String>>,
        out: Option<Bound<'py, PyDict>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let options = PyModel::extract(model)?;
        let hold: TendonHold = hold.parse()?;
        let kind = quantity_kind(quantity)?;
        let linear = self.geometry.is_linear();
        let loads = match (tip_force, gravity) {
            (Some(tip_force), Some(gravity)) => Some((tip_force, gravity)),
            (None, None) => None,
            (given, _) => {
                return Err(Error::InvalidArgument {
                    argument: if given.is_some() {
                        "gravity"
                    } else {
                        "tip_force"
                    },
                    message: "a loaded call takes both tip_force and gravity".into(),
                }
                .into())
            }
        };
        let loaded = loads.is_some();
        // The one check of what is built for this model, law and loads, before any work.
        options.supports(kind, linear, loaded)?;
        let mut args = Vec::from(self.stiffness_tendon(stiffness, tendon_length));
        if let Some((tip_force, gravity)) = loads {
            for (name, array) in [("tip_force", tip_force), ("gravity", gravity)] {
                args.push(ArrayArg {
                    name,
                    array,
                    core_shape: vec![3],
                });
            }
        }
        let runner = Runner {
            arm: &self.geometry,
            py,
            call: Call {
                model: options,
                loaded,
                args: &args,
                wanted: outputs.as_deref(),
                into: out.as_ref(),
            },
        };
        // Loads and spring laws are differentiated through the loaded equilibrium's
        // stationarity; the closed forms' chain rule serves the rest.
        // `quantity_kind` returns only vectorised quantities; any other is an error, not a panic.
        visit_quantity(kind, hold, loaded || !linear, runner).unwrap_or_else(|| {
            Err(Error::InvalidOption {
                argument: "quantity",
                message: format!("'{}' is not computed over batches", kind.name()),
            }
            .into())
        })
    }

    /// Eq. 13 of segment `segment` (0-based) over tips `(x, y)` at length `length`; the inputs
    /// broadcast; NaN where no pose exists.
    fn energy_landscape<'py>(
        &self,
        py: Python<'py>,
        ring: PyReadonlyArrayDyn<'py, f64>,
        segment: i64,
        length: PyReadonlyArrayDyn<'py, f64>,
        x: PyReadonlyArrayDyn<'py, f64>,
        y: PyReadonlyArrayDyn<'py, f64>,
    ) -> PyResult<Bound<'py, PyAny>> {
        self.supports_unloaded(ModelQuantity::EnergyLandscape)?;
        let (index, geometry) = self.segment(segment)?;
        let kernel = landscape(geometry, self.geometry.directions(index));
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
        run_vectorised(py, kernel, &args, None, None)?
            .as_any()
            .get_item("energy")
    }

    /// Check per-spring stiffness bounds (N/mm, `n_segments * n_springs` each): every value in
    /// range and `k_min <= k_max`.
    fn check_bounds(&self, k_min: Vec<f64>, k_max: Vec<f64>) -> PyResult<()> {
        let n = self.geometry.n_stiffness();
        for (argument, values) in [("k_min", &k_min), ("k_max", &k_max)] {
            if values.len() != n {
                return Err(to_py_err(
                    Error::InvalidArgument {
                        argument,
                        message: format!(
                            "got {} values, expected {n} (one per spring)",
                            values.len()
                        ),
                    },
                    &[],
                ));
            }
        }
        check_bounds(self.geometry.n_springs(), &k_min, &k_max).map_err(|e| to_py_err(e, &[]))
    }

    /// The largest `|s|` (sine of the inclination) segment `segment` may take at length
    /// `length` mm before its plates collide (Eq. 3; 1 beyond `d = 2 R_o`).
    fn max_inclination_sine(&self, segment: i64, length: f64) -> PyResult<f64> {
        Ok(self.segment(segment)?.1.max_inclination_sine(length))
    }

    /// The ring (N/mm) closest to `reference` with its free equilibrium at tip `tip = [x, y]`
    /// (mm) at segment length `length` (mm), within `[lower, upper]`; `None` if no such ring
    /// exists.
    #[pyo3(signature = (segment, *, tip, length, lower, upper, reference))]
    #[allow(clippy::too_many_arguments)]
    fn ring_for_tip(
        &self,
        py: Python<'_>,
        segment: i64,
        tip: [f64; 2],
        length: f64,
        lower: Vec<f64>,
        upper: Vec<f64>,
        reference: Vec<f64>,
    ) -> PyResult<Option<Vec<f64>>> {
        self.supports_unloaded(ModelQuantity::StiffnessSolve)?;
        let (index, geometry) = self.segment(segment)?;
        let directions = self.geometry.directions(index);
        let tip = nalgebra::Vector2::new(tip[0], tip[1]);
        let bounds = SpringBounds {
            lower: &lower,
            upper: &upper,
        };
        let outcome =
            py.detach(|| ring_for_tip(&geometry, directions, tip, length, bounds, &reference))?;
        Ok(match outcome {
            QpOutcome::Solved(k) => Some(k),
            QpOutcome::Infeasible => None,
        })
    }

    /// Reach radius (mm) of segment `segment`'s tip along each angle (rad) at length `length`.
    fn reach_boundary<'py>(
        &self,
        py: Python<'py>,
        segment: i64,
        angles: PyReadonlyArrayDyn<'py, f64>,
        length: f64,
        lower: Vec<f64>,
        upper: Vec<f64>,
    ) -> PyResult<Bound<'py, PyAny>> {
        self.supports_unloaded(ModelQuantity::Reach)?;
        let (index, geometry) = self.segment(segment)?;
        let bounds = SpringBounds {
            lower: &lower,
            upper: &upper,
        };
        let kernel = reach(geometry, self.geometry.directions(index), bounds, length);
        let args = [ArrayArg {
            name: "angles",
            array: angles,
            core_shape: vec![],
        }];
        run_vectorised(py, kernel, &args, None, None)?
            .as_any()
            .get_item("reach")
    }

    /// The whole-arm bounded Gauss-Newton solve for the stiffness that puts the tip at
    /// `target` (mm) in `model`, from `reference` within `[lower, upper]` (N/mm, flat): the
    /// tendon fixed at `tendon_length` (mm), or, where it is `None`, chosen within
    /// `[tendon_low, tendon_high]` from `tendon_start`; stops within `tol` mm or after
    /// `max_iterations`. A dict of `stiffness` (flat), `tendon_length`, `residual` (mm) and
    /// `iterations`.
    #[pyo3(signature = (*, target, lower, upper, reference, tendon_length, tendon_low, tendon_high, tendon_start, model, tol, max_iterations))]
    #[allow(clippy::too_many_arguments)]
    fn solve_arm_stiffness<'py>(
        &self,
        py: Python<'py>,
        target: [f64; 3],
        lower: Vec<f64>,
        upper: Vec<f64>,
        reference: Vec<f64>,
        tendon_length: Option<f64>,
        tendon_low: f64,
        tendon_high: f64,
        tendon_start: f64,
        model: &Bound<'py, PyAny>,
        tol: f64,
        max_iterations: usize,
    ) -> PyResult<Bound<'py, PyDict>> {
        let options = PyModel::extract(model)?;
        let choice = match tendon_length {
            Some(l) => TendonChoice::Fixed(l),
            None => TendonChoice::Free {
                low: tendon_low,
                high: tendon_high,
                start: tendon_start,
            },
        };
        let problem = ArmSolve {
            target: nalgebra::Vector3::from(target),
            bounds: SpringBounds {
                lower: &lower,
                upper: &upper,
            },
            reference: &reference,
            tendon: choice,
            options,
            tol,
            max_iterations,
        };
        let solution = with_interrupts(py, |keep_going| {
            solve_arm_stiffness(&self.geometry, &problem, keep_going)
        })??;
        let answer = PyDict::new(py);
        answer.set_item("stiffness", solution.stiffness)?;
        answer.set_item("tendon_length", solution.tendon)?;
        answer.set_item("residual", solution.residual)?;
        answer.set_item("iterations", solution.iterations)?;
        Ok(answer)
    }
}

impl ArmCore {
    /// Segment `segment` (0-based), validated: its index and geometry.
    fn segment(&self, segment: i64) -> PyResult<(usize, crate::model::SegmentGeometry)> {
        usize::try_from(segment)
            .ok()
            .and_then(|i| self.geometry.segments().get(i).map(|g| (i, *g)))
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

/// The vectorised quantity `name` names, or the error listing them.
fn quantity_kind(name: &str) -> PyResult<ModelQuantity> {
    VECTORISED
        .into_iter()
        .find(|kind| kind.name() == name)
        .ok_or_else(|| {
            let allowed: Vec<String> = VECTORISED
                .iter()
                .map(|kind| format!("'{}'", kind.name()))
                .collect();
            Error::InvalidOption {
                argument: "quantity",
                message: format!("got '{name}', allowed: {}", allowed.join(", ")),
            }
            .into()
        })
}
