//! A stationary linear autoregression per band and dimension, `sum_i φ_i ⊙ x_{t-i}`, fitted once by least squares
//! and held as reflection coefficients, so that it is stable.

use candle_core::{DType, Result, Tensor};

/// `x_t ≈ sum_{i=1..P} φ_i ⊙ x_{t-i}` for `K` bands of `D` dimensions. It is stored as `ρ` (`(K, P, D)`), the
/// reflection coefficients are `tanh ρ` in (-1, 1), and `φ` follows from them by the Levinson step-up recursion:
/// a process driven by bounded noise through any such `φ` stays bounded (its characteristic roots lie inside
/// the unit circle), so samples fed back through it cannot run away, and a deviation from zero (the training
/// mean, in normalised units) decays. `ρ` is data, not a trained weight: it is set by [`Autoregression::fit`]
/// before training and kept in the checkpoint, and no gradient reaches it (trained with the rest of a model,
/// the coefficients move towards a unit root and its samples wander off:
/// docs/notes/2026-12-24-fitted-autoregression.md).
#[derive(Debug, Clone)]
pub struct Autoregression {
    raw: Tensor,
}

/// The largest reflection coefficient a fit keeps: a unit root (a dimension that never moves) becomes a slow
/// decay.
const MAX_REFLECTION: f64 = 0.999;

impl Autoregression {
    /// `P` lags for `k` bands of `d` dimensions, the tensor `autoregression` under `vb`, at zero (no carry)
    /// until [`Autoregression::fit`] sets it.
    pub fn new(k: usize, p: usize, d: usize, vb: candle_nn::VarBuilder<'_>) -> Result<Self> {
        Ok(Autoregression {
            raw: vb.get_with_hints((k, p, d), "autoregression", candle_nn::Init::Const(0.0))?,
        })
    }

    /// Its order `P`.
    pub fn lags(&self) -> usize {
        self.raw.dims()[1]
    }

    /// The coefficients `φ`, `(K, P, D)`, the first lag first.
    pub fn coefficients(&self) -> Result<Tensor> {
        let kappa = self.raw.detach().tanh()?;
        let mut phi: Vec<Tensor> = Vec::new();
        for m in 0..self.lags() {
            let km = kappa.narrow(1, m, 1)?;
            let mut next = Vec::with_capacity(m + 1);
            for i in 0..m {
                next.push((&phi[i] - km.broadcast_mul(&phi[m - 1 - i])?)?);
            }
            next.push(km);
            phi = next;
        }
        Tensor::cat(&phi, 1)
    }

    /// `sum_i φ_i ⊙ lags[i]`, each lag `(K, N, D)` or `(K, T, N, D)` (the first lag first; all `P` given).
    pub fn predict(&self, lags: &[Tensor]) -> Result<Tensor> {
        let phi = self.coefficients()?;
        let rank4 = lags[0].rank() == 4;
        let mut out: Option<Tensor> = None;
        for (i, x) in lags.iter().enumerate().take(self.lags()) {
            let c = phi.narrow(1, i, 1)?;
            let c = if rank4 { c.unsqueeze(1)? } else { c };
            let term = x.broadcast_mul(&c)?;
            out = Some(match out {
                Some(o) => (o + term)?,
                None => term,
            });
        }
        out.ok_or_else(|| candle_core::Error::Msg("an autoregression of no lags".into()))
    }

    /// The lags of every frame of `x` (`(K, T, N, D)`), teacher forcing: lag `i` of frame `t` is frame
    /// `max(t - i, 0)` (a frame before the window's first repeats it), and zeros for frame 0, which has no past.
    pub fn teacher_lags(&self, x: &Tensor) -> Result<Vec<Tensor>> {
        let (k, t, n, d) = x.dims4()?;
        let zero = Tensor::zeros((k, 1, n, d), x.dtype(), x.device())?;
        (1..=self.lags())
            .map(|i| {
                let mut parts = vec![zero.clone()];
                for f in 1..t {
                    parts.push(x.narrow(1, f.saturating_sub(i), 1)?);
                }
                Tensor::cat(&parts, 1)
            })
            .collect()
    }

