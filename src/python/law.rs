//! `SpringLawCore`: a spring law evaluated over NumPy arrays.

use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;

use super::batch::with_interrupts;
use super::errors::to_py_err;
use crate::model::SpringLaw;

#[pyclass(frozen, module = "stiffarm._core")]
pub struct SpringLawCore {
    pub(super) inner: SpringLaw,
}

#[pymethods]
impl SpringLawCore {
    /// `f(delta) = delta`.
    #[staticmethod]
    fn linear() -> Self {
        SpringLawCore {
            inner: SpringLaw::Linear,
        }
    }

    /// `f(delta) = delta + c[0] delta^2 + c[1] delta^3 + ...`.
    #[staticmethod]
    fn polynomial(coefficients: Vec<f64>) -> PyResult<Self> {
        SpringLaw::polynomial(&coefficients)
            .map(|inner| SpringLawCore { inner })
            .map_err(|e| to_py_err(e, &[]))
    }

    /// A measured curve of a 1 N/mm spring (mm, N).
    #[staticmethod]
    fn table(compression: Vec<f64>, force: Vec<f64>) -> PyResult<Self> {
        SpringLaw::table(&compression, &force)
            .map(|inner| SpringLawCore { inner })
            .map_err(|e| to_py_err(e, &[]))
    }

    /// (f, f', W) at each compression (mm), as flat arrays.
    #[allow(clippy::type_complexity)]
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        delta: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<f64>>,
    )> {
        let delta = delta.as_slice()?;
        let n = delta.len();
        let (mut force, mut slope, mut energy) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        let run = with_interrupts(py, |_| {
            for (i, &d) in delta.iter().enumerate() {
                if i % 65_536 == 0 {
                    crate::interrupt::poll()?;
                }
                (force[i], slope[i], energy[i]) = self
                    .inner
                    .evaluate_checked(d)
                    .map_err(|e| e.at_batch_index(i))?;
            }
            Ok(())
        })?;
        run.map_err(|e| to_py_err(e, &[n]))?;
        Ok((
            force.into_pyarray(py),
            slope.into_pyarray(py),
            energy.into_pyarray(py),
        ))
    }

    /// (least f', where) over compressions low..=high mm.
    fn least_slope(&self, low: f64, high: f64) -> (f64, f64) {
        self.inner.least_slope(low, high)
    }

    /// Raise unless f' > 0 over low..=high mm.
    fn check_stiffening(&self, low: f64, high: f64) -> PyResult<()> {
        self.inner
            .check_stiffening(low, high)
            .map_err(|e| to_py_err(e, &[]))
    }
}
