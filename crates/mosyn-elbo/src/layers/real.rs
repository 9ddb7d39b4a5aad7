//! The float types that the fused CPU kernels (whole-sequence GRU, fused MLP) run in, and small helpers to see
//! candle storage as ndarray matrices.

use crate::ElboError;
use candle_core::{CpuStorage, Layout, Result, Tensor};
use ndarray::{ArrayView2, ArrayViewMut2, LinalgScalar};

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

/// `e^x` in f32 without branches (so loops over it vectorise): Cody–Waite range reduction to
/// `x = n ln 2 + r`, `|r| <= ln 2 / 2`, Cephes' degree-6 polynomial for `e^r`, and `2^n` from the exponent
/// bits. Within 2 ulp of libm's `expf` on `[-87, 88]`; clamped outside (0 and `e^88` limits).
#[inline]
pub(crate) fn exp_f32(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    let x = x.clamp(-87.0, 88.0);
    // Round to nearest by the 1.5 * 2^23 trick (|x log2 e| < 2^22).
    let n = (x * LOG2E + 12_582_912.0) - 12_582_912.0;
    let r = x - n * LN2_HI - n * LN2_LO;
    let mut p = 1.987_569_1e-4_f32;
    p = p * r + 1.398_199_9e-3;
    p = p * r + 8.333_452e-3;
    p = p * r + 4.166_579_6e-2;
    p = p * r + 1.666_666_5e-1;
    p = p * r + 5e-1;
    let e = p * r * r + r + 1.0;
    // n is in [-126, 127]: a normal power of two.
    f32::from_bits(((n as i32 + 127) as u32) << 23) * e
}

/// `ln x` in f32 without branches, for positive normal `x`: `x = 2^e m` with `m` in `[sqrt(1/2), sqrt(2))`, then
/// `ln m = 2 atanh(s)`, `s = (m - 1) / (m + 1)`, `|s| <= 0.172`, by its odd series to `s^9`. Within 2.5e-7
/// relative of libm's `logf` (absolute 1e-7 near `x = 1`).
#[inline]
pub(crate) fn ln_f32(x: f32) -> f32 {
    let bits = x.to_bits();
    // Exponent and mantissa, shifted so the mantissa lands in [sqrt(1/2), sqrt(2)).
    let shifted = bits.wrapping_sub(0x3f35_04f3);
    let e = (shifted as i32 >> 23) as f32;
    let m = f32::from_bits((shifted & 0x007f_ffff).wrapping_add(0x3f35_04f3));
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    let p = s2 * (1.0 / 3.0 + s2 * (1.0 / 5.0 + s2 * (1.0 / 7.0 + s2 * (1.0 / 9.0))));
    e * std::f32::consts::LN_2 + 2.0 * (s + s * p)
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
        super::gemm::gemm_f32(alpha, a, b, beta, c);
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

/// `ln(1 + e^r)`, stably (`max(r, 0) + ln(1 + e^{-|r|})`).
pub fn softplus<T: Real>(r: T) -> T {
    let zero = T::zero();
    let (a, neg_abs) = if r > zero { (r, zero - r) } else { (zero, r) };
    a + (T::one() + neg_abs.exp()).ln()
}

/// `(softplus(r), sigmoid(r))` from one `exp` and one `ln` (the sigmoid is softplus's derivative).
pub fn softplus_sigmoid<T: Real>(r: T) -> (T, T) {
    let (zero, one) = (T::zero(), T::one());
    let (a, neg_abs) = if r > zero { (r, zero - r) } else { (zero, r) };
    let e = neg_abs.exp();
    let inv = one / (one + e);
    (a + (one + e).ln(), if r > zero { inv } else { e * inv })
}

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

/// The GRU update of one row, as separate elementwise passes over contiguous slices (so the gates' `exp`
/// vectorises): from input gates `gi` and hidden gates `gh` (`3H` each, gates r, z, n), the hidden biases
/// `bh` (`3H`) and the previous state `hp` (`H`), writes `r`, `u` (the update gate), `ghn = gh_n + bh_n`, `n`
/// and the new state `h` (`H` each).
#[allow(clippy::too_many_arguments)]
pub fn gru_row<T: Real>(
    gi: &[T],
    gh: &[T],
    bh: &[T],
    hp: &[T],
    r: &mut [T],
    u: &mut [T],
    ghn: &mut [T],
    n: &mut [T],
    h: &mut [T],
) {
    let w = hp.len();
    let (gi_r, gi_u, gi_n) = (&gi[..w], &gi[w..2 * w], &gi[2 * w..3 * w]);
    let (gh_r, gh_u, gh_n) = (&gh[..w], &gh[w..2 * w], &gh[2 * w..3 * w]);
    let (b_r, b_u, b_n) = (&bh[..w], &bh[w..2 * w], &bh[2 * w..3 * w]);
    for (((o, a), b), c) in r.iter_mut().zip(gi_r).zip(gh_r).zip(b_r) {
        *o = (*a + *b + *c).sigmoid();
    }
    for (((o, a), b), c) in u.iter_mut().zip(gi_u).zip(gh_u).zip(b_u) {
        *o = (*a + *b + *c).sigmoid();
    }
    for ((o, b), c) in ghn.iter_mut().zip(gh_n).zip(b_n) {
        *o = *b + *c;
    }
    for (((o, a), rv), g) in n.iter_mut().zip(gi_n).zip(r.iter()).zip(ghn.iter()) {
        *o = (*a + *rv * *g).tanh();
    }
    for (((o, nv), uv), p) in h.iter_mut().zip(n.iter()).zip(u.iter()).zip(hp) {
        *o = *nv + *uv * (*p - *nv);
    }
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
        return Err(ElboError::dtype(
            format!("{op}: {what}"),
            candle_core::backend::BackendStorage::dtype(s),
        ));
    };
    match l.contiguous_offsets() {
        Some((a, b)) if len.is_none_or(|n| b - a == n) => Ok(&v[a..b]),
        _ => Err(ElboError::shape(op, format!("{what} not contiguous or of the wrong size"))),
    }
}

/// The contiguous values of a CPU tensor.
pub fn values<T: Real + candle_core::WithDType>(x: &Tensor) -> Result<Vec<T>> {
    x.flatten_all()?.to_vec1::<T>()
}

#[cfg(test)]
mod tests {
    use super::{exp_f32, ln_f32};

    #[test]
    fn the_fast_ln_matches_libm() {
        let mut worst = 0.0f64;
        let mut x = 1e-30f32;
        while x < 1e30 {
            let (a, b) = (ln_f32(x), x.ln());
            worst = worst.max(((a - b).abs() / b.abs().max(1.0)) as f64);
            x *= 1.000_73;
        }
        assert!(worst < 2.5e-7, "error {worst}");
        assert_eq!(ln_f32(1.0), 0.0);
    }

    #[test]
    fn the_fast_exp_is_within_two_ulp_of_libm() {
        let mut worst = 0.0f64;
        let mut x = -87.0f32;
        while x < 88.0 {
            let (a, b) = (exp_f32(x), x.exp());
            worst = worst.max(((a - b) / b).abs() as f64);
            x += 0.001_37;
        }
        assert!(worst < 2.5e-7, "relative error {worst}");
        assert!(exp_f32(-200.0) < 1e-37 && exp_f32(200.0).is_finite() && exp_f32(0.0) == 1.0);
    }
}
