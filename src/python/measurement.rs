//! `tracker_view`: a calibration's measurement model over samples (`crate::measurement`),
//! the arguments converted and checked, the GIL released around the batch.

use numpy::PyReadonlyArrayDyn;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::arm::ArmCore;
use super::batch::{run_vectorised, ArrayArg};
use super::model::PyModel;
use crate::error::Error;
use crate::measurement::{GeometryColumn, GeometryParameter, MeasurementModel, Tracker};
use crate::vectorised::MeasurementKernel;

/// The differenced columns from their parallel lists (one entry per column).
fn geometry_columns(
    names: &[String],
    indices: &[i64],
    steps: &[f64],
    central: &[bool],
) -> PyResult<Vec<GeometryColumn>> {
    for (argument, count) in [
        ("geometry_index", indices.len()),
        ("geometry_step", steps.len()),
        ("geometry_central", central.len()),
    ] {
        if count != names.len() {
            return Err(Error::InvalidArgument {
                argument,
                message: format!(
                    "got {count} values, expected one per geometry column ({})",
                    names.len()
                ),
            }
            .into());
        }
    }
    let mut columns = Vec::with_capacity(names.len());
    for (k, name) in names.iter().enumerate() {
        let parameter: GeometryParameter = name.parse()?;
        let index = usize::try_from(indices[k]).map_err(|_| Error::InvalidArgument {
            argument: "geometry_index",
            message: format!("got {}, allowed: an index >= 0", indices[k]),
        })?;
        columns.push(GeometryColumn {
            parameter,
            index,
            step: steps[k],
            central: central[k],
        });
    }
    Ok(columns)
}

/// What a tracker sees of `arm` at each sample (`stiffness` `(..., n_segments, n_springs)`
/// N/mm, `tendon_reading` `(...)` mm, `tip_force` `(..., 3)` N in the tracker's frame,
/// broadcast together), under `gravity` (m/s^2, base frame) in `model`: a dict of
/// `position` `(..., 3)` mm and `quaternion` `(..., 4)` (tracker's frame) and `tendon_force`
/// `(...)` N; with `derivatives`, `position_jacobian` `(..., 3, P)`, `quaternion_jacobian`
/// `(..., 4, P)` and `tendon_force_jacobian` `(..., P)` in the columns of
/// `measurement::Columns`: stiffness, registration, marker offset, marker rotation, tendon
/// offset, then the geometry columns (`geometry` names, `geometry_index` segments or law
/// coefficients, `geometry_step` steps, `geometry_central` central or forward differences;
/// `spring_law` the shared polynomial law's coefficients the law's columns step).
/// `registration` is `omega` (rad) then `t` (mm), turning from `registration_reference`;
/// `marker_rotation` (rad) turns the marker's axes from `marker_reference`.
#[pyfunction]
#[pyo3(signature = (arm, stiffness, tendon_reading, *, model, registration_reference, registration, marker_offset, marker_reference, marker_rotation, tendon_offset, tip_force=None, gravity=None, derivatives=false, geometry=Vec::new(), geometry_index=Vec::new(), geometry_step=Vec::new(), geometry_central=Vec::new(), spring_law=Vec::new()))]
#[allow(clippy::too_many_arguments)]
pub(super) fn tracker_view<'py>(
    py: Python<'py>,
    arm: PyRef<'py, ArmCore>,
    stiffness: PyReadonlyArrayDyn<'py, f64>,
    tendon_reading: PyReadonlyArrayDyn<'py, f64>,
    model: &Bound<'py, PyAny>,
    registration_reference: [f64; 4],
    registration: [f64; 6],
    marker_offset: [f64; 3],
    marker_reference: [f64; 4],
    marker_rotation: [f64; 3],
    tendon_offset: f64,
    tip_force: Option<PyReadonlyArrayDyn<'py, f64>>,
    gravity: Option<[f64; 3]>,
    derivatives: bool,
    geometry: Vec<String>,
    geometry_index: Vec<i64>,
    geometry_step: Vec<f64>,
    geometry_central: Vec<bool>,
    spring_law: Vec<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let options = PyModel::extract(model)?;
    let columns = if derivatives {
        geometry_columns(
            &geometry,
            &geometry_index,
            &geometry_step,
            &geometry_central,
        )?
    } else {
        Vec::new()
    };
    let vector = |v: &[f64]| nalgebra::Vector3::new(v[0], v[1], v[2]);
    let tracker = Tracker {
        registration_reference: nalgebra::Vector4::from(registration_reference),
        registration_rotation: vector(&registration[..3]),
        translation: vector(&registration[3..]),
        marker_offset: nalgebra::Vector3::from(marker_offset),
        marker_reference: nalgebra::Vector4::from(marker_reference),
        marker_rotation: nalgebra::Vector3::from(marker_rotation),
        tendon_offset,
    };
    let geometry_arm = &arm.geometry;
    let measurement = MeasurementModel::new(
        geometry_arm,
        options,
        gravity.map(nalgebra::Vector3::from),
        tracker,
        &columns,
        &spring_law,
    )?;
    let mut args = vec![
        ArrayArg {
            name: "stiffness",
            array: stiffness,
            core_shape: vec![geometry_arm.n_segments(), geometry_arm.n_springs()],
        },
        ArrayArg {
            name: "tendon_reading",
            array: tendon_reading,
            core_shape: vec![],
        },
    ];
    let tip_forces = tip_force.is_some();
    if let Some(array) = tip_force {
        args.push(ArrayArg {
            name: "tip_force",
            array,
            core_shape: vec![3],
        });
    }
    let kernel = MeasurementKernel {
        model: measurement,
        tip_forces,
        derivatives,
    };
    run_vectorised(py, kernel, &args, None, None)
}
