//! Branch-free `exp` and `ln` in f32 (so loops over them vectorise), and the softplus built on a float type's.

use crate::real::Real;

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
