//! The PyO3 binding layer: converts, validates shapes, releases the GIL, maps errors. No physics.

mod arm;
mod batch;
mod control;
mod errors;
mod law;
mod measurement;
mod model;
mod values;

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
    use super::control::{ControllerCore, SimulationSettingsCore};

    #[pymodule_export]
    use super::law::SpringLawCore;

    #[pymodule_export]
    use super::measurement::tracker_view;

    #[pymodule_export]
    use super::model::PyModel;

    #[pymodule_export]
    const CORE_VERSION: &str = env!("CARGO_PKG_VERSION");

    /// The most segments an arm may have.
    #[pymodule_export]
    const MAX_SEGMENTS: usize = crate::model::validate::MAX_SEGMENTS;

    /// The most springs a ring may have.
    #[pymodule_export]
    const MAX_SPRINGS: usize = crate::model::validate::MAX_SPRINGS;

    #[pymodule_export]
    use super::set_threads;

    #[pymodule_export]
    use super::get_threads;

    #[pymodule_export]
    use super::thread_setting_problem;

    #[pymodule_export]
    use super::errors::{
        InvalidOptionError, NoPoseError, NotDifferentiableError, SolverError, StiffarmError,
        TendonTooShortError, UnreachableError,
    };
}

/// Use `threads` worker threads for large batches (1: all on the calling thread; at most 256).
/// An integer (not a bool, not 2.0, not a string), or `StiffarmError` naming `threads`.
#[pyfunction]
fn set_threads(threads: &Bound<'_, PyAny>) -> PyResult<()> {
    let largest = crate::vectorised::MAX_THREADS as u64;
    let count = values::count("threads", threads, 1, largest)?;
    Ok(crate::set_threads(count as usize)?)
}

/// Why the `STIFFARM_THREADS` environment variable cannot be used, or `None`.
#[pyfunction]
fn thread_setting_problem() -> Option<String> {
    crate::vectorised::threads_from_environment().err()
}

/// The number of worker threads large batches use.
#[pyfunction]
fn get_threads() -> usize {
    crate::threads()
}
