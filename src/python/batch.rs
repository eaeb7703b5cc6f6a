//! NumPy arrays in, NumPy arrays out: broadcasting of the leading batch axes, the GIL released
//! around the core's batch driver, and the outputs shaped `batch + trailing`. Written once for
//! every vectorised function.

use numpy::ndarray::{ArrayD, ArrayViewD, Axis, CowArray, IxDyn};
use numpy::{IntoPyArray, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::errors::{format_tuple, shape_error, to_py_err, SolverError};
use crate::error::Result as CoreResult;
use crate::vectorised::{run_batch_into, Buffer, Input, Kernel, Output, Values};

/// One array argument and the number of trailing (per-configuration) axes it must have.
pub struct ArrayArg<'py> {
    pub name: &'static str,
    pub array: PyReadonlyArrayDyn<'py, f64>,
    pub core_shape: Vec<usize>,
}

/// The most dimensions a NumPy array holds (`NPY_MAXDIMS` of NumPy 1; NumPy 2 allows more).
const MAX_DIMENSIONS: usize = 32;

/// An argument's distinct values, contiguous, and the row stride of each of its own batch
/// axes (0 along axes NumPy already broadcasts with stride 0, e.g. `np.broadcast_to`).
fn distinct_rows(
    mut view: ArrayViewD<'_, f64>,
    batch_axes: usize,
) -> (CowArray<'_, f64, IxDyn>, Vec<usize>) {
    let extents = view.shape()[..batch_axes].to_vec();
    let mut kept = vec![true; batch_axes];
    for axis in (0..batch_axes).rev() {
        if view.strides()[axis] == 0 && extents[axis] > 1 {
            view = view.index_axis_move(Axis(axis), 0);
            kept[axis] = false;
        }
    }
    let buffer: CowArray<'_, f64, IxDyn> = if view.is_standard_layout() {
        view.into()
    } else {
        view.as_standard_layout().into_owned().into()
    };
    // Rows of the contiguous buffer along each kept axis, then 0 for the collapsed ones.
    let mut strides = vec![0; batch_axes];
    let mut stride = 1;
    for axis in (0..batch_axes).rev() {
        if kept[axis] {
            if extents[axis] != 1 {
                strides[axis] = stride;
            }
            stride *= extents[axis];
        }
    }
    (buffer, strides)
}

/// Row strides of an argument with batch shape `own` (its own strides `own_strides`) within
/// the broadcast `batch` (0 along axes it broadcasts over), or `None` when it has a row for
/// every configuration in order.
fn row_strides(own: &[usize], own_strides: &[usize], batch: &[usize]) -> Option<Vec<usize>> {
    let offset = batch.len() - own.len();
    let mut strides = vec![0; batch.len()];
    strides[offset..].copy_from_slice(own_strides);
    let mut standard = vec![0; batch.len()];
    let mut stride = 1;
    for axis in (0..batch.len()).rev() {
        standard[axis] = if batch[axis] != 1 { stride } else { 0 };
        stride *= batch[axis];
    }
    (strides != standard).then_some(strides)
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

/// One output slot's `out=` array and its field name, if given.
type OutArray<'py> = Option<(&'static str, Bound<'py, PyArrayDyn<f64>>)>;

/// The `out=` dict as one `(field name, array)` per output slot (`None` where not given):
/// each key one of the kernel's real outputs, each value a float64 NumPy array.
fn destinations<'py>(
    outputs: &[Output],
    into: Option<&Bound<'py, PyDict>>,
) -> PyResult<Vec<OutArray<'py>>> {
    let mut slots: Vec<OutArray<'py>> = (0..outputs.len()).map(|_| None).collect();
    let Some(into) = into else {
        return Ok(slots);
    };
    let reals: Vec<&str> = outputs
        .iter()
        .filter(|o| o.values == Values::Real)
        .map(|o| o.name)
        .collect();
    for (key, value) in into.iter() {
        let name: String = key.extract().unwrap_or_else(|_| format!("{key}"));
        let Some(slot) = outputs
            .iter()
            .position(|o| o.name == name && o.values == Values::Real)
        else {
            return Err(to_py_err(
                crate::error::Error::InvalidOption {
                    argument: "out",
                    message: format!(
                        "got a key '{name}', allowed: any of {} (flag fields are not written \
                         into given arrays)",
                        reals.join(", ")
                    ),
                },
                &[],
            ));
        };
        let field = outputs[slot].name;
        let array = value.cast::<PyArrayDyn<f64>>().map_err(|_| {
            shape_error(
                "out",
                &format!(
                    "out['{field}']: expected a float64 NumPy array in native byte order, got {}",
                    // An array's dtype (float32, >f8, ...), or the type of anything else.
                    value
                        .getattr("dtype")
                        .map(|dtype| format!("an array of dtype {dtype}"))
                        .or_else(|_| value.get_type().name().map(|n| n.to_string()))
                        .unwrap_or_else(|_| "an object".to_string())
                ),
            )
        })?;
        // Exactly an ndarray: a subclass (a masked array, np.matrix) would hide or reshape
        // what is written into it.
        let exact = <numpy::PyUntypedArray as pyo3::PyTypeInfo>::type_object(value.py());
        if !value.get_type().is(&exact) {
            return Err(shape_error(
                "out",
                &format!(
                    "out['{field}']: expected a plain numpy.ndarray, got a {} (a subclass would \
                     hide or reshape what is written; pass a plain array)",
                    value
                        .get_type()
                        .name()
                        .map(|n| n.to_string())
                        .unwrap_or_else(|_| "subclass".into())
                ),
            ));
        }
        slots[slot] = Some((field, array.clone()));
    }
    Ok(slots)
}

