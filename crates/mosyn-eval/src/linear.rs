//! The linear reference predictor: a least-squares autoregression of each joint value on its own past, fitted to
//! the training takes at the models' frame rate, iterated to continue a context.

use std::path::Path;

use ndarray::{Array2, ArrayView2, s};

use crate::EvalError;
use crate::rate::{coarse_horizon, interpolate, subsample_context};

/// The first values of a row that the reference holds at the last context frame: the root's position and
/// orientation (the protocol does not score them).
const ROOT_VALUES: usize = 6;

/// `x_t = sum_{i=1..P} φ_i x_{t-i}` for each varying joint value `x` on its own, in values normalised by the
/// training takes' mean and standard deviation, at `1/q` of the protocol's frame rate. A continuation iterates it
/// from every `q`-th context frame (ending at the last) and interpolates back to the protocol's rate, as
/// `mosyn benchmark` runs a model trained with `--downsample q`; the root and the values that never vary are held
/// at the last context frame.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearReference {
    /// The modelled columns of a row.
    pub columns: Vec<usize>,
    /// Their training mean and standard deviation.
    pub mean: Vec<f64>,
    /// See [`LinearReference::mean`].
    pub std: Vec<f64>,
    /// `φ` per modelled column, the first lag first (`columns x P`).
    pub phi: Array2<f64>,
    /// The frame step `q` it was fitted at.
    pub step: usize,
}

/// How a reference is fitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LinearFit {
    /// The lags `P`.
    pub lags: usize,
    /// The frame step `q` (2: the models' default 30 frames/s on the protocol's 60).
    pub step: usize,
    /// Each equation's window, in frames at the fitted rate (the models' training windows), and their stride.
    pub window: usize,
    /// See [`LinearFit::window`].
    pub stride: usize,
}

impl Default for LinearFit {
    /// 8 lags at 30 frames/s over 32-frame windows every 8 frames: the quick preset's training windows.
    fn default() -> Self {
        LinearFit { lags: 8, step: 2, window: 32, stride: 8 }
    }
}

/// Values that vary less than this over the training takes are held, not modelled.
const CONSTANT: f64 = 1e-6;

impl LinearReference {
    /// Fits `fit` to `takes` (rows at the protocol's rate, all of one width): per column, the least-squares `φ`
    /// over every frame of every window that has `P` frames before it, with a ridge of 1e-6. `None` when no
    /// window fits or the rows are too narrow for the root.
    pub fn fit(takes: &[ArrayView2<'_, f64>], fit: LinearFit) -> Option<LinearReference> {
        let width = takes.first()?.ncols();
        if width <= ROOT_VALUES
            || fit.lags == 0
            || fit.window <= fit.lags
            || takes.iter().any(|t| t.ncols() != width)
        {
            return None;
        }
        let frames: usize = takes.iter().map(|t| t.nrows()).sum();
        let (mut sum, mut sq) = (vec![0.0; width], vec![0.0; width]);
        for t in takes {
            for r in t.rows() {
                for (c, v) in r.iter().enumerate() {
                    sum[c] += v;
                    sq[c] += v * v;
                }
            }
        }
        let n = frames.max(1) as f64;
        let stats: Vec<(usize, f64, f64)> = (ROOT_VALUES..width)
            .map(|c| {
                let m = sum[c] / n;
                (c, m, (sq[c] / n - m * m).max(0.0).sqrt())
            })
            .filter(|&(_, _, sd)| sd > CONSTANT)
            .collect();
        let coarse: Vec<Array2<f64>> =
            takes.iter().map(|t| t.slice(s![..;fit.step.max(1), ..]).to_owned()).collect();
        if !coarse.iter().any(|t| t.nrows() >= fit.window) {
            return None;
        }
        let p = fit.lags;
        let mut phi = Array2::zeros((stats.len(), p));
        for (j, &(c, m, sd)) in stats.iter().enumerate() {
            let (mut xtx, mut xty) = (vec![0.0; p * p], vec![0.0; p]);
            for t in &coarse {
                let z: Vec<f64> = t.column(c).iter().map(|v| (v - m) / sd).collect();
                let mut start = 0;
                while start + fit.window <= z.len() {
                    let w = &z[start..start + fit.window];
                    for f in p..fit.window {
                        for a in 0..p {
                            xty[a] += w[f - 1 - a] * w[f];
                            for b in 0..p {
                                xtx[a * p + b] += w[f - 1 - a] * w[f - 1 - b];
                            }
                        }
                    }
                    start += fit.stride.max(1);
                }
            }
            for a in 0..p {
                xtx[a * p + a] += 1e-6;
            }
            phi.row_mut(j).assign(&ndarray::Array1::from(solve(xtx, xty, p)));
        }
        Some(LinearReference {
            columns: stats.iter().map(|s| s.0).collect(),
            mean: stats.iter().map(|s| s.1).collect(),
            std: stats.iter().map(|s| s.2).collect(),
            phi,
            step: fit.step.max(1),
        })
    }

    /// Fits `fit` to the training takes of a CMU-layout folder (`root/train/<action>/*.txt[.gz]`, every
    /// `downsample`-th stored frame, as the protocol reads the test takes; each take's first frame, the rest pose,
    /// dropped). `Ok(None)` when the folder has no training takes.
    pub fn fit_folder(
        root: &Path,
        downsample: usize,
        fit: LinearFit,
    ) -> Result<Option<LinearReference>, EvalError> {
        let mut files = Vec::new();
        let Ok(actions) = std::fs::read_dir(root.join("train")) else { return Ok(None) };
        for action in actions.flatten() {
            let Ok(entries) = std::fs::read_dir(action.path()) else { continue };
            for e in entries.flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                if name.ends_with(".txt") || name.ends_with(".txt.gz") {
                    files.push(e.path());
                }
            }
        }
        files.sort();
        let takes: Vec<Array2<f64>> = files
            .iter()
            .map(|f| {
                let rows = mosyn_data::read_expmap_text(f)?;
                Ok(rows.slice(s![rows.nrows().min(1)..;downsample.max(1), ..]).to_owned())
            })
            .collect::<Result<_, EvalError>>()?;
        let views: Vec<_> = takes.iter().map(|t| t.view()).collect();
        Ok(LinearReference::fit(&views, fit))
    }

