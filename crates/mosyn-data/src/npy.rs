//! `.npy` matrices in and out (float64; float32 is read too), with errors that name the file.

use std::path::Path;

use ndarray::{Array2, Array3, ArrayD, Ix2};
use ndarray_npy::{ReadNpyExt, WriteNpyExt};

use crate::atomic::write_atomic;
use crate::error::{Error, Result};

fn read_any(path: &Path) -> Result<ArrayD<f64>> {
    let open = || std::fs::File::open(path).map_err(|e| Error::io(path, e));
    match ArrayD::<f64>::read_npy(open()?) {
        Ok(a) => Ok(a),
        Err(first) => match ArrayD::<f32>::read_npy(open()?) {
            Ok(a) => Ok(a.mapv(f64::from)),
            Err(_) => Err(Error::invalid(path, format!("not a float64/float32 .npy array: {first}"))),
        },
    }
}

/// Reads a 2-d (frames x dims) float array; NaN or infinity is an error naming the row and column.
pub fn read_matrix(path: &Path) -> Result<Array2<f64>> {
    let a = read_any(path)?;
    let shape = a.shape().to_vec();
    let m = a.into_dimensionality::<Ix2>().map_err(|_| {
        Error::invalid(path, format!("expected a 2-d array (frames x dims), found shape {shape:?}"))
    })?;
    if let Some(((r, c), _)) = m.indexed_iter().find(|(_, v)| !v.is_finite()) {
        return Err(Error::invalid(path, format!("row {r}, column {c}: value is not finite")));
    }
    Ok(m)
}

/// Reads a 3-d float array (such as the `(K, T, D)` bands `mosyn decompose` writes).
pub fn read_array3(path: &Path) -> Result<Array3<f64>> {
    let a = read_any(path)?;
    let shape = a.shape().to_vec();
    a.into_dimensionality::<ndarray::Ix3>()
        .map_err(|_| Error::invalid(path, format!("expected a 3-d array, found shape {shape:?}")))
}

/// Writes a float64 2-d array atomically.
pub fn write_matrix(path: &Path, a: &Array2<f64>) -> Result<()> {
    write_atomic(path, |w| a.write_npy(w).map_err(std::io::Error::other))
}

/// Writes a float64 3-d array atomically.
pub fn write_array3(path: &Path, a: &Array3<f64>) -> Result<()> {
    write_atomic(path, |w| a.write_npy(w).map_err(std::io::Error::other))
}
