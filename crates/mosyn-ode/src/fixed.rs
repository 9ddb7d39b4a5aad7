//! Fixed-step explicit Runge–Kutta (Euler, midpoint, classic RK4) on a grid, outputs by linear interpolation —
//! torchdiffeq's fixed-grid behaviour.

use candle_core::{Result, Tensor};

use crate::error::OdeError;
use crate::lincomb::add_weighted;
use crate::options::SolveOptions;
use crate::system::System;
use crate::tableau::Tableau;

/// The step grid in solver time: the output times themselves, or `s0, s0 + h, ...` with the last point moved to
/// the final output time (torchdiffeq's `_grid_constructor_from_step_size`).
fn grid(s: &[f64], step: Option<f64>, max_steps: usize) -> Result<Vec<f64>> {
    let Some(h) = step else { return Ok(s.to_vec()) };
    let (start, end) = (s[0], s[s.len() - 1]);
    let n = ((end - start) / h + 1.0).ceil();
    if !n.is_finite() || n > (max_steps + 1) as f64 {
        return Err(OdeError::MaxStepsExceeded { t: start, steps: max_steps }.into_candle());
    }
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let n = n as usize;
    let mut g: Vec<f64> = (0..n).map(|i| i as f64 * h + start).collect();
    *g.last_mut().expect("n >= 1") = end;
    Ok(g)
}

/// One step of `tab` from `(s0, y0)` with step `h`; returns `y1`.
fn rk_step(sys: &System<'_>, tab: &Tableau, s0: f64, y0: &Tensor, h: f64) -> Result<Tensor> {
    let mut k: Vec<Tensor> = Vec::with_capacity(tab.b.len());
    for (i, row) in tab.a.iter().enumerate() {
        let terms: Vec<(f64, &Tensor)> = row.iter().zip(&k).map(|(a, kj)| (a * h, kj)).collect();
        let yi = add_weighted(y0, &terms)?;
        k.push(sys.eval(s0 + tab.c[i] * h, &yi, false)?);
    }
    let terms: Vec<(f64, &Tensor)> = tab.b.iter().zip(&k).map(|(b, kj)| (b * h, kj)).collect();
    add_weighted(y0, &terms)
}

/// Solves on the grid; returns the states at the output times `s` (solver time) and the number of steps.
pub(crate) fn solve_fixed(
    sys: &System<'_>,
    tab: &Tableau,
    y0: &Tensor,
    s: &[f64],
    opts: &SolveOptions,
) -> Result<(Vec<Tensor>, usize)> {
    let g = grid(s, opts.step_size, opts.max_steps)?;
    let mut out = Vec::with_capacity(s.len());
    out.push(y0.clone());
    let mut j = 1;
    let mut y = y0.clone();
    for w in g.windows(2) {
        let (s0, s1) = (w[0], w[1]);
        let y1 = rk_step(sys, tab, s0, &y, s1 - s0)?;
        if !crate::norm::all_finite(&y1)? {
            return Err(OdeError::NonFinite { t: sys.time(s0) }.into_candle());
        }
        while j < s.len() && s1 >= s[j] {
            let t = s[j];
            out.push(if t == s0 {
                y.clone()
            } else if t == s1 {
                y1.clone()
            } else {
                // torchdiffeq's linear interpolation: y0 + slope (y1 - y0).
                let x = (t - s0) / (s1 - s0);
                ((&y1 - &y)?.affine(x, 0.0)? + &y)?
            });
            j += 1;
        }
        y = y1;
    }
    Ok((out, g.len() - 1))
}
