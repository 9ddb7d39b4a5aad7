//! The float types that the fused CPU kernels (whole-sequence GRU, fused MLP) run in, and small helpers to see
//! candle storage as ndarray matrices.

use candle_core::{CpuStorage, Result, Tensor};
use ndarray::{ArrayView2, LinalgScalar};

/// The float types the fused kernels run in.
pub(crate) trait Real:
    LinalgScalar + PartialOrd + std::ops::AddAssign + std::ops::MulAssign + Send + Sync + std::fmt::Debug
{
    /// `1 / (1 + exp(-x))`.
    fn sigmoid(self) -> Self;
    /// `tanh`, as `2 sigmoid(2x) - 1`.
    fn tanh(self) -> Self;
    /// The values of a storage of this type.
    fn slice(s: &CpuStorage) -> Option<&[Self]>;
    /// Values as a storage.
    fn storage(v: Vec<Self>) -> CpuStorage;
    /// `exp`.
    fn exp(self) -> Self;
    /// Natural logarithm.
    fn ln(self) -> Self;
    /// From an `f64` constant.
    fn from_f64(v: f64) -> Self;
    /// As `f64` (for accumulation).
    fn to_f64(self) -> f64;
}

impl Real for f32 {
    fn sigmoid(self) -> Self {
        1.0 / (1.0 + (-self).exp())
    }
    fn tanh(self) -> Self {
        // 2 sigmoid(2x) - 1: one exp, faster than libm's tanhf (as in `fast_tanh`).
        2.0 / (1.0 + (-2.0 * self).exp()) - 1.0
    }
    fn slice(s: &CpuStorage) -> Option<&[Self]> {
        if let CpuStorage::F32(v) = s { Some(v) } else { None }
    }
    fn storage(v: Vec<Self>) -> CpuStorage {
        CpuStorage::F32(v)
    }
    fn exp(self) -> Self {
        f32::exp(self)
    }
    fn ln(self) -> Self {
        f32::ln(self)
    }
    fn from_f64(v: f64) -> Self {
        v as f32
    }
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
}

impl Real for f64 {
    fn sigmoid(self) -> Self {
        1.0 / (1.0 + (-self).exp())
    }
    fn tanh(self) -> Self {
        2.0 / (1.0 + (-2.0 * self).exp()) - 1.0
    }
    fn slice(s: &CpuStorage) -> Option<&[Self]> {
        if let CpuStorage::F64(v) = s { Some(v) } else { None }
    }
    fn storage(v: Vec<Self>) -> CpuStorage {
        CpuStorage::F64(v)
    }
    fn exp(self) -> Self {
        f64::exp(self)
    }
    fn ln(self) -> Self {
        f64::ln(self)
    }
    fn from_f64(v: f64) -> Self {
        v
    }
    fn to_f64(self) -> f64 {
        self
    }
}

/// `rows x cols` row-major view of `s`.
pub(crate) fn view<T: Real>(s: &[T], rows: usize, cols: usize) -> ArrayView2<'_, T> {
    ArrayView2::from_shape((rows, cols), s).expect("sizes checked by the caller")
}

/// The contiguous values of a CPU tensor.
pub(crate) fn values<T: Real + candle_core::WithDType>(x: &Tensor) -> Result<Vec<T>> {
    x.flatten_all()?.to_vec1::<T>()
}
