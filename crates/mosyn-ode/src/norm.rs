//! Error norms and the step-size rules of torchdiffeq: RMS error ratio, Hairer's initial step, the controller.

use candle_core::{DType, Result, Tensor};

/// A tensor's elements as f64 (f32 states are widened).
pub(crate) fn values(t: &Tensor) -> Result<Vec<f64>> {
    let flat = t.flatten_all()?;
    match flat.dtype() {
        DType::F64 => flat.to_vec1::<f64>(),
        _ => flat.to_dtype(DType::F64)?.to_vec1::<f64>(),
    }
}

/// True when every element of `t` is finite (one reduction: NaN and infinities survive a sum).
pub(crate) fn all_finite(t: &Tensor) -> Result<bool> {
    Ok(t.sum_all()?.to_dtype(DType::F64)?.to_scalar::<f64>()?.is_finite())
}

/// How the error of a (possibly grouped) state is measured: RMS over all elements, or the largest RMS over
/// groups of elements (torchdiffeq's "mixed" norm for tuple states; the adjoint uses it), optionally ignoring
/// groups (a "seminorm").
#[derive(Debug, Clone, PartialEq, Default)]
pub(crate) enum Norm {
    /// RMS over all elements.
    #[default]
    Rms,
    /// `max` over `(start, len)` groups of the RMS within the group.
    Groups(Vec<(usize, usize)>),
}

impl Norm {
    /// The norm of `v`.
    pub(crate) fn of(&self, v: &[f64]) -> f64 {
        let rms = |s: &[f64]| {
            if s.is_empty() { 0.0 } else { (s.iter().map(|x| x * x).sum::<f64>() / s.len() as f64).sqrt() }
        };
        match self {
            Norm::Rms => rms(v),
            Norm::Groups(g) => g.iter().map(|&(a, n)| rms(&v[a..a + n])).fold(0.0, f64::max),
        }
    }
}

/// `norm(err / (atol + rtol max(|y0|, |y1|)))`; `NaN` when anything is non-finite.
pub(crate) fn error_ratio(norm: &Norm, err: &[f64], y0: &[f64], y1: &[f64], rtol: f64, atol: f64) -> f64 {
    let scaled: Vec<f64> =
        err.iter().zip(y0).zip(y1).map(|((e, a), b)| e / (atol + rtol * a.abs().max(b.abs()))).collect();
    let r = norm.of(&scaled);
    if r.is_finite() && y1.iter().all(|v| v.is_finite()) { r } else { f64::NAN }
}

/// torchdiffeq's `_optimal_step_size`: `dt min(ifactor, max(safety / ratio^(1/order), dfactor))`, where the step
/// never shrinks after an accepted step (`ratio < 1`), and grows by `ifactor` when the error is exactly 0.
pub(crate) fn next_step(dt: f64, ratio: f64, safety: f64, ifactor: f64, dfactor: f64, order: f64) -> f64 {
    if ratio == 0.0 {
        return dt * ifactor;
    }
    let dfactor = if ratio < 1.0 { 1.0 } else { dfactor };
    let factor = ifactor.min((safety / ratio.powf(1.0 / order)).max(dfactor));
    dt * factor
}

/// Hairer, Nørsett & Wanner (Sec. II.4) initial step as torchdiffeq selects it, for a method of `order`
/// (torchdiffeq passes 4 for dopri5). `f1` is `f(t0 + h0, y0 + h0 f0)`; `h0` comes from [`trial_step`].
pub(crate) fn initial_step(
    norm: &Norm,
    tol: Tolerance,
    y0: &[f64],
    f0: &[f64],
    f1: &[f64],
    h0: f64,
    order: f64,
) -> f64 {
    let d1 = norm.of(&tol.scaled(f0, y0));
    let diff: Vec<f64> = f1.iter().zip(f0).map(|(a, b)| a - b).collect();
    let d2 = norm.of(&tol.scaled(&diff, y0)) / h0;
    let h1 = if d1 <= 1e-15 && d2 <= 1e-15 {
        (h0 * 1e-3).max(1e-6)
    } else {
        (0.01 / d1.max(d2)).powf(1.0 / (order + 1.0))
    };
    (100.0 * h0).min(h1)
}

/// Relative and absolute tolerance.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Tolerance {
    pub rtol: f64,
    pub atol: f64,
}

impl Tolerance {
    /// `v / (atol + |y0| rtol)`, elementwise.
    fn scaled(self, v: &[f64], y0: &[f64]) -> Vec<f64> {
        v.iter().zip(y0).map(|(x, y)| x / (self.atol + y.abs() * self.rtol)).collect()
    }
}

/// The trial step `h0` of the initial-step selection: `0.01 d0 / d1`, or `1e-6` when either norm is tiny.
pub(crate) fn trial_step(norm: &Norm, tol: Tolerance, y0: &[f64], f0: &[f64]) -> f64 {
    let d0 = norm.of(&tol.scaled(y0, y0));
    let d1 = norm.of(&tol.scaled(f0, y0));
    if d0 < 1e-5 || d1 < 1e-5 { 1e-6 } else { (0.01 * d0 / d1).abs() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn controller_matches_torchdiffeq_rules() {
        // Accepted (ratio < 1): never shrinks; ratio 0: x10; rejected: at most x0.2.
        assert_eq!(next_step(1.0, 0.0, 0.9, 10.0, 0.2, 5.0), 10.0);
        assert_eq!(next_step(1.0, 0.99, 0.9, 10.0, 0.2, 5.0), 1.0);
        assert!((next_step(1.0, 0.01, 0.9, 10.0, 0.2, 5.0) - 0.9 * 100f64.powf(0.2)).abs() < 1e-15);
        assert_eq!(next_step(1.0, 1e9, 0.9, 10.0, 0.2, 5.0), 0.2);
        assert_eq!(next_step(1.0, 1e-30, 0.9, 10.0, 0.2, 5.0), 10.0);
        let g = Norm::Groups(vec![(0, 2), (2, 1)]);
        assert!((g.of(&[3.0, 4.0, 1.0]) - (12.5f64).sqrt()).abs() < 1e-15);
    }
}
