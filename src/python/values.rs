//! The binding's value types: a real number that refuses a bool, a count that refuses a float,
//! each naming its argument in the hierarchy's error (not PyO3's bare `TypeError`). The ranges
//! are the core's to check.

use pyo3::prelude::*;
use pyo3::types::{PyBool, PyFloat, PyString};

use crate::error::Error;

fn shown(value: &Bound<'_, PyAny>) -> String {
    value
        .repr()
        .map(|r| r.to_string())
        .unwrap_or_else(|_| "an object".into())
}

fn refuse(argument: &'static str, value: &Bound<'_, PyAny>, expected: &str) -> PyErr {
    Error::InvalidArgument {
        argument,
        message: format!("got {}, expected {expected}", shown(value)),
    }
    .into()
}

/// One real number (any value; the core checks the range): a float, an integer or a
/// zero-dimensional array, not a bool or a string.
pub(super) fn real(argument: &'static str, value: &Bound<'_, PyAny>) -> PyResult<f64> {
    if value.is_instance_of::<PyBool>() || value.is_instance_of::<PyString>() {
        return Err(refuse(argument, value, "a real number"));
    }
    // NumPy's bool (`bool_` before NumPy 2) is no number either.
    let is_numpy_bool = value
        .get_type()
        .name()
        .is_ok_and(|name| matches!(name.to_string().as_str(), "bool" | "bool_"));
    if is_numpy_bool {
        return Err(refuse(argument, value, "a real number"));
    }
    value
        .extract::<f64>()
        .map_err(|_| refuse(argument, value, "a real number"))
}

/// An optional real number: `None` or [`real`].
pub(super) fn optional_real(
    argument: &'static str,
    value: Option<&Bound<'_, PyAny>>,
) -> PyResult<Option<f64>> {
    match value {
        Some(value) if !value.is_none() => real(argument, value).map(Some),
        _ => Ok(None),
    }
}

/// A count from `smallest` to `largest`: an integer, not a bool or a float.
pub(super) fn count(
    argument: &'static str,
    value: &Bound<'_, PyAny>,
    smallest: u64,
    largest: u64,
) -> PyResult<u64> {
    let refused = || -> PyErr {
        Error::InvalidArgument {
            argument,
            message: format!(
                "got {}, allowed: an integer from {smallest} to {largest}",
                shown(value)
            ),
        }
        .into()
    };
    if value.is_instance_of::<PyBool>() || value.is_instance_of::<PyFloat>() {
        return Err(refused());
    }
    match value.extract::<i128>() {
        Ok(number) if (smallest as i128..=largest as i128).contains(&number) => Ok(number as u64),
        _ => Err(refused()),
    }
}
