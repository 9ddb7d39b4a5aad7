//! Evaluation of a model on windows: band ELBO, sequence ELBO and (optionally) the IWAE bound, in nats per
//! frame-dimension, with a fixed noise stream so that numbers are reproducible.

use candle_core::{DType, Device, Tensor};
use mosyn_bands::BandSpec;
use mosyn_elbo::{BandBatch, BandElbo, ElboCtx, SeededRng, active_units, iwae_bound};
use ndarray::Array2;

use crate::error::{Error, Result};
use crate::records::EvalReport;

/// How [`evaluate`] runs.
#[derive(Debug, Clone)]
pub struct EvalOptions {
    /// Windows per batch.
    pub batch: usize,
    /// Importance samples of the IWAE bound (0: none).
    pub iwae_samples: usize,
    /// The seed of the fixed noise stream.
    pub seed: u64,
    /// The model's dtype.
    pub dtype: DType,
    /// The model's device.
    pub device: Device,
}

impl Default for EvalOptions {
    /// Batches of 32, no IWAE bound, seed 0, f32 on the CPU.
    fn default() -> Self {
        EvalOptions { batch: 32, iwae_samples: 0, seed: 0, dtype: DType::F32, device: Device::Cpu }
    }
}

/// Evaluates `model` on `windows` (decomposed with `spec`, at `fps`) as `opts` says; `opts.iwae_samples > 0` adds
/// the IWAE bound.
pub fn evaluate<M: BandElbo>(
    model: &M,
    windows: &[Array2<f64>],
    spec: &BandSpec,
    fps: f64,
    opts: &EvalOptions,
) -> Result<EvalReport> {
    let EvalOptions { batch, iwae_samples, seed, dtype, ref device } = *opts;
    if windows.is_empty() {
        return Err(Error::Run("no windows to evaluate".into()));
    }
    let k = spec.bands;
    let (mut band, mut seq, mut iw) = (0.0, 0.0, 0.0);
    let mut recon = vec![0.0; k];
    let mut kl = vec![0.0; k];
    let mut means = Vec::new();
    for (i, chunk) in windows.chunks(batch.max(1)).enumerate() {
        let views: Vec<_> = chunk.iter().map(|a| a.view()).collect();
        let b = BandBatch::from_windows(&views, spec, fps, dtype, device)?;
        let w = chunk.len() as f64;
        let mut ctx = ElboCtx {
            rng: SeededRng::derive(seed, &format!("eval/{i}")),
            kl_weight: 1.0,
            samples: 1,
            train: false,
            carry_limit: None,
            texture_means: false,
        };
        let e = model.elbo(&b, &mut ctx)?.values()?;
        if let Some(m) = model.posterior_means(&b)? {
            means.push(m);
        }
        band += e.elbo_per_frame_dim * w;
        for j in 0..k {
            recon[j] += e.recon[j] * w;
            kl[j] += e.kl[j] * w;
        }
        let mut ctx = ElboCtx { rng: SeededRng::derive(seed, &format!("eval/{i}")), ..ctx };
        seq += model.sequence_elbo(&b, &mut ctx)?.values()?.elbo_per_frame_dim * w;
        if iwae_samples > 0 {
            let mut ctx = ElboCtx { rng: SeededRng::derive(seed, &format!("iwae/{i}")), ..ctx };
            iw += iwae_bound(model, &b, iwae_samples, &mut ctx)? / (b.frames() * b.dims()) as f64 * w;
        }
    }
    let n = windows.len() as f64;
    let means = if means.is_empty() { None } else { Some(Tensor::cat(&means, 1)?) };
    Ok(EvalReport {
        active_units: means.as_ref().map(|m| active_units(m, 0.01)).transpose()?,
        latent_units: means.as_ref().map(|m| m.dims()[2]),
        windows: windows.len(),
        band_elbo: band / n,
        sequence_elbo: seq / n,
        band_recon: recon.iter().map(|r| r / n).collect(),
        band_kl: kl.iter().map(|r| r / n).collect(),
        iwae: (iwae_samples > 0).then_some(iw / n),
    })
}
