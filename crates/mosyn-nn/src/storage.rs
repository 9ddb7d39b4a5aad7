//! Candle storage seen as slices and ndarray matrices: a custom op's input as contiguous values, row-major
//! views and transposed copies.

use crate::NnError;
use candle_core::{CpuStorage, Layout, Result, Tensor};
use ndarray::ArrayView2;

use crate::real::Real;

/// `rows x cols` row-major view of `s`.
pub fn view<T: Real>(s: &[T], rows: usize, cols: usize) -> ArrayView2<'_, T> {
    ArrayView2::from_shape((rows, cols), s).expect("sizes checked by the caller")
}

/// `w` (`rows x cols`, row-major) transposed, row-major: products with `W^T` then read B by rows, with no copy
/// per call.
pub fn transposed<T: Real>(w: &[T], rows: usize, cols: usize) -> Vec<T> {
    let mut out = vec![T::zero(); rows * cols];
    for r in 0..rows {
        for c in 0..cols {
            out[c * rows + r] = w[r * cols + c];
        }
    }
    out
}

/// A custom op's input as contiguous `T` values: the storage must hold `T` and be contiguous, with `len`
/// elements when given; `op` and `what` name the op and the input in the error.
pub fn storage_slice<'a, T: Real>(
    s: &'a CpuStorage,
    l: &Layout,
    len: Option<usize>,
    op: &str,
    what: &str,
) -> Result<&'a [T]> {
    let Some(v) = T::slice(s) else {
        return Err(NnError::dtype(format!("{op}: {what}"), candle_core::backend::BackendStorage::dtype(s)));
    };
    match l.contiguous_offsets() {
        Some((a, b)) if len.is_none_or(|n| b - a == n) => Ok(&v[a..b]),
        _ => Err(NnError::shape(op, format!("{what} not contiguous or of the wrong size"))),
    }
}

/// The contiguous values of a CPU tensor.
pub fn values<T: Real + candle_core::WithDType>(x: &Tensor) -> Result<Vec<T>> {
    x.flatten_all()?.to_vec1::<T>()
}