    /// The tensor `ρ` (`(K, P, D)`, this one's dtype) of the least-squares autoregression of the motion, the sum
    /// of `bands` (`(K, T, N, D)`, the data), over every frame of every window that has `P` frames before it, per
    /// dimension, stepped down to reflection coefficients (each at most [`MAX_REFLECTION`] in size), for the base
    /// band (the first; with one band it is the motion). A band is the motion through a fixed linear filter and a
    /// filter commutes with a linear recursion, so the motion's recursion holds for the base band too, its
    /// innovations filtered; fitted to the base band itself, a signal smoothed twice, least squares finds a near
    /// double unit root that amplifies what a drawn frame adds some 3,700-fold (the motion's fit: about 90-fold),
    /// and samples fed back through it ran away (docs/notes/2026-12-24-fitted-autoregression.md). The texture
    /// bands keep zeros, no autoregression: a texture is a high-pass signal, its own fit's coefficients sum far
    /// below 0 (down to -5 on the CMU textures), so a level it settles at ([`crate::recurrent::Carry::with_level`])
    /// would multiply what a head sets by `1 - sum_i φ_i`, up to 6, and with the motion's recursion a texture's
    /// draws integrate their noise into a low-pass signal; both exploded, and the textures are predicted outright,
    /// as without an autoregression. A ridge of 1e-6 of the regressors' mean energy keeps a dimension that never
    /// moves at zero.
    pub fn fit(&self, bands: &Tensor) -> Result<Tensor> {
        let p = self.lags();
        let (k, t, n, d) = bands.dims4()?;
        let motion = bands.to_dtype(DType::F64)?.sum(0)?.reshape((t, n * d))?.to_vec2::<f64>()?;
        // The base band's coefficients come first in `(K, P, D)`; the textures' stay zero.
        let mut out = vec![0.0; k * p * d];
        for dim in 0..d {
            let mut xtx = vec![0.0; p * p];
            let mut xty = vec![0.0; p];
            for w in 0..n {
                let v = |f: usize| motion[f][w * d + dim];
                for f in p..t {
                    for a in 0..p {
                        xty[a] += v(f - 1 - a) * v(f);
                        for b in 0..p {
                            xtx[a * p + b] += v(f - 1 - a) * v(f - 1 - b);
                        }
                    }
                }
            }
            let ridge = 1e-6 * (0..p).map(|a| xtx[a * p + a]).sum::<f64>() / p as f64 + 1e-300;
            for a in 0..p {
                xtx[a * p + a] += ridge;
            }
            let phi = solve(&mut xtx, &mut xty, p);
            for (i, kappa) in reflections(&phi).into_iter().enumerate() {
                out[i * d + dim] = kappa.clamp(-MAX_REFLECTION, MAX_REFLECTION).atanh();
            }
        }
        Tensor::from_vec(out, (k, p, d), self.raw.device())?.to_dtype(self.raw.dtype())
    }
}

/// The reflection coefficients of the autoregression `phi` (the Levinson step-down recursion); a coefficient
/// of size 1 or more (an unstable `phi`) is kept as it is and the recursion goes on from it clamped.
fn reflections(phi: &[f64]) -> Vec<f64> {
    let p = phi.len();
    let mut a = phi.to_vec();
    let mut kappa = vec![0.0; p];
    for m in (0..p).rev() {
        let km = a[m];
        kappa[m] = km;
        let kc = km.clamp(-MAX_REFLECTION, MAX_REFLECTION);
        let den = 1.0 - kc * kc;
        a = (0..m).map(|i| (a[i] + kc * a[m - 1 - i]) / den).collect();
    }
    kappa
}

