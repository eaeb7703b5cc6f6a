//! The one place core errors become Python exceptions.

use pyo3::exceptions::{PyNotImplementedError, PyValueError};
use pyo3::PyErr;

use crate::error::Error;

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

/// Render a flat batch index as NumPy's multi-index for `batch` (row-major).
fn unravel(mut index: usize, batch: &[usize]) -> String {
    let mut parts = vec![0usize; batch.len()];
    for (slot, &extent) in parts.iter_mut().zip(batch).rev() {
        *slot = index % extent.max(1);
        index /= extent.max(1);
    }
    format_tuple(&parts)
}

/// A core error as a Python exception: `NotImplementedError` for modes not built yet,
/// `ValueError` for everything else. `batch` is the broadcast batch shape of the call.
pub fn to_py_err(error: Error, batch: &[usize]) -> PyErr {
    let message = match &error {
        Error::AtBatchIndex { index, .. } if !batch.is_empty() => {
            error.describe(Some(&unravel(*index, batch)))
        }
        _ => error.describe(None),
    };
    match error.root() {
        Error::Unsupported(_) => PyNotImplementedError::new_err(message),
        _ => PyValueError::new_err(message),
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
