//! The PyO3 binding layer: converts, validates shapes, releases the GIL, maps errors. No physics.

mod arm;
mod batch;
mod control;
mod errors;

use pyo3::prelude::*;

/// Rust core of stiffarm. Use the `stiffarm` package, not this module, directly.
// Free-threaded Python: declared supported (`gil_used = false`, PyO3's default, stated here on
// purpose): the classes are frozen and immutable, the one global (the worker pool) sits behind
// a mutex. The abi3 wheel itself serves GIL-enabled CPython; untested on a free-threaded build.
#[pymodule(gil_used = false)]
mod _core {
    #[pymodule_export]
    use super::arm::ArmCore;

    #[pymodule_export]
    use super::control::ControllerCore;

    #[pymodule_export]
    const CORE_VERSION: &str = env!("CARGO_PKG_VERSION");

    #[pymodule_export]
    use super::set_threads;

    #[pymodule_export]
    use super::get_threads;

    #[pymodule_export]
    use super::errors::{
        InvalidOptionError, NoPoseError, NotDifferentiableError, SolverError, StiffarmError,
        TendonTooShortError, UnreachableError,
    };
}

/// Use `threads` worker threads for large batches (1: all on the calling thread).
#[pyfunction]
fn set_threads(threads: i64) -> PyResult<()> {
    let threads = usize::try_from(threads).unwrap_or(0);
    crate::batch::set_threads(threads).map_err(|e| errors::to_py_err(e, &[]))
}

/// The number of worker threads large batches use.
#[pyfunction]
fn get_threads() -> usize {
    crate::batch::threads()
}
