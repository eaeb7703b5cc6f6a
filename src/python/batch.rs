//! NumPy arrays in, NumPy arrays out: broadcasting of the leading batch axes, the GIL released
//! around the core's batch driver, and the outputs shaped `batch + trailing`. Written once for
//! every vectorised function.

use numpy::ndarray::{ArrayD, ArrayViewD, CowArray, IxDyn};
use numpy::{IntoPyArray, PyReadonlyArrayDyn};
use pyo3::prelude::*;
use pyo3::types::PyTuple;

use super::errors::{format_tuple, shape_error, to_py_err};
use crate::batch::{run_batch_checked, Input, Kernel};
use crate::error::Result as CoreResult;

/// One array argument and the number of trailing (per-configuration) axes it must have.
pub struct ArrayArg<'py> {
    pub name: &'static str,
    pub array: PyReadonlyArrayDyn<'py, f64>,
    pub core_shape: Vec<usize>,
}

/// How to shape each output: its trailing axes, and whether it is boolean.
pub struct OutputSpec {
    pub core_shape: Vec<usize>,
    pub boolean: bool,
}

impl OutputSpec {
    pub fn real(core_shape: &[usize]) -> Self {
        OutputSpec {
            core_shape: core_shape.to_vec(),
            boolean: false,
        }
    }
    pub fn flags(core_shape: &[usize]) -> Self {
        OutputSpec {
            core_shape: core_shape.to_vec(),
            boolean: true,
        }
    }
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
/// return the outputs as NumPy arrays shaped `batch + spec.core_shape`.
pub fn run_vectorised<'py, K: Kernel + Send>(
    py: Python<'py>,
    kernel: K,
    args: &[ArrayArg<'py>],
    outputs: &[OutputSpec],
) -> PyResult<Bound<'py, PyTuple>> {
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

    let mut arrays: Vec<Bound<'py, PyAny>> = Vec::with_capacity(outputs.len());
    for (values, spec) in buffers_out.into_iter().zip(outputs) {
        let mut shape = batch.clone();
        shape.extend_from_slice(&spec.core_shape);
        let array = if spec.boolean {
            let flags: Vec<bool> = values.iter().map(|&v| v != 0.0).collect();
            ArrayD::from_shape_vec(IxDyn(&shape), flags)
                .expect("kernel output sizes match their specs")
                .into_pyarray(py)
                .into_any()
        } else {
            ArrayD::from_shape_vec(IxDyn(&shape), values)
                .expect("kernel output sizes match their specs")
                .into_pyarray(py)
                .into_any()
        };
        arrays.push(array);
    }
    PyTuple::new(py, arrays)
}
