//! Memory asked for before it is used: a request this machine cannot serve is
//! [`Error::OutOfMemory`], never an abort (the batch driver's outputs and the Hessian's dense
//! working matrices grow with the square of an arm's size).

use nalgebra::DMatrix;

use crate::error::{Error, Result};

/// `len` copies of `value`, or [`Error::OutOfMemory`] (never an abort).
pub(crate) fn try_filled<T: Clone>(len: usize, value: T) -> Result<Vec<T>> {
    let mut buffer = Vec::new();
    buffer
        .try_reserve_exact(len)
        .map_err(|_| Error::OutOfMemory {
            bytes: len.saturating_mul(std::mem::size_of::<T>()),
        })?;
    buffer.resize(len, value);
    Ok(buffer)
}

/// A zeroed `rows x cols` matrix, or [`Error::OutOfMemory`] instead of an abort.
pub(crate) fn try_matrix(rows: usize, cols: usize) -> Result<DMatrix<f64>> {
    let values = try_filled(rows.saturating_mul(cols), 0.0)?;
    Ok(DMatrix::from_vec(rows, cols, values))
}
