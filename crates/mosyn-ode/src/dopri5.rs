//! Adaptive Dormand–Prince 5(4), step for step as torchdiffeq's `dopri5`: FSAL, Hairer's initial step, RMS error
//! ratio, its step-size controller, and outputs from the 4th-order dense interpolant (never by shortening steps).

use candle_core::{Result, Tensor};

use crate::error::OdeError;
use crate::lincomb::{add_weighted, weighted_sum};
use crate::norm::{Norm, Tolerance, error_ratio, initial_step, next_step, trial_step, values};
use crate::options::{SolveOptions, SolveStats};
use crate::system::System;
use crate::tableau::dopri5::{ALPHA, BETA, C_ERROR, C_MID, ORDER};

/// How many non-finite trial steps in a row (each shrinking the step 5x) before giving up with `NonFinite`.
const NON_FINITE_RETRIES: usize = 10;

/// An accepted step, kept for dense output.
struct Interval {
    s0: f64,
    s1: f64,
    y0: Tensor,
    y1: Tensor,
    /// The seven stage derivatives (`k[0] = f(s0, y0)`, `k[6] = f(s1, y1)`).
    k: Vec<Tensor>,
    /// The midpoint state, computed when an output first needs it.
    y_mid: Option<Tensor>,
}

impl Interval {
    /// The state at solver time `s` in `[s0, s1]` from the quartic through `y0, y_mid, y1` with end slopes
    /// `k[0], k[6]` (torchdiffeq's `_interp_fit` polynomial, written as weights of those five tensors).
    fn at(&mut self, s: f64) -> Result<Tensor> {
        let dt = self.s1 - self.s0;
        if self.y_mid.is_none() {
            let terms: Vec<(f64, &Tensor)> = C_MID.iter().zip(&self.k).map(|(c, k)| (dt * c, k)).collect();
            self.y_mid = Some(add_weighted(&self.y0, &terms)?);
        }
        let y_mid = self.y_mid.as_ref().expect("set above");
        let x = (s - self.s0) / dt;
        let (x2, x3, x4) = (x * x, x * x * x, x * x * x * x);
        let w_y0 = 1.0 - 11.0 * x2 + 18.0 * x3 - 8.0 * x4;
        let w_y1 = -5.0 * x2 + 14.0 * x3 - 8.0 * x4;
        let w_mid = 16.0 * x2 - 32.0 * x3 + 16.0 * x4;
        let w_f0 = dt * (x - 4.0 * x2 + 5.0 * x3 - 2.0 * x4);
        let w_f1 = dt * (x2 - 3.0 * x3 + 2.0 * x4);
        let terms =
            [(w_y0, &self.y0), (w_y1, &self.y1), (w_mid, y_mid), (w_f0, &self.k[0]), (w_f1, &self.k[6])];
        Ok(weighted_sum(&terms)?.unwrap_or_else(|| self.y0.zeros_like().expect("zeros")))
    }
}

