//! Checks of the `BandElbo` contract that every model's tests run on real windows: finite terms with KL >= 0,
//! shapes of generation and prediction, reproducible draws, the one-band identity of the sequence ELBO, and the
//! band ELBO's gradient against central finite differences (use f64 and a tiny model).

use candle_core::{DType, Device, Result, Tensor, bail};
use mosyn_bands::BandSpec;

use crate::batch::BandBatch;
use crate::model::{BandElbo, ElboCtx, iwae_bound};
use crate::params::ParamStore;
use crate::rng::SeededRng;
use crate::terms::ElboTerms;

/// Two computations of the same ELBO terms (a fused op and the graph it replaces) agree: every band's terms to
/// `tol` relative, and the gradient of the loss at `kl_weight` for every variable of `store` (or neither has one).
pub fn check_same_terms(
    store: &ParamStore,
    a: &ElboTerms,
    b: &ElboTerms,
    kl_weight: f64,
    tol: f64,
) -> Result<()> {
    for (x, y) in a.recon.iter().chain(&a.kl).zip(b.recon.iter().chain(&b.kl)) {
        let (x, y) =
            (x.to_dtype(DType::F64)?.to_scalar::<f64>()?, y.to_dtype(DType::F64)?.to_scalar::<f64>()?);
        if (x - y).abs() > tol * (1.0 + y.abs()) {
            bail!("terms differ: {x} against {y}");
        }
    }
    let (ga, gb) = (a.loss(kl_weight)?.backward()?, b.loss(kl_weight)?.backward()?);
    for (name, v) in store.vars() {
        match (ga.get(v.as_tensor()), gb.get(v.as_tensor())) {
            (Some(x), Some(y)) => {
                let diff = (x - y)?.abs()?.max_all()?.to_dtype(DType::F64)?.to_scalar::<f64>()?;
                let scale = y.abs()?.max_all()?.to_dtype(DType::F64)?.to_scalar::<f64>()?;
                if diff > tol * (1.0 + scale) {
                    bail!("{name}: gradients differ by {diff}");
                }
            }
            (None, None) => {}
            _ => bail!("{name} has a gradient on one side only"),
        }
    }
    Ok(())
}

/// A residual decoder's form, as [`check_fused_against_graph`] builds its models.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DecoderForm {
    /// The means start from the previous frame.
    pub residual: bool,
    /// The carry of the previous frame is learned.
    pub carry: bool,
    /// The means continue the previous change too (a velocity carry).
    pub velocity: bool,
}

/// A fused training ELBO against the graph it replaces, in f64 on a small synthetic batch (2 bands, 3 windows of
/// 5 frames x 4 dims; math only) with 2 samples, for each [`DecoderForm`]: residual with a learned carry and a
/// velocity carry, with a learned carry alone (both moved off their start, so their gradients are not the ones
/// at 0 alone), with a fixed carry, and plain; each without and with input noise (`noise` 0.5, the
/// training-only noisy previous frames). With the noise, the evaluation ELBO must equal the noiseless model's
/// (same weights) and the training ELBO must not. `make` builds the model for `(form, noise)` on `store`;
/// `fused` and `graph` compute the band ELBO's terms.
pub fn check_fused_against_graph<M: BandElbo>(
    make: impl Fn(DecoderForm, f64, &ParamStore, &BandSpec, usize) -> Result<M>,
    fused: impl Fn(&M, &BandBatch, &mut ElboCtx) -> Result<ElboTerms>,
    graph: impl Fn(&M, &BandBatch, &mut ElboCtx) -> Result<ElboTerms>,
) -> Result<()> {
    let (k, t, n, d) = (2, 5, 3, 4);
    let windows: Vec<ndarray::Array2<f64>> = (0..n)
        .map(|w| ndarray::Array2::from_shape_fn((t, d), |(i, c)| (0.37 * (w * 31 + i * 7 + c) as f64).sin()))
        .collect();
    let views: Vec<_> = windows.iter().map(|w| w.view()).collect();
    let spec = BandSpec::with_bands(k);
    let batch = BandBatch::from_windows(&views, &spec, 30.0, DType::F64, &Device::Cpu)?;
    let ctx = |train| ElboCtx {
        rng: SeededRng::new(11),
        kl_weight: 0.7,
        samples: 2,
        train,
        carry_limit: None,
        texture_means: false,
    };
    let forms = [(true, true, true), (true, true, false), (true, false, false), (false, false, false)];
    for (residual, carry, velocity) in forms {
        let mut elbos = Vec::new();
        for noise in [0.0, 0.5] {
            let store = ParamStore::new(5);
            let model = make(DecoderForm { residual, carry, velocity }, noise, &store, &spec, d)?;
            for (on, name, value) in [(carry, "carry", -0.1), (velocity, "velocity", 0.4)] {
                if !on {
                    continue;
                }
                let Some((_, w)) = store.vars().into_iter().find(|(n, _)| n.ends_with(name)) else {
                    bail!("a learned {name}, but no {name} variable");
                };
                w.set(&w.as_tensor().ones_like()?.affine(0.3, value)?)?;
            }
            let (a, b) = (fused(&model, &batch, &mut ctx(true))?, graph(&model, &batch, &mut ctx(true))?);
            let at = format!("residual {residual} carry {carry} velocity {velocity} input noise {noise}");
            check_same_terms(&store, &a, &b, 0.7, 1e-10)
                .map_err(|e| candle_core::Error::Msg(format!("{at}: {e}")))?;
            let train = a.values()?.elbo;
            elbos.push((train, model.elbo(&batch, &mut ctx(false))?.values()?.elbo));
        }
        let ((train0, eval0), (train1, eval1)) = (elbos[0], elbos[1]);
        if eval0 != eval1 {
            bail!(
                "residual {residual} carry {carry}: the input noise changed the evaluation ELBO ({eval0} -> {eval1})"
            );
        }
        if residual && (train0 - train1).abs() < 1e-9 {
            bail!(
                "residual {residual} carry {carry}: the input noise did not change the training ELBO ({train0})"
            );
        }
    }
    Ok(())
}

