//! The one place core errors become Python exceptions, and the exception hierarchy itself
//! (re-exported from `stiffarm`):
//!
//! - `StiffarmError(ValueError)`: bad input; `.argument` (the argument to blame or `None`) and
//!   `.batch_index` (the first failing configuration's index tuple or `None`).
//!   - `InvalidOptionError`: an unknown model option, or options that do not combine.
//!   - `NoPoseError`: `collisions='none'` and the closed form has no pose.
//!   - `TendonTooShortError`: Eq. 18 needs a non-positive segment length (`.minimum`, mm).
//!   - `UnreachableError`: no stiffness within the bounds reaches the target (`.distance`, mm,
//!     where known).
//!   - `NotDifferentiableError`: the pose has no derivative there (a segment folded flat).
//! - `SolverError(RuntimeError)`: a numerical solver failed on valid input.

use pyo3::create_exception;
use pyo3::exceptions::{PyKeyboardInterrupt, PyMemoryError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use pyo3::PyErr;

use crate::error::Error;

create_exception!(
    stiffarm,
    StiffarmError,
    PyValueError,
    "Bad input to stiffarm: `.argument` names the argument to blame (or None), \
     `.batch_index` the first failing configuration's index (or None)."
);
create_exception!(
    stiffarm,
    InvalidOptionError,
    StiffarmError,
    "An unknown model option, or options that do not combine."
);
create_exception!(
    stiffarm,
    NoPoseError,
    StiffarmError,
    "collisions='none' and the closed-form equilibrium (Eq. 14) has no pose (|xi| >= d)."
);
create_exception!(
    stiffarm,
    TendonTooShortError,
    StiffarmError,
    "The springs-in-series lengths (Eq. 18) need a non-positive segment length; `.minimum` is \
     the shortest admissible tendon, mm."
);
create_exception!(
    stiffarm,
    UnreachableError,
    StiffarmError,
    "No stiffness within the bounds puts the end effector at the target; `.distance` is the \
     distance (mm) to the nearest reachable point where it is known, else None."
);
create_exception!(
    stiffarm,
    NotDifferentiableError,
    StiffarmError,
    "The pose has no derivative here (e.g. a segment folded flat)."
);
create_exception!(
    stiffarm,
    SolverError,
    PyRuntimeError,
    "A numerical solver failed on valid input."
);

/// A shape or multi-index as Python prints a tuple: `()`, `(3,)`, `(2, 4)`.
pub fn format_tuple(values: &[usize]) -> String {
    match values {
        [one] => format!("({one},)"),
        _ => format!(
            "({})",
            values
                .iter()
                .map(|v| v.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// A flat batch index as NumPy's multi-index for `batch` (row-major).
fn unravel(mut index: usize, batch: &[usize]) -> Vec<usize> {
    let mut parts = vec![0usize; batch.len()];
    for (slot, &extent) in parts.iter_mut().zip(batch).rev() {
        *slot = index % extent.max(1);
        index /= extent.max(1);
    }
    parts
}

/// A core error as a Python exception of the hierarchy above. `batch` is the broadcast batch
/// shape of the call (empty for a call without batch axes).
pub fn to_py_err(error: Error, batch: &[usize]) -> PyErr {
    let index = error
        .batch_index()
        .filter(|_| !batch.is_empty())
        .map(|flat| unravel(flat, batch));
    let message = error.describe(index.as_deref().map(format_tuple).as_deref());
    let root = error.root();
    let err = match root {
        // (`root()` has stripped the batch index already.)
        Error::InvalidValue { .. } | Error::InvalidArgument { .. } | Error::AtBatchIndex { .. } => {
            StiffarmError::new_err(message)
        }
        Error::InvalidOption { .. } => InvalidOptionError::new_err(message),
        Error::NoPose { .. } | Error::SpringThroughPlate { .. } => NoPoseError::new_err(message),
        Error::TendonTooShort { .. } => TendonTooShortError::new_err(message),
        Error::Unreachable(_) => UnreachableError::new_err(message),
        Error::NotDifferentiable { .. } => NotDifferentiableError::new_err(message),
        Error::Solver(_) => SolverError::new_err(message),
        Error::Interrupted => return PyKeyboardInterrupt::new_err(message),
        Error::OutOfMemory { .. } => return PyMemoryError::new_err(message),
    };
    Python::attach(|py| {
        let value = err.value(py);
        let attach = || -> PyResult<()> {
            value.setattr("argument", error.argument())?;
            let index = match &index {
                Some(parts) => Some(PyTuple::new(py, parts)?),
                None => None,
            };
            value.setattr("batch_index", index)?;
            match root {
                Error::TendonTooShort { minimum, .. } => value.setattr("minimum", *minimum)?,
                Error::Unreachable(_) => value.setattr("distance", None::<f64>)?,
                _ => {}
            }
            Ok(())
        };
        // Setting attributes on a fresh exception instance cannot fail short of memory
        // exhaustion; the exception is raised either way.
        let _ = attach();
    });
    err
}

/// A core error of a call without batch axes: `?` raises it as the hierarchy's exception.
impl From<Error> for PyErr {
    fn from(error: Error) -> PyErr {
        to_py_err(error, &[])
    }
}

/// A malformed array argument (shape, broadcasting).
pub fn shape_error(argument: &'static str, message: &str) -> PyErr {
    to_py_err(
        Error::InvalidArgument {
            argument,
            message: message.to_string(),
        },
        &[],
    )
}
