//! The contract's pieces on real data, without a model: decomposes the embedded CMU set's training windows into
//! a [`BandBatch`] (3 bands), fits a Gaussian per band and dimension, and scores the validation windows two ways
//! in nats per frame-dimension: per band ([`ElboTerms`] with no KL, as a model's band ELBO adds its bands) and
//! for the motion itself under Eq. 4 (the bands' means and variances add). These are the floors a banded model
//! must rise above.
//!
//! Run: `cargo run --release -p mosyn-elbo --example band_gaussians`.
#![allow(clippy::print_stdout)] // an example reports what it did

use mosyn_bands::BandSpec;
use mosyn_data::Split;
use mosyn_elbo::candle_core::{DType, Device, Tensor};
use mosyn_elbo::gaussian::log_density;
use mosyn_elbo::{BandBatch, ElboTerms};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let data = mosyn_data::embedded::embedded_dataset(32, 8)?;
    let fps = data.train.first().ok_or("no training takes")?.fps;
    let spec = BandSpec::with_bands(3);
    let batch = |split: Split| -> Result<BandBatch, Box<dyn std::error::Error>> {
        let owned =
            data.windows(split).into_iter().map(|w| data.window(split, w)).collect::<Result<Vec<_>, _>>()?;
        let views: Vec<_> = owned.iter().map(|w| w.view()).collect();
        Ok(BandBatch::from_windows(&views, &spec, fps, DType::F64, &Device::Cpu)?)
    };
    let (train, valid) = (batch(Split::Train)?, batch(Split::Valid)?);
    let (b, k, t, d) = train.bands.dims4()?;
    println!("{b} training windows of {t} frames x {d} dims in {k} bands; validation {}", valid.size());

    // Per band and dimension, the training windows' mean and variance: (1, K, 1, D).
    let mean = train.bands.mean_keepdim(0)?.mean_keepdim(2)?;
    let var = (train.bands.broadcast_sub(&mean)?.sqr()?.mean_keepdim(0)?.mean_keepdim(2)? + 1e-6)?;
    for j in 0..k {
        let energy = var.narrow(1, j, 1)?.mean_all()?.to_scalar::<f64>()?;
        println!("band {j}: mean variance per dimension {energy:.4}");
    }
    // Per band: log-density summed over frames and dims, mean over windows, as a model's reconstruction term.
    let per_band = log_density(
        &valid.bands,
        &mean.broadcast_as(valid.bands.shape())?,
        &var.broadcast_as(valid.bands.shape())?,
    )?
    .sum((2, 3))?
    .mean(0)?; // (K)
    let zero = Tensor::new(0.0f64, &Device::Cpu)?;
    let terms = ElboTerms {
        recon: (0..k).map(|j| per_band.get(j)).collect::<Result<_, _>>()?,
        kl: vec![zero; k],
        frames: valid.frames(),
        dims: valid.dims(),
    };
    println!("per-band Gaussians, bands scored separately: {:.3}", terms.values()?.elbo_per_frame_dim);
    // Eq. 4: x_t ~ N(sum of the means, sum of the variances).
    let (m, v) = (mean.sum(1)?, var.sum(1)?); // (1, 1, D)
    let x = log_density(&valid.x, &m.broadcast_as(valid.x.shape())?, &v.broadcast_as(valid.x.shape())?)?;
    let per = x.mean_all()?.to_scalar::<f64>()?;
    println!("per-band Gaussians combined (Eq. 4), the motion scored: {per:.3}");
    Ok(())
}
