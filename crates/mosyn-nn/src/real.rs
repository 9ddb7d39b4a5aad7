//! `Real`: the float types that the fused CPU kernels (whole-sequence GRU, fused MLP) run in, f32 and f64.

use candle_core::CpuStorage;
use ndarray::{ArrayView2, ArrayViewMut2, LinalgScalar};

use crate::fast_math::{exp_f32, ln_f32};

/// The float types the fused kernels run in.
pub trait Real:
    LinalgScalar + PartialOrd + std::ops::AddAssign + std::ops::MulAssign + Send + Sync + std::fmt::Debug
{
    /// `1 / (1 + exp(-x))`.
    #[inline]
    fn sigmoid(self) -> Self {
        Self::one() / (Self::one() + (Self::zero() - self).exp())
    }
    /// `tanh` as `2 sigmoid(2x) - 1`: one `exp`, faster than libm's `tanh` (as in `fast_tanh`).
    #[inline]
    fn tanh(self) -> Self {
        let two = Self::one() + Self::one();
        two / (Self::one() + (Self::zero() - two * self).exp()) - Self::one()
    }
    /// The values of a storage of this type.
    fn slice(s: &CpuStorage) -> Option<&[Self]>;
    /// Values as a storage.
    fn storage(v: Vec<Self>) -> CpuStorage;
    /// `exp`.
    fn exp(self) -> Self;
    /// Natural logarithm.
    fn ln(self) -> Self;
    /// Square root.
    fn sqrt(self) -> Self;
    /// From an `f64` constant.
    fn from_f64(v: f64) -> Self;
    /// As `f64` (for accumulation).
    fn to_f64(self) -> f64;
    /// `c = alpha a b + beta c`.
    fn gemm(
        alpha: Self,
        a: &ArrayView2<'_, Self>,
        b: &ArrayView2<'_, Self>,
        beta: Self,
        c: &mut ArrayViewMut2<'_, Self>,
    );
}

/// `slice` and `storage` for the `CpuStorage` variant of a float type.
macro_rules! storage_fns {
    ($variant:ident) => {
        #[inline]
        fn slice(s: &CpuStorage) -> Option<&[Self]> {
            if let CpuStorage::$variant(v) = s { Some(v) } else { None }
        }
        #[inline]
        fn storage(v: Vec<Self>) -> CpuStorage {
            CpuStorage::$variant(v)
        }
    };
}

impl Real for f32 {
    storage_fns!(F32);
    #[inline]
    fn exp(self) -> Self {
        exp_f32(self)
    }
    #[inline]
    fn ln(self) -> Self {
        ln_f32(self)
    }
    #[inline]
    fn sqrt(self) -> Self {
        f32::sqrt(self)
    }
    #[inline]
    fn from_f64(v: f64) -> Self {
        v as f32
    }
    #[inline]
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
    #[inline]
    fn gemm(
        alpha: Self,
        a: &ArrayView2<'_, Self>,
        b: &ArrayView2<'_, Self>,
        beta: Self,
        c: &mut ArrayViewMut2<'_, Self>,
    ) {
        crate::gemm::gemm_f32(alpha, a, b, beta, c);
    }
}

impl Real for f64 {
    storage_fns!(F64);
    #[inline]
    fn exp(self) -> Self {
        f64::exp(self)
    }
    #[inline]
    fn ln(self) -> Self {
        f64::ln(self)
    }
    #[inline]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline]
    fn from_f64(v: f64) -> Self {
        v
    }
    #[inline]
    fn to_f64(self) -> f64 {
        self
    }
    #[inline]
    fn gemm(
        alpha: Self,
        a: &ArrayView2<'_, Self>,
        b: &ArrayView2<'_, Self>,
        beta: Self,
        c: &mut ArrayViewMut2<'_, Self>,
    ) {
        ndarray::linalg::general_mat_mul(alpha, a, b, beta, c);
    }
}
