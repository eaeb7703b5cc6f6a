//! The vectorised API's machinery (it serves the Python binding): one batch driver, the
//! kernels of every quantity, and the four-lane closed form.
//!
//! - `batch.rs`: [`run_batch_into`], contiguous row-major inputs in, contiguous outputs out,
//!   rayon over large batches, the lowest failing batch index reported.
//! - `kernel.rs`: what a per-configuration [`Kernel`] sees of its inputs and outputs.
//! - `pool.rs`: the worker pool ([`set_threads`], [`threads`]).
//! - `arm_kernel.rs`: [`ArmKernel`], the one kernel of an arm's quantities, each a
//!   [`Quantity`] that declares its named outputs once.
//! - `forward.rs`, `derivatives.rs`, `tip_stiffness.rs`, `segments.rs`: the quantities: the
//!   pose and the frames; `M`, `dM/dK`, the tip sensitivity, the Jacobian and the Hessian; the
//!   tip's stiffness and compliance; `A` and `B`, stability, the energy landscape, the reach.
//! - `measurement.rs`: [`MeasurementKernel`], a calibration's measurement model over samples.
//! - `registry.rs`: the one list of the vectorised quantities and their kernels.
//! - `lanes.rs`, `closed_form_lanes.rs`: the closed-form forward four configurations at a
//!   time on the vector units, bit for bit the one-configuration path.

mod arm_kernel;
mod batch;
mod closed_form_lanes;
mod derivatives;
mod forward;
mod kernel;
mod lanes;
mod measurement;
mod pool;
mod registry;
mod segments;
mod tip_stiffness;

pub(crate) use arm_kernel::{ArmKernel, Quantity};
pub(crate) use batch::{run_batch_into, Buffer};
pub(crate) use kernel::{Input, Kernel, Output, Values};
pub(crate) use measurement::MeasurementKernel;
pub use pool::{set_threads, threads};
pub(crate) use pool::{threads_from_environment, MAX_THREADS};
pub(crate) use registry::{visit_quantity, QuantityVisitor, VECTORISED};
pub(crate) use segments::{landscape, reach};