    /// The lags `P`.
    pub fn lags(&self) -> usize {
        self.phi.ncols()
    }

    /// `horizon` frames continuing `context` (`C >= 1` rows at the protocol's rate, of the fitted width).
    pub fn predict(&self, context: ArrayView2<'_, f64>, horizon: usize) -> Array2<f64> {
        let q = self.step;
        let ctx = subsample_context(context, q);
        let last = context.row(context.nrows() - 1).to_vec();
        let steps = coarse_horizon(horizon, q);
        let mut coarse = Array2::from_shape_fn((steps, last.len()), |(_, d)| last[d]);
        for (j, &c) in self.columns.iter().enumerate() {
            let (m, sd) = (self.mean[j], self.std[j]);
            let mut z: Vec<f64> = ctx.column(c).iter().map(|v| (v - m) / sd).collect();
            for k in 0..steps {
                let next: f64 =
                    (0..self.lags()).map(|i| self.phi[[j, i]] * z[z.len().saturating_sub(1 + i)]).sum();
                z.push(next);
                coarse[[k, c]] = next * sd + m;
            }
        }
        interpolate(&last, coarse.view(), q, horizon)
    }
}

/// Solves `a x = b` (`n x n`, row-major) by Gaussian elimination with partial pivoting; a zero pivot gives a zero
/// unknown.
fn solve(mut a: Vec<f64>, mut b: Vec<f64>, n: usize) -> Vec<f64> {
    for col in 0..n {
        let piv =
            (col..n).max_by(|&i, &j| a[i * n + col].abs().total_cmp(&a[j * n + col].abs())).unwrap_or(col);
        if piv != col {
            for c in 0..n {
                a.swap(col * n + c, piv * n + c);
            }
            b.swap(col, piv);
        }
        let d = a[col * n + col];
        if d == 0.0 {
            continue;
        }
        for r in (col + 1)..n {
            let f = a[r * n + col] / d;
            for c in col..n {
                a[r * n + c] -= f * a[col * n + c];
            }
            b[r] -= f * b[col];
        }
    }
    let mut x = vec![0.0; n];
    for r in (0..n).rev() {
        let s: f64 = ((r + 1)..n).map(|c| a[r * n + c] * x[c]).sum();
        let d = a[r * n + r];
        x[r] = if d == 0.0 { 0.0 } else { (b[r] - s) / d };
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rows whose first joint value follows a known stable AR(2) (a damped oscillation) and whose others are
    /// constant: the fit recovers φ and holds the rest; a continuation follows the recursion.
    #[test]
    fn the_fit_recovers_an_autoregression_and_continues_it() {
        let (p1, p2) = (1.6, -0.8);
        let mut state = 12345u64;
        let mut noise = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let mut x = vec![0.0f64; 4000];
        for t in 2..x.len() {
            x[t] = p1 * x[t - 1] + p2 * x[t - 2] + noise();
        }
        let rows = Array2::from_shape_fn((x.len(), 9), |(t, c)| if c == 6 { x[t] } else { 0.5 });
        let fit = LinearFit { lags: 2, step: 1, window: 64, stride: 32 };
        let r = LinearReference::fit(&[rows.view()], fit).expect("a fit");
        assert_eq!(r.columns, [6], "the root and the constant values are held");
        assert!((r.phi[[0, 0]] - p1).abs() < 0.05 && (r.phi[[0, 1]] - p2).abs() < 0.05, "{:?}", r.phi);
        let ctx = rows.slice(s![100..110, ..]);
        let pred = r.predict(ctx, 3);
        let z = |v: f64| (v - r.mean[0]) / r.std[0];
        let (a, b) = (z(ctx[[9, 6]]), z(ctx[[8, 6]]));
        let first = r.phi[[0, 0]] * a + r.phi[[0, 1]] * b;
        assert!((pred[[0, 6]] - (first * r.std[0] + r.mean[0])).abs() < 1e-9);
        assert!(pred.column(7).iter().all(|&v| v == 0.5) && pred.column(0).iter().all(|&v| v == 0.5));
        // Too narrow, or no window long enough: no fit.
        assert!(LinearReference::fit(&[rows.slice(s![..10, ..])], fit).is_none());
        assert!(LinearReference::fit(&[rows.slice(s![.., ..6])], fit).is_none());
    }
}