/// The bytes an array's elements span, `[first, last]` (its strides may be negative).
fn byte_span(pointer: usize, shape: &[usize], strides: &[isize], item: usize) -> (usize, usize) {
    let (mut low, mut high) = (pointer as isize, pointer as isize);
    for (&extent, &stride) in shape.iter().zip(strides) {
        if extent == 0 {
            return (pointer, pointer);
        }
        let reach = (extent as isize - 1) * stride;
        if reach < 0 {
            low += reach;
        } else {
            high += reach;
        }
    }
    (low as usize, high as usize + item - 1)
}

/// Refuse `out=` arrays that share memory with each other or with an input: NumPy's borrow
/// flags follow an array's base object, and two arrays made from one buffer
/// (`np.frombuffer` twice) have different bases. Written by several workers at once, or over
/// inputs still to be read, they would give wrong results or a data race. The test is
/// `np.may_share_memory`'s: overlapping byte spans.
fn refuse_overlaps(
    outputs: &[Output],
    into: &[OutArray<'_>],
    args: &[ArrayArg<'_>],
) -> PyResult<()> {
    let span = |array: &Bound<'_, PyArrayDyn<f64>>| {
        let shape = array.shape();
        if shape.iter().product::<usize>() == 0 {
            return None;
        }
        // Only the address is read, nothing through it.
        let pointer = array.data() as usize;
        Some(byte_span(pointer, shape, array.strides(), 8))
    };
    let mut spans: Vec<(String, (usize, usize))> = Vec::new();
    for arg in args {
        if let Some(extent) = span(&arg.array) {
            spans.push((arg.name.to_string(), extent));
        }
    }
    for (output, given) in outputs.iter().zip(into) {
        let Some((field, array)) = given else {
            continue;
        };
        let Some(extent) = span(array) else {
            continue;
        };
        if let Some((other, _)) = spans
            .iter()
            .find(|(_, (low, high))| extent.0 <= *high && *low <= extent.1)
        {
            return Err(shape_error(
                "out",
                &format!(
                    "out['{field}'] shares memory with {other}; each out array must be memory \
                     of its own ({} values)",
                    output.size()
                ),
            ));
        }
        spans.push((format!("out['{field}']"), extent));
    }
    Ok(())
}

/// Run `work` with the GIL released, giving it a `keep_going` callback that re-attaches briefly
/// to run Python's signal handlers: a Ctrl-C (`KeyboardInterrupt`) stops the work and is
/// re-raised here, leaving the interpreter usable. The core's own loops inside one long
/// configuration ask the same question through [`crate::interrupt::poll`], on this thread.
pub fn with_interrupts<T: Send>(
    py: Python<'_>,
    work: impl FnOnce(&mut dyn FnMut() -> bool) -> CoreResult<T> + Send,
) -> PyResult<CoreResult<T>> {
    crate::interrupt::set_hook(signals_hook);
    let outer = ASKS_PYTHON.with(|asks| asks.replace(true));
    let result = py.detach(|| {
        let _call = crate::interrupt::begin();
        let mut keep_going = || !crate::interrupt::stop_requested() && signals_hook();
        work(&mut keep_going)
    });
    ASKS_PYTHON.with(|asks| asks.set(outer));
    match PENDING.lock().map(|mut slot| slot.take()) {
        Ok(Some(error)) => Err(error),
        _ => Ok(result),
    }
}

thread_local! {
    /// Whether this thread runs a call of [`with_interrupts`] (only that thread asks Python:
    /// signal handlers run on the main thread, and a worker attaching could wait on a caller
    /// that holds the GIL).
    static ASKS_PYTHON: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// The `KeyboardInterrupt` (or other exception) a signal handler raised, until its call
/// re-raises it.
static PENDING: std::sync::Mutex<Option<PyErr>> = std::sync::Mutex::new(None);

/// Run Python's signal handlers; `false` (a stop) when one raised, its exception kept.
fn signals_hook() -> bool {
    if !ASKS_PYTHON.with(|asks| asks.get()) {
        return true;
    }
    Python::attach(|py| match py.check_signals() {
        Ok(()) => true,
        Err(error) => {
            if let Ok(mut slot) = PENDING.lock() {
                slot.get_or_insert(error);
            }
            false
        }
    })
}

/// Broadcast every argument to the common batch shape, run `kernel` with the GIL released, and
/// return its outputs by the names it declares, as NumPy arrays shaped `batch + trailing`.
///
/// `into` (`out=`): NumPy arrays, by output name, that the kernel writes that output into
/// instead of new memory (float64, C-contiguous, writeable, shaped `batch + trailing`); each is
/// returned as that output, and asked for whatever `wanted` says.
pub fn run_vectorised<'py, K: Kernel + Send>(
    py: Python<'py>,
    kernel: K,
    args: &[ArrayArg<'py>],
    wanted: Option<&[String]>,
    into: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyDict>> {
    let outputs = kernel.outputs();
    let into = destinations(&outputs, into)?;
    // `outputs=`: the names asked for, each one of the kernel's; the rest come back as None.
    let keep: Option<Vec<bool>> = match wanted {
        None => None,
        Some(names) => {
            for name in names {
                if !outputs.iter().any(|o| o.name == name.as_str()) {
                    let allowed: Vec<&str> = outputs.iter().map(|o| o.name).collect();
                    return Err(to_py_err(
                        crate::error::Error::InvalidOption {
                            argument: "outputs",
                            message: format!(
                                "got '{name}', allowed: any of {}",
                                allowed.join(", ")
                            ),
                        },
                        &[],
                    ));
                }
            }
            Some(
                outputs
                    .iter()
                    .zip(&into)
                    .map(|(o, given)| given.is_some() || names.iter().any(|n| n.as_str() == o.name))
                    .collect(),
            )
        }
    };
    // rust-numpy's views hold at most 32 dimensions (and panic beyond): check first.
    for arg in args {
        if arg.array.ndim() > MAX_DIMENSIONS {
            return Err(shape_error(
                arg.name,
                &format!(
                    "got an array of {} dimensions, allowed: at most {MAX_DIMENSIONS}",
                    arg.array.ndim()
                ),
            ));
        }
    }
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
    // NumPy holds at most 32 dimensions: refuse outputs with more, naming the argument whose
    // batch axes make them (a panic in the conversion otherwise).
    let most_trailing = outputs.iter().map(|o| o.shape().len()).max().unwrap_or(0);
    if batch.len() + most_trailing > MAX_DIMENSIONS {
        let name = args
            .iter()
            .zip(&batches)
            .max_by_key(|(_, b)| b.len())
            .map_or("batch", |(arg, _)| arg.name);
        return Err(shape_error(
            name,
            &format!(
                "{} batch axes make outputs of {} dimensions, but NumPy arrays hold at most \
                 {MAX_DIMENSIONS}; allowed: at most {} batch axes",
                batch.len(),
                batch.len() + most_trailing,
                MAX_DIMENSIONS - most_trailing
            ),
        ));
    }

    // Each argument's distinct values once, contiguous (borrowed when they already are): a
    // broadcast argument, or one NumPy broadcast itself (stride 0), is indexed by row strides,
    // never copied once per configuration.
    let mut buffers: Vec<(CowArray<'_, f64, IxDyn>, Vec<usize>)> = Vec::with_capacity(args.len());
    for (view, own) in views.iter().zip(&batches) {
        buffers.push(distinct_rows(view.view(), own.len()));
    }
    let mut inputs: Vec<Input<'_>> = Vec::with_capacity(args.len());
    for (((buffer, own_strides), arg), own) in buffers.iter().zip(args).zip(&batches) {
        let data = buffer
            .as_slice()
            .ok_or_else(|| shape_error(arg.name, "could not be laid out contiguously"))?;
        inputs.push(Input {
            data,
            size: arg.core_shape.iter().product(),
            strides: row_strides(own, own_strides, &batch),
        });
    }

    // The `out=` arrays, each checked against its output's full shape, then borrowed for
    // writing (NumPy's borrow checker refuses one that is also an input).
    let mut guards = Vec::with_capacity(into.len());
    for (output, given) in outputs.iter().zip(&into) {
        let Some((field, array)) = given else {
            guards.push(None);
            continue;
        };
        let mut shape = batch.clone();
        shape.extend_from_slice(output.shape());
        if array.shape() != shape.as_slice() {
            return Err(shape_error(
                "out",
                &format!(
                    "out['{field}']: got shape {}, expected {} (the batch shape, then the \
                     field's own axes)",
                    format_tuple(array.shape()),
                    format_tuple(&shape)
                ),
            ));
        }
        let guard = array.try_readwrite().map_err(|error| {
            shape_error(
                "out",
                &format!(
                    "out['{field}'] cannot be written to ({error}); pass a writeable array \
                     that is not an input"
                ),
            )
        })?;
        if !guard.is_c_contiguous() {
            return Err(shape_error(
                "out",
                &format!("out['{field}'] must be C-contiguous and aligned"),
            ));
        }
        guards.push(Some(guard));
    }
    refuse_overlaps(&outputs, &into, args)?;
    let mut memory: Vec<Option<&mut [f64]>> = Vec::with_capacity(guards.len());
    for (guard, given) in guards.iter_mut().zip(&into) {
        memory.push(match (guard, given) {
            // C-contiguous (checked above): only an unaligned array is refused here.
            (Some(guard), Some((field, _))) => Some(guard.as_slice_mut().map_err(|_| {
                shape_error(
                    "out",
                    &format!("out['{field}'] must be C-contiguous and aligned"),
                )
            })?),
            _ => None,
        });
    }

    let buffers_out = with_interrupts(py, |keep_going| {
        run_batch_into(
            &kernel,
            &batch,
            &inputs,
            keep.as_deref(),
            memory,
            keep_going,
        )
    })?
    .map_err(|e| to_py_err(e, &batch))?;
    drop(guards);

    let fields = PyDict::new(py);
    for (index, (values, output)) in buffers_out.into_iter().zip(&outputs).enumerate() {
        if let Some((_, array)) = &into[index] {
            fields.set_item(output.name, array)?;
            continue;
        }
        if keep.as_ref().is_some_and(|keep| !keep[index]) {
            fields.set_item(output.name, py.None())?;
            continue;
        }
        let mut shape = batch.clone();
        shape.extend_from_slice(output.shape());
        // The driver allocated exactly `n * output.size()` values for this shape.
        let shaped = |error: numpy::ndarray::ShapeError| {
            SolverError::new_err(format!("output {}: {error}", output.name))
        };
        // Moved into NumPy as they are: no conversion pass, no copy.
        let array = match values {
            Buffer::Flag(flags) => ArrayD::from_shape_vec(IxDyn(&shape), flags)
                .map_err(shaped)?
                .into_pyarray(py)
                .into_any(),
            Buffer::Real(values) => ArrayD::from_shape_vec(IxDyn(&shape), values)
                .map_err(shaped)?
                .into_pyarray(py)
                .into_any(),
        };
        fields.set_item(output.name, array)?;
    }
    Ok(fields)
}