/// Solves `a x = b` (`n x n`, row-major) by Gaussian elimination with partial pivoting; both are overwritten. A
/// zero pivot gives a zero unknown.
fn solve(a: &mut [f64], b: &mut [f64], n: usize) -> Vec<f64> {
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
    use candle_core::Device;
    use mosyn_elbo::{ParamStore, SeededRng};

    /// Step-up and step-down are inverse; the fit recovers a known stable AR(2) from its samples, for the base
    /// band only and from the bands' sum; any parameters give a stable recursion.
    #[test]
    fn the_fit_recovers_a_stable_autoregression_and_every_parameter_is_stable() -> Result<()> {
        let dev = Device::Cpu;
        let store = ParamStore::new(0);
        let ar = Autoregression::new(1, 2, 2, store.var_builder(DType::F64, &dev))?;
        let (p1, p2) = (1.6, -0.8); // complex roots of modulus 0.894: a damped oscillation
        let (t, n) = (400, 4);
        let e = SeededRng::new(2).normal_tensor((t * n * 2,), DType::F64, &dev)?.to_vec1::<f64>()?;
        let mut x = vec![0.0; t * n * 2];
        let at = |f: usize, w: usize, d: usize| (f * n + w) * 2 + d;
        for w in 0..n {
            for d in 0..2 {
                for f in 2..t {
                    x[at(f, w, d)] = p1 * x[at(f - 1, w, d)] + p2 * x[at(f - 2, w, d)] + e[at(f, w, d)];
                }
            }
        }
        let bands = Tensor::from_vec(x.clone(), (1, t, n, 2), &dev)?;
        let raw = ar.fit(&bands)?;
        store.get("autoregression").expect("the parameter").set(&raw)?;
        let phi = ar.coefficients()?.flatten_all()?.to_vec1::<f64>()?; // (1, 2, 2): lag-major
        for (got, want) in phi.iter().zip([p1, p1, p2, p2]) {
            assert!((got - want).abs() < 0.05, "{phi:?}");
        }
        // With bands, the base band's autoregression is the motion's (the bands' sum), not its own fit, and the
        // textures (every band after the first) get none.
        let mut smooth = x.clone();
        for w in 0..n {
            for d in 0..2 {
                for f in 1..t - 1 {
                    smooth[at(f, w, d)] = (x[at(f - 1, w, d)] + x[at(f, w, d)] + x[at(f + 1, w, d)]) / 3.0;
                }
            }
        }
        let base = Tensor::from_vec(smooth, (1, t, n, 2), &dev)?;
        let two = Tensor::cat(&[&base, &(&bands - &base)?], 0)?;
        let store2 = ParamStore::new(0);
        let banded = Autoregression::new(2, 2, 2, store2.var_builder(DType::F64, &dev))?.fit(&two)?;
        let gap = |a: &Tensor, b: &Tensor| -> Result<f64> { (a - b)?.abs()?.max_all()?.to_scalar::<f64>() };
        assert!(gap(&banded.get(0)?, &raw.get(0)?)? < 1e-9, "the base band's autoregression is the motion's");
        assert_eq!(banded.get(1)?.abs()?.max_all()?.to_scalar::<f64>()?, 0.0, "a texture's autoregression");
        let own =
            Autoregression::new(1, 2, 2, ParamStore::new(0).var_builder(DType::F64, &dev))?.fit(&base)?;
        assert!(gap(&own.get(0)?, &raw.get(0)?)? > 0.1, "the smoothed band's own fit is another");
        let back = reflections(&[p1, p2]);
        assert!((back[1] - p2).abs() < 1e-12 && (back[0] - p1 / (1.0 - p2)).abs() < 1e-12, "{back:?}");
        // Any parameters: inside the AR(2) stationarity triangle (|φ2| < 1, φ2 ± φ1 < 1).
        for r in [[[2.0f64, -3.0], [-2.0, 0.5]], [[-4.0, 0.1], [3.0, 3.0]]] {
            store.get("autoregression").expect("the parameter").set(&Tensor::new(&[r], &dev)?)?;
            let phi = ar.coefficients()?.flatten_all()?.to_vec1::<f64>()?;
            for d in 0..2 {
                let (a, b) = (phi[d], phi[2 + d]);
                assert!(b.abs() < 1.0 && b + a < 1.0 && b - a < 1.0, "{r:?} dimension {d}: {a} {b}");
            }
        }
        // Teacher forcing's lags: frame 0 has none; lag 2 of frame 1 repeats frame 0.
        let seq = Tensor::arange(1f64, 5.0, &dev)?.reshape((1, 4, 1, 1))?;
        let lags = ar.teacher_lags(&seq)?;
        assert_eq!(lags[0].flatten_all()?.to_vec1::<f64>()?, [0.0, 1.0, 2.0, 3.0]);
        assert_eq!(lags[1].flatten_all()?.to_vec1::<f64>()?, [0.0, 1.0, 1.0, 2.0]);
        Ok(())
    }
}
