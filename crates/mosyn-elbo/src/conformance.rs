//! Checks of the `BandElbo` contract that every model's tests run on real windows: finite terms with KL >= 0,
//! shapes of generation and prediction, reproducible draws, the one-band identity of the sequence ELBO, and the
//! band ELBO's gradient against central finite differences (use f64 and a tiny model).

use candle_core::{Result, Tensor, bail};

use crate::batch::BandBatch;
use crate::model::{BandElbo, ElboCtx, iwae_bound};
use crate::params::ParamStore;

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
    }
    let p = model.predict(batch, 7, 3, &mut ctx)?;
    if p.mean.dims() != [b * 3, k, 7, d] || !all_finite(&p.mean)? {
        bail!("{}: prediction {:?}", M::NAME, p.mean.dims());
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
/// The store must hold `f64` parameters.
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
    t.abs()?.max_all()?.to_dtype(candle_core::DType::F64)?.to_scalar::<f64>()
}

fn all_finite(t: &Tensor) -> Result<bool> {
    Ok(t.flatten_all()?.to_dtype(candle_core::DType::F64)?.to_vec1::<f64>()?.iter().all(|v| v.is_finite()))
}
