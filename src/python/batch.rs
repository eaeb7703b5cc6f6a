//! NumPy arrays in, NumPy arrays out: broadcasting of the leading batch axes, the GIL released
//! around the core's batch driver, and the outputs shaped `batch + trailing`. Written once for
//! every vectorised function.

use numpy::ndarray::{ArrayD, ArrayViewD, CowArray, IxDyn};
use numpy::{IntoPyArray, PyReadonlyArrayDyn};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::errors::{format_tuple, shape_error, to_py_err, SolverError};
use crate::batch::{run_batch_checked, Input, Kernel, Values};
use crate::error::Result as CoreResult;

/// One array argument and the number of trailing (per-configuration) axes it must have.
pub struct ArrayArg<'py> {
    pub name: &'static str,
    pub array: PyReadonlyArrayDyn<'py, f64>,
    pub core_shape: Vec<usize>,
}

/// NumPy's broadcasting rule over the batch (leading) axes of every argument.
fn broadcast_batch(args: &[ArrayArg<'_>], batches: &[&[usize]]) -> PyResult<Vec<usize>> {
    let ndim = batches.iter().map(|b| b.len()).max().unwrap_or(0);
    let mut shape = vec![1usize; ndim];
    for (arg, batch) in args.iter().zip(batches) {
        let offset = ndim - batch.len();
        for (axis, &extent) in batch.iter().enumerate() {
            let target = &mut shape[offset + axis];
            if *target == 1 {
                *target = extent;
            } else if extent != 1 && extent != *target {
                let all: Vec<String> = args
                    .iter()
                    .zip(batches)
                    .map(|(a, b)| format!("{} {}", a.name, format_tuple(b)))
                    .collect();
                return Err(shape_error(
                    arg.name,
                    &format!(
                        "batch shapes do not broadcast together: {} (leading axes only; the \
                         trailing axes are per configuration)",
                        all.join(", ")
                    ),
                ));
            }
        }
    }
    Ok(shape)
}

/// Run `work` with the GIL released, giving it a `keep_going` callback that re-attaches briefly
/// to run Python's signal handlers: a Ctrl-C (`KeyboardInterrupt`) stops the work and is
/// re-raised here, leaving the interpreter usable.
pub fn with_interrupts<T: Send>(
    py: Python<'_>,
    work: impl FnOnce(&mut dyn FnMut() -> bool) -> CoreResult<T> + Send,
) -> PyResult<CoreResult<T>> {
    let mut pending: Option<PyErr> = None;
    let result = py.detach(|| {
        let mut keep_going = || {
            Python::attach(|py| match py.check_signals() {
                Ok(()) => true,
                Err(error) => {
                    pending = Some(error);
                    false
                }
            })
        };
        work(&mut keep_going)
    });
    match pending {
        Some(error) => Err(error),
        None => Ok(result),
    }
}

/// Broadcast every argument to the common batch shape, run `kernel` with the GIL released, and
/// return its outputs by the names it declares, as NumPy arrays shaped `batch + trailing`.
pub fn run_vectorised<'py, K: Kernel + Send>(
    py: Python<'py>,
    kernel: K,
    args: &[ArrayArg<'py>],
) -> PyResult<Bound<'py, PyDict>> {
    let outputs = kernel.outputs();
    let views: Vec<ArrayViewD<'_, f64>> = args.iter().map(|a| a.array.as_array()).collect();
    let mut batches: Vec<&[usize]> = Vec::with_capacity(args.len());
    for (arg, view) in args.iter().zip(&views) {
        let shape = view.shape();
        let core = &arg.core_shape;
        if shape.len() < core.len() || shape[shape.len() - core.len()..] != core[..] {
            return Err(shape_error(
                arg.name,
                &format!(
                    "got shape {}, expected (..., {}) with the trailing axes fixed by the arm",
                    format_tuple(shape),
                    core.iter()
                        .map(|s| s.to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            ));
        }
        batches.push(&shape[..shape.len() - core.len()]);
    }
    let batch = broadcast_batch(args, &batches)?;
    let n: usize = batch.iter().product();

    // Contiguous row-major data for the driver: borrowed when the array already is, copied
    // when it is strided or broadcast.
    let mut buffers: Vec<CowArray<'_, f64, IxDyn>> = Vec::with_capacity(args.len());
    for (arg, view) in args.iter().zip(&views) {
        let mut full = batch.clone();
        full.extend_from_slice(&arg.core_shape);
        let wide = view
            .broadcast(IxDyn(&full))
            .ok_or_else(|| shape_error(arg.name, "cannot broadcast to the batch shape"))?;
        buffers.push(if wide.is_standard_layout() {
            wide.into()
        } else {
            wide.as_standard_layout().into_owned().into()
        });
    }
    let inputs: Vec<Input<'_>> = buffers
        .iter()
        .zip(args)
        .map(|(buffer, arg)| Input {
            data: buffer.as_slice().expect("standard layout is contiguous"),
            size: arg.core_shape.iter().product(),
        })
        .collect();

    let buffers_out = with_interrupts(py, |keep_going| {
        run_batch_checked(&kernel, n, &inputs, keep_going)
    })?
    .map_err(|e| to_py_err(e, &batch))?;

    let fields = PyDict::new(py);
    for (values, output) in buffers_out.into_iter().zip(&outputs) {
        let mut shape = batch.clone();
        shape.extend_from_slice(&output.shape);
        // The driver allocated exactly `n * output.size()` values for this shape.
        let shaped = |error: numpy::ndarray::ShapeError| {
            SolverError::new_err(format!("output {}: {error}", output.name))
        };
        let array = match output.values {
            Values::Flag => {
                let flags: Vec<bool> = values.iter().map(|&v| v != 0.0).collect();
                ArrayD::from_shape_vec(IxDyn(&shape), flags)
                    .map_err(shaped)?
                    .into_pyarray(py)
                    .into_any()
            }
            Values::Real => ArrayD::from_shape_vec(IxDyn(&shape), values)
                .map_err(shaped)?
                .into_pyarray(py)
                .into_any(),
        };
        fields.set_item(output.name, array)?;
    }
    Ok(fields)
}
