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
///
/// With innovations ([`Autoregression::with_innovations`]) the base band's recursion has a second factor: what
/// the motion's recursion leaves of the base band, `u_t = x_t - sum_i φ_i ⊙ x_{t-i}`, follows its own stationary
/// autoregression `u_t ≈ sum_j θ_j ⊙ u_{t-j}`, and the two make one recursion of `P + Q` lags whose polynomial is
/// the product of theirs (stable, as each factor is).
#[derive(Debug, Clone)]
pub struct Autoregression {
    raw: Tensor,
    innovations: Option<Tensor>,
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
            innovations: None,
        })
    }

    /// This autoregression with a second factor of `q` lags on the base band's innovations, the tensor
    /// `innovation_autoregression` (`(K, Q, D)`, reflection coefficients as for `ρ`) under `vb`, at zero (no
    /// effect) until [`Autoregression::fit_innovations`] sets it; `q` = 0: as it is.
    pub fn with_innovations(self, q: usize, vb: candle_nn::VarBuilder<'_>) -> Result<Self> {
        if q == 0 {
            return Ok(self);
        }
        let (k, _, d) = self.raw.dims3()?;
        let raw = vb.get_with_hints((k, q, d), "innovation_autoregression", candle_nn::Init::Const(0.0))?;
        Ok(Autoregression { innovations: Some(raw), ..self })
    }

    /// Its order `P`: how many past frames the motion's recursion reads.
    pub fn lags(&self) -> usize {
        self.raw.dims()[1]
    }

    /// The innovations' order `Q` (0: none).
    pub fn innovation_lags(&self) -> usize {
        self.innovations.as_ref().map_or(0, |t| t.dims()[1])
    }

    /// The motion's coefficients `φ`, `(K, P, D)`, the first lag first.
    pub fn coefficients(&self) -> Result<Tensor> {
        step_up(&self.raw)
    }

    /// The recursion's gain at zero frequency, inverted: `1 - sum_i φ_i`, times `1 - sum_j θ_j` with
    /// innovations (the whole recursion's polynomial is the product of the two), `(K, 1, D)`. A level scaled by
    /// it is where the frames settle ([`crate::recurrent::Carry::with_level`]).
    pub fn level_gain(&self) -> Result<Tensor> {
        let one_less = |c: Tensor| c.sum_keepdim(1)?.affine(-1.0, 1.0);
        let gain = one_less(self.coefficients()?)?;
        match &self.innovations {
            Some(inner) => gain * one_less(step_up(inner)?)?,
            None => Ok(gain),
        }
    }

    /// The motion's recursion, `sum_i φ_i ⊙ lags[i]`, each lag `(K, N, D)` or `(K, T, N, D)` (the first lag
    /// first; all `P` given).
    pub fn predict(&self, lags: &[Tensor]) -> Result<Tensor> {
        weighted(&self.coefficients()?, lags)
    }

    /// The innovations' recursion, `sum_j θ_j ⊙ innovations[j]` (the latest first, each `(K, N, D)` or `(K, T,
    /// N, D)`; fewer than `Q` given: the rest are zero); `None` without innovations or with none given.
    pub fn predict_innovations(&self, innovations: &[Tensor]) -> Result<Option<Tensor>> {
        let Some(inner) = &self.innovations else { return Ok(None) };
        if innovations.is_empty() {
            return Ok(None);
        }
        let q = innovations.len().min(inner.dims()[1]);
        weighted(&step_up(inner)?.narrow(1, 0, q)?, &innovations[..q]).map(Some)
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

    /// Teacher forcing's whole offset of every frame of `x` (`(K, T, N, D)`): the motion's recursion on
    /// [`Autoregression::teacher_lags`], plus with innovations their recursion on the innovations `u_t = x_t -
    /// sum_i φ_i ⊙ x_{t-i}` of the frames before (`u_0 = 0`: the first frame has no past; none before it), as
    /// ancestral sampling keeps them ([`crate::recurrent::Ancestral`]).
    pub fn teacher_offset(&self, x: &Tensor) -> Result<Tensor> {
        let motion = self.predict(&self.teacher_lags(x)?)?;
        let q = self.innovation_lags();
        if q == 0 {
            return Ok(motion);
        }
        let (k, t, n, d) = x.dims4()?;
        let zero = Tensor::zeros((k, 1, n, d), x.dtype(), x.device())?;
        let u = (x - &motion)?;
        let u = Tensor::cat(&[&zero, &u.narrow(1, 1, t - 1)?], 1)?;
        let lagged: Vec<Tensor> = (1..=q)
            .map(|j| {
                let pad = Tensor::zeros((k, j.min(t), n, d), x.dtype(), x.device())?;
                match t > j {
                    true => Tensor::cat(&[&pad, &u.narrow(1, 0, t - j)?], 1),
                    false => Ok(pad),
                }
            })
            .collect::<Result<_>>()?;
        match self.predict_innovations(&lagged)? {
            Some(o) => motion + o,
            None => Ok(motion),
        }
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
        let p = self.raw.dims()[1];
        let (k, t, n, d) = bands.dims4()?;
        let motion = bands.to_dtype(DType::F64)?.sum(0)?.reshape((t, n * d))?.to_vec2::<f64>()?;
        // The base band's coefficients come first in `(K, P, D)`; the textures' stay zero.
        let mut out = vec![0.0; k * p * d];
        for dim in 0..d {
            let kappa = fit_reflections(|w, f| motion[f][w * d + dim], n, p..t, p);
            for (i, r) in kappa.into_iter().enumerate() {
                out[i * d + dim] = r;
            }
        }
        Tensor::from_vec(out, (k, p, d), self.raw.device())?.to_dtype(self.raw.dtype())
    }

    /// The tensor `innovation_autoregression` (`(K, Q, D)`, this one's dtype) of the least-squares
    /// autoregression of the base band's innovations, `u_t = x_t - sum_i φ_i ⊙ x_{t-i}` (`x` the first band of
    /// `bands`, `(K, T, N, D)`, the data; `φ` the motion's, [`Autoregression::fit`], already set), per
    /// dimension, stepped down to reflection coefficients; the textures' stay zero; `None` without innovations.
    /// The base band is the motion through the band's low-pass filter, so its innovations are the motion's
    /// filtered: not white, but smooth (lag-1 correlation about 0.8 on the CMU takes with 3 bands). Drawn white,
    /// as a per-frame Gaussian draws them, the base band's samples move in steps rougher than the data's; this
    /// factor predicts the smooth part, and the heads' variances learn what is left.
    pub fn fit_innovations(&self, bands: &Tensor) -> Result<Option<Tensor>> {
        let Some(inner) = &self.innovations else { return Ok(None) };
        let (p, q) = (self.raw.dims()[1], inner.dims()[1]);
        let (k, t, n, d) = bands.dims4()?;
        let base = bands.get(0)?.to_dtype(DType::F64)?.reshape((t, n * d))?.to_vec2::<f64>()?;
        let phi = step_up(&self.raw)?.get(0)?.to_dtype(DType::F64)?.to_vec2::<f64>()?; // (P, D)
        let mut out = vec![0.0; k * q * d];
        for dim in 0..d {
            let x = |w: usize, f: usize| base[f][w * d + dim];
            let u = |w: usize, f: usize| x(w, f) - (0..p).map(|i| phi[i][dim] * x(w, f - 1 - i)).sum::<f64>();
            for (j, r) in fit_reflections(u, n, p + q..t, q).into_iter().enumerate() {
                out[j * d + dim] = r;
            }
        }
        Tensor::from_vec(out, (k, q, d), inner.device()).and_then(|t| t.to_dtype(inner.dtype())).map(Some)
    }
}

