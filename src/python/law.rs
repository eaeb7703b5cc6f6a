//! `SpringLawCore`: a spring law evaluated over NumPy arrays.

use numpy::{IntoPyArray, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;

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

    /// At each compression (mm), a dict of flat arrays: `force` `f`, `slope` `f'` and
    /// `energy` `W`.
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        delta: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyDict>> {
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
        let answer = PyDict::new(py);
        answer.set_item("force", force.into_pyarray(py))?;
        answer.set_item("slope", slope.into_pyarray(py))?;
        answer.set_item("energy", energy.into_pyarray(py))?;
        Ok(answer)
    }

    /// The least `f'` over compressions low..=high mm and where: a dict of `slope` and `at`
    /// (mm).
    fn least_slope<'py>(
        &self,
        py: Python<'py>,
        low: f64,
        high: f64,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (slope, at) = self.inner.least_slope(low, high);
        let answer = PyDict::new(py);
        answer.set_item("slope", slope)?;
        answer.set_item("at", at)?;
        Ok(answer)
    }

    /// Raise unless f' > 0 over low..=high mm.
    fn check_stiffening(&self, low: f64, high: f64) -> PyResult<()> {
        self.inner
            .check_stiffening(low, high)
            .map_err(|e| to_py_err(e, &[]))
    }
}
