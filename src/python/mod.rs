//! The PyO3 binding layer: converts, validates shapes, releases the GIL, maps errors. No physics.

mod arm;
mod batch;
mod control;
mod errors;

use pyo3::prelude::*;

/// Rust core of stiffarm. Use the `stiffarm` package, not this module, directly.
#[pymodule]
mod _core {
    #[pymodule_export]
    use super::arm::ArmCore;

    #[pymodule_export]
    use super::control::ControllerCore;

    #[pymodule_export]
    const CORE_VERSION: &str = env!("CARGO_PKG_VERSION");
}