/// Solves with dopri5 in solver time `s` (strictly increasing); returns the states at every `s[i]`.
pub(crate) fn solve_dopri5(
    sys: &System<'_>,
    y0: &Tensor,
    s: &[f64],
    opts: &SolveOptions,
    norm: &Norm,
) -> Result<(Vec<Tensor>, SolveStats)> {
    let mut stats = SolveStats::default();
    let mut out = Vec::with_capacity(s.len());
    out.push(y0.clone());
    let f0 = sys.eval(s[0], y0, false)?;
    let (y0v, f0v) = (values(y0)?, values(&f0)?);
    if !f0v.iter().chain(&y0v).all(|v| v.is_finite()) {
        return Err(OdeError::NonFinite { t: sys.time(s[0]) }.into_candle());
    }
    let mut dt = match opts.step_size {
        Some(h) => h,
        None => {
            let tol = Tolerance { rtol: opts.rtol, atol: opts.atol };
            let h0 = trial_step(norm, tol, &y0v, &f0v);
            let y1 = (y0.detach() + f0.detach().affine(h0, 0.0)?)?;
            let f1 = sys.eval(s[0] + h0, &y1, false)?;
            initial_step(norm, tol, &y0v, &f0v, &values(&f1)?, h0, ORDER - 1.0)
        }
    };
    let (mut t0, mut y, mut f, mut yv) = (s[0], y0.clone(), f0, y0v);
    let mut last: Option<Interval> = None;
    let mut non_finite = 0usize;
    let mut saw_non_finite = false;
    let mut attempts = 0usize;
    for &target in &s[1..] {
        while last.as_ref().is_none_or(|iv| target > iv.s1) {
            if !dt.is_finite() || dt <= 0.0 {
                return Err(OdeError::StepSizeTooSmall { t: sys.time(t0), dt }.into_candle());
            }
            if let Some(hi) = opts.max_step {
                dt = dt.min(hi);
            }
            if opts.min_step.is_some_and(|lo| dt < lo) || t0 + dt <= t0 {
                // Shrinking towards a point past which f is NaN is a non-finite failure, not a stiff one.
                let e = if saw_non_finite {
                    OdeError::NonFinite { t: sys.time(t0) }
                } else {
                    OdeError::StepSizeTooSmall { t: sys.time(t0), dt }
                };
                return Err(e.into_candle());
            }
            attempts += 1;
            if attempts > opts.max_steps {
                return Err(
                    OdeError::MaxStepsExceeded { t: sys.time(t0), steps: opts.max_steps }.into_candle()
                );
            }
            let t1 = t0 + dt;
            let mut k: Vec<Tensor> = Vec::with_capacity(7);
            k.push(f.clone());
            let mut yi = y.clone();
            for (&alpha, beta) in ALPHA.iter().zip(BETA.iter()) {
                let ti = if alpha == 1.0 { t1 } else { t0 + alpha * dt };
                let terms: Vec<(f64, &Tensor)> = beta.iter().zip(&k).map(|(b, kj)| (b * dt, kj)).collect();
                yi = add_weighted(&y, &terms)?;
                k.push(sys.eval(ti, &yi, alpha == 1.0)?);
            }
            let y1 = yi;
            let detached: Vec<Tensor> = k.iter().map(Tensor::detach).collect();
            let err_terms: Vec<(f64, &Tensor)> =
                C_ERROR.iter().zip(&detached).map(|(c, kj)| (dt * c, kj)).collect();
            let err = weighted_sum(&err_terms)?.expect("non-zero error weights");
            let y1v = values(&y1)?;
            let ratio = error_ratio(norm, &values(&err)?, &yv, &y1v, opts.rtol, opts.atol);
            if ratio.is_nan() {
                stats.rejected += 1;
                non_finite += 1;
                saw_non_finite = true;
                if non_finite >= NON_FINITE_RETRIES {
                    return Err(OdeError::NonFinite { t: sys.time(t0) }.into_candle());
                }
                dt *= opts.dfactor;
                continue;
            }
            non_finite = 0;
            let accept = ratio <= 1.0;
            if !accept {
                saw_non_finite = false;
            }
            let dt_next = next_step(dt, ratio, opts.safety, opts.ifactor, opts.dfactor, ORDER);
            if accept {
                stats.accepted += 1;
                f = k[6].clone();
                last = Some(Interval { s0: t0, s1: t1, y0: y.clone(), y1: y1.clone(), k, y_mid: None });
                t0 = t1;
                y = y1;
                yv = y1v;
            } else {
                stats.rejected += 1;
            }
            dt = dt_next;
        }
        let iv = last.as_mut().expect("a step was accepted");
        out.push(if target == iv.s1 { iv.y1.clone() } else { iv.at(target)? });
    }
    stats.nfe = sys.nfe();
    Ok((out, stats))
}