/// Finite band and sequence ELBOs with one non-negative KL per band, a finite IWAE bound, generation and
/// prediction of the promised shapes, and the same draws for the same seed.
pub fn check_contract<M: BandElbo>(model: &M, batch: &BandBatch) -> Result<()> {
    let (b, k, d) = (batch.size(), batch.band_count(), batch.dims());
    let mut ctx = ElboCtx::eval(3);
    let e = model.elbo(batch, &mut ctx)?.values()?;
    if e.recon.len() != k || e.kl.len() != k {
        bail!("{}: {} recon and {} KL terms for {k} bands", M::NAME, e.recon.len(), e.kl.len());
    }
    if !(e.elbo.is_finite() && e.kl.iter().all(|v| *v >= 0.0)) {
        bail!("{}: band ELBO {e:?}", M::NAME);
    }
    let s = model.sequence_elbo(batch, &mut ctx)?.values()?;
    if !(s.elbo.is_finite() && s.recon.len() == 1 && s.kl.len() == k) {
        bail!("{}: sequence ELBO {s:?}", M::NAME);
    }
    let iw = iwae_bound(model, batch, 4, &mut ctx)?;
    if !iw.is_finite() {
        bail!("{}: IWAE bound {iw}", M::NAME);
    }
    for frames in [1, 3 * batch.frames()] {
        let g = model.generate(2, frames, batch.fps, &mut ElboCtx::eval(5))?;
        if g.mean.dims() != [2, k, frames, d] || g.var.dims() != g.mean.dims() {
            bail!("{}: generated {:?} / {:?} for {frames} frames", M::NAME, g.mean.dims(), g.var.dims());
        }
        let again = model.generate(2, frames, batch.fps, &mut ElboCtx::eval(5))?;
        if max_abs(&(&g.mean - &again.mean)?)? != 0.0 || !all_finite(&g.mean)? {
            bail!("{}: generation with one seed is not reproducible or not finite", M::NAME);
        }
        if let (Some(x), Some(y)) = (&g.draws, &again.draws) {
            check_draws(M::NAME, &g, x, y)?;
        }
    }
    let p = model.predict(batch, 7, 3, &mut ctx)?;
    if p.mean.dims() != [b * 3, k, 7, d] || !all_finite(&p.mean)? {
        bail!("{}: prediction {:?}", M::NAME, p.mean.dims());
    }
    Ok(())
}

