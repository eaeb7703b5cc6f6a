//! `stiffarm.Model`: the physical model of a call as one frozen value; its parsing and
//! validation are the core's `Model`.

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString, PyTuple};

use super::errors::to_py_err;
use crate::error::Error;
use crate::model::Model;

/// The physical model of a computation: which segment lengths and which plate-collision
/// handling, one frozen, hashable, picklable value, passed as ``model=`` (keyword-only) to
/// every function that computes physics.
///
/// Args:
///     lengths: how the tendon's shortening is shared among the segments. ``"exact"``
///         (default): the true minimum of the arm's energy under the tendon (a bent segment
///         is axially softer, ``K_eff = K_eq - b^T A^-1 b``; where a plate limit binds or a
///         length would reach zero, the whole-arm convex program). ``"paper"``: springs in
///         series with ``K_eq = sum_v k_v`` (Eq. 17-18).
///     collisions: the plate-collision limit of Eq. 3. ``"exact"`` (default): the energy
///         minimum on the collision disc. ``"project"`` (the paper's rule, Sec. III-A): a
///         closed-form tip beyond the limit is moved radially onto it; it is no energy
///         minimum, so it combines only with ``lengths="paper"``. ``"none"``: ignore the
///         plates (``NoPoseError`` where the closed form has no pose, ``|xi| >= d``). Eq. 3
///         bounds ``sin(inclination) <= d/(2 R_o)`` and is undefined for ``d > 2 R_o``;
///         there the library's bound is ``sin(inclination) <= 1`` (a long segment with small
///         plates may fold flat, and has no Jacobian there).
///
/// The library's default everywhere is ``Model.exact()``: every quantity, spring law and
/// load is built in it, so a first call on one's own arm does not fail for want of a model.
/// ``Model.paper()`` is the paper's closed form (Eq. 14-18 with the projection). What is
/// built where: tip stiffness, compliance and their derivatives, loads and nonlinear spring
/// laws need exact lengths; ``lengths="paper"`` with ``collisions="exact"`` (the disc at
/// Eq. 18's lengths) has no Hessian. Elsewhere ``InvalidOptionError`` names ``model``.
///
/// Raises:
///     InvalidOptionError: an unknown option or a non-string (naming ``lengths`` or
///         ``collisions``), or ``lengths="exact"`` with ``collisions="project"``.
///
/// Examples:
///     >>> import stiffarm
///     >>> stiffarm.Model.paper()
///     Model(lengths='paper', collisions='project')
///     >>> stiffarm.Model() == stiffarm.Model.exact()
///     True
///     >>> stiffarm.Model.exact().replace(collisions="none")
///     Model(lengths='exact', collisions='none')
#[pyclass(frozen, eq, hash, name = "Model", module = "stiffarm")]
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct PyModel {
    pub(super) inner: Model,
}

/// A string option, or the error naming `argument`.
fn option_text(argument: &'static str, value: &Bound<'_, PyAny>) -> PyResult<String> {
    match value.cast::<PyString>() {
        Ok(text) => text.extract(),
        Err(_) => Err(to_py_err(
            Error::InvalidOption {
                argument,
                message: format!(
                    "expected a string, got {}",
                    value
                        .get_type()
                        .name()
                        .map(|n| n.to_string())
                        .unwrap_or_else(|_| "an object".into())
                ),
            },
            &[],
        )),
    }
}

impl PyModel {
    /// The model passed as `model=`: a `Model`, or the error saying what was given.
    pub(super) fn extract(value: &Bound<'_, PyAny>) -> PyResult<Model> {
        match value.cast::<PyModel>() {
            Ok(model) => Ok(model.get().inner),
            Err(_) => {
                let hint = if value.is_instance_of::<PyString>() {
                    " (the options are a Model's now: Model.paper(), Model.exact() or \
                     Model(lengths=..., collisions=...))"
                } else {
                    ""
                };
                Err(to_py_err(
                    Error::InvalidOption {
                        argument: "model",
                        message: format!(
                            "expected a stiffarm.Model, got {}{hint}",
                            value
                                .repr()
                                .map(|r| r.to_string())
                                .unwrap_or_else(|_| "an object".into())
                        ),
                    },
                    &[],
                ))
            }
        }
    }

    fn build(lengths: &Bound<'_, PyAny>, collisions: &Bound<'_, PyAny>) -> PyResult<Self> {
        let lengths = option_text("lengths", lengths)?;
        let collisions = option_text("collisions", collisions)?;
        Model::parse(&lengths, &collisions)
            .map(|inner| PyModel { inner })
            .map_err(|e| to_py_err(e, &[]))
    }
}

#[pymethods]
impl PyModel {
    #[new]
    #[pyo3(signature = (*, lengths = None, collisions = None))]
    fn new(
        py: Python<'_>,
        lengths: Option<&Bound<'_, PyAny>>,
        collisions: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        PyModel::exact().replace(py, lengths, collisions)
    }

    /// The paper's model: springs in series (Eq. 17-18) and the radial projection onto the
    /// plate limit (Sec. III-A).
    #[staticmethod]
    fn paper() -> Self {
        PyModel {
            inner: Model::paper(),
        }
    }

    /// The exact model: the minimum of the arm's energy under the tendon, the plates as its
    /// bound. The library's default.
    #[staticmethod]
    fn exact() -> Self {
        PyModel {
            inner: Model::exact(),
        }
    }

    /// ``"paper"`` or ``"exact"``.
    #[getter]
    fn lengths(&self) -> &'static str {
        self.inner.lengths().name()
    }

    /// ``"project"``, ``"exact"`` or ``"none"``.
    #[getter]
    fn collisions(&self) -> &'static str {
        self.inner.collisions().name()
    }

    /// This model with the options given changed.
    #[pyo3(signature = (*, lengths = None, collisions = None))]
    fn replace(
        &self,
        py: Python<'_>,
        lengths: Option<&Bound<'_, PyAny>>,
        collisions: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let keep = |name: &'static str| PyString::new(py, name).into_any();
        PyModel::build(
            &lengths.cloned().unwrap_or_else(|| keep(self.lengths())),
            &collisions
                .cloned()
                .unwrap_or_else(|| keep(self.collisions())),
        )
    }

    fn __repr__(&self) -> String {
        format!(
            "Model(lengths='{}', collisions='{}')",
            self.lengths(),
            self.collisions()
        )
    }

    fn __getnewargs_ex__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyTuple>, Bound<'py, PyDict>)> {
        let keywords = PyDict::new(py);
        keywords.set_item("lengths", self.lengths())?;
        keywords.set_item("collisions", self.collisions())?;
        Ok((PyTuple::empty(py), keywords))
    }
}