/// The Levinson step-up recursion: the coefficients `(K, P, D)`, the first lag first, of the reflection
/// coefficients `tanh raw` (`raw` `(K, P, D)`, detached: fitted, never trained).
fn step_up(raw: &Tensor) -> Result<Tensor> {
    let kappa = raw.detach().tanh()?;
    let mut phi: Vec<Tensor> = Vec::new();
    for m in 0..raw.dims()[1] {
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

/// `sum_i c_i ⊙ xs[i]` for coefficients `c` (`(K, L, D)`, at least as many lags as `xs`) and `xs` each `(K, N,
/// D)` or `(K, T, N, D)`.
fn weighted(c: &Tensor, xs: &[Tensor]) -> Result<Tensor> {
    let rank4 = xs.first().is_some_and(|x| x.rank() == 4);
    let mut out: Option<Tensor> = None;
    for (i, x) in xs.iter().enumerate() {
        let ci = c.narrow(1, i, 1)?;
        let ci = if rank4 { ci.unsqueeze(1)? } else { ci };
        let term = x.broadcast_mul(&ci)?;
        out = Some(match out {
            Some(o) => (o + term)?,
            None => term,
        });
    }
    out.ok_or_else(|| candle_core::Error::Msg("an autoregression of no lags".into()))
}

/// The least-squares autoregression of `p` lags of the series `v(window, frame)` (`n` windows), predicting the
/// frames `frames` (each with `p` frames before it that `v` can give), stepped down to reflection coefficients
/// each at most [`MAX_REFLECTION`] in size, as stored (`atanh`). A ridge of 1e-6 of the regressors' mean energy
/// keeps a series that never moves at zero.
fn fit_reflections(
    v: impl Fn(usize, usize) -> f64,
    n: usize,
    frames: std::ops::Range<usize>,
    p: usize,
) -> Vec<f64> {
    let mut xtx = vec![0.0; p * p];
    let mut xty = vec![0.0; p];
    for w in 0..n {
        for f in frames.clone() {
            let y = v(w, f);
            let lags: Vec<f64> = (0..p).map(|a| v(w, f - 1 - a)).collect();
            for a in 0..p {
                xty[a] += lags[a] * y;
                for b in 0..p {
                    xtx[a * p + b] += lags[a] * lags[b];
                }
            }
        }
    }
    let ridge = 1e-6 * (0..p).map(|a| xtx[a * p + a]).sum::<f64>() / p as f64 + 1e-300;
    for a in 0..p {
        xtx[a * p + a] += ridge;
    }
    let phi = solve(&mut xtx, &mut xty, p);
    reflections(&phi).into_iter().map(|kappa| kappa.clamp(-MAX_REFLECTION, MAX_REFLECTION).atanh()).collect()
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

    /// The innovations factor: the base band's innovations under the motion's recursion are fitted by their own
    /// autoregression (a known one recovered); the level's gain is that of the product of the two polynomials;
    /// teacher forcing adds `θ ⊙ u_{t-1}` with `u_0 = 0`.
    #[test]
    fn the_innovations_factor_fits_the_base_bands_innovations() -> Result<()> {
        let dev = Device::Cpu;
        let (phi, t, n) = (0.9, 400, 4);
        // The motion an AR(1) of white steps; the base band its two-frame average, whose innovations under the
        // motion's recursion are `(e_t + e_{t-1}) / 2`: lag-one correlation 1/2, an AR(1) fit of 1/2.
        let e = SeededRng::new(3).normal_tensor((t * n,), DType::F64, &dev)?.to_vec1::<f64>()?;
        let (mut m, mut b) = (vec![0.0; t * n], vec![0.0; t * n]);
        for w in 0..n {
            for f in 1..t {
                m[f * n + w] = phi * m[(f - 1) * n + w] + e[f * n + w];
                b[f * n + w] = 0.5 * (m[f * n + w] + m[(f - 1) * n + w]);
            }
        }
        let base = Tensor::from_vec(b, (1, t, n, 1), &dev)?;
        let motion = Tensor::from_vec(m, (1, t, n, 1), &dev)?;
        let bands = Tensor::cat(&[&base, &(&motion - &base)?], 0)?;
        let store = ParamStore::new(0);
        let vb = store.var_builder(DType::F64, &dev);
        let ar = Autoregression::new(2, 1, 1, vb.clone())?.with_innovations(1, vb)?;
        assert_eq!((ar.lags(), ar.innovation_lags()), (1, 1));
        store.get("autoregression").expect("the motion's").set(&ar.fit(&bands)?)?;
        let theta_raw = ar.fit_innovations(&bands)?.expect("an innovations factor");
        store.get("innovation_autoregression").expect("the innovations'").set(&theta_raw)?;
        let p = ar.coefficients()?.flatten_all()?.to_vec1::<f64>()?[0];
        let q = theta_raw.tanh()?.flatten_all()?.to_vec1::<f64>()?;
        assert!((p - phi).abs() < 0.03, "the motion's {p}");
        assert!(
            (q[0] - 0.5).abs() < 0.06 && q[1] == 0.0,
            "the base band's innovations {q:?}; the texture's none"
        );
        // (1 - φL)(1 - θL) = 1 - (φ + θ)L + φθL²: at zero frequency (1 - φ)(1 - θ); the texture's 1 - 0.
        let g = ar.level_gain()?.flatten_all()?.to_vec1::<f64>()?;
        assert!((g[0] - (1.0 - p) * (1.0 - q[0])).abs() < 1e-12 && g[1] == 1.0, "{g:?}");
        // Teacher forcing: frame f's offset is φ x_{f-1} + θ u_{f-1}, u_{f-1} = x_{f-1} - φ x_{f-2}; u_0 = 0.
        let x = Tensor::new(&[1.0f64, 3.0, 2.0, 5.0], &dev)?.reshape((1, 4, 1, 1))?;
        let x = Tensor::cat(&[&x, &x.zeros_like()?], 0)?;
        let got = ar.teacher_offset(&x)?.get(0)?.flatten_all()?.to_vec1::<f64>()?;
        let v = [1.0, 3.0, 2.0, 5.0];
        let u = |f: usize| if f == 0 { 0.0 } else { v[f] - p * v[f - 1] };
        let want: Vec<f64> =
            (0..4).map(|f| if f == 0 { 0.0 } else { p * v[f - 1] + q[0] * u(f - 1) }).collect();
        assert!(got.iter().zip(&want).all(|(a, b)| (a - b).abs() < 1e-12), "{got:?} {want:?}");
        Ok(())
    }
}