/// An autoregressive model's ancestral draws `x` (and `again`, the same seed's): of the means' shape,
/// reproducible, and draws of the frames' Gaussians: each frame's mean was computed after the draws before it, so
/// the standardised residuals `(x - mean) / σ` have mean about 0 and variance about 1.
fn check_draws(name: &str, g: &crate::BandGaussians, x: &Tensor, again: &Tensor) -> Result<()> {
    if x.dims() != g.mean.dims() || max_abs(&(x - again)?)? != 0.0 || !all_finite(x)? {
        bail!("{name}: draws {:?} for means {:?}, or not reproducible", x.dims(), g.mean.dims());
    }
    let r = ((x - &g.mean)? / g.var.sqrt()?)?.flatten_all()?.to_dtype(DType::F64)?.to_vec1::<f64>()?;
    let n = r.len() as f64;
    let mean = r.iter().sum::<f64>() / n;
    let var = r.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    if r.len() >= 100 && (mean.abs() > 5.0 / n.sqrt() || !(0.8..1.25).contains(&var)) {
        bail!(
            "{name}: draws are not the frames' Gaussians' (standardised mean {mean}, variance {var}, n {n})"
        );
    }
    Ok(())
}

/// For a one-band batch the sequence ELBO is the band ELBO (Eq. 4 with one band), to `1e-9` relative.
pub fn check_one_band_sequence_elbo<M: BandElbo>(model: &M, batch: &BandBatch) -> Result<()> {
    let a = model.elbo(batch, &mut ElboCtx::eval(9))?.values()?.elbo;
    let b = model.sequence_elbo(batch, &mut ElboCtx::eval(9))?.values()?.elbo;
    if (a - b).abs() > 1e-9 * a.abs() {
        bail!("{}: band ELBO {a} but sequence ELBO {b} for one band", M::NAME);
    }
    Ok(())
}

/// The gradient of the training loss (band ELBO, full KL, fixed noise) in three entries of every parameter
/// against central differences with step `1e-5`, to `tol (1 + |fd|)`; returns the number of entries checked.
/// A tensor the model names [`BandElbo::fitted`] is not checked, but must get no gradient. The store must hold
/// `f64` parameters.
pub fn check_gradient<M: BandElbo>(
    model: &M,
    store: &ParamStore,
    batch: &BandBatch,
    tol: f64,
) -> Result<usize> {
    let ctx0 = ElboCtx::eval(11);
    let loss = || -> Result<f64> { model.elbo(batch, &mut ctx0.clone())?.loss(1.0)?.to_scalar::<f64>() };
    let grads = model.elbo(batch, &mut ctx0.clone())?.loss(1.0)?.backward()?;
    let mut checked = 0;
    for (name, var) in store.vars() {
        let g = grads.get(var.as_tensor()).map(|g| g.flatten_all()?.to_vec1::<f64>()).transpose()?;
        if model.fitted().contains(&name.as_str()) {
            // Fitted, not trained: no gradient may reach it.
            if g.as_ref().is_some_and(|g| g.iter().any(|v| *v != 0.0)) {
                bail!("{}: {name} is fitted, not trained, but a gradient reaches it", M::NAME);
            }
            continue;
        }
        let base: Vec<f64> = var.as_tensor().flatten_all()?.to_vec1()?;
        let shape = var.as_tensor().shape().clone();
        for i in [0, base.len() / 2, base.len() - 1] {
            let at = |delta: f64| -> Result<f64> {
                let mut v = base.clone();
                v[i] += delta;
                var.set(&Tensor::from_vec(v, &shape, var.device())?)?;
                let l = loss();
                var.set(&Tensor::from_vec(base.clone(), &shape, var.device())?)?;
                l
            };
            let h = 1e-5;
            let fd = (at(h)? - at(-h)?) / (2.0 * h);
            let an = g.as_ref().map_or(0.0, |g| g[i]);
            if (fd - an).abs() > tol * (1.0 + fd.abs()) {
                bail!("{}: {name}[{i}]: analytic gradient {an}, finite difference {fd}", M::NAME);
            }
            checked += 1;
        }
    }
    Ok(checked)
}

fn max_abs(t: &Tensor) -> Result<f64> {
    t.abs()?.max_all()?.to_dtype(DType::F64)?.to_scalar::<f64>()
}

fn all_finite(t: &Tensor) -> Result<bool> {
    Ok(t.flatten_all()?.to_dtype(DType::F64)?.to_vec1::<f64>()?.iter().all(|v| v.is_finite()))
}
