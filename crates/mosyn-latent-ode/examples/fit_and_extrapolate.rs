//! Trains the banded latent ODE from code on the embedded CMU set (extrapolation mode: each window's first 60%
//! encoded, all of it scored), then generates 4 s from its prior and prints how much the decoded means move in
//! each second, with the ODE solver's function evaluations for one validation ELBO.
//!
//! Run: `RAYON_NUM_THREADS=1 cargo run --release -p mosyn-latent-ode --example fit_and_extrapolate -- [STEPS]`
//! (default 300 steps, about a minute after the build; at 300 steps the model is still below the per-dimension
//! Gaussian, `mosyn train`'s quick runs train for 1500).
#![allow(clippy::print_stdout)] // an example reports what it did

use mosyn_bands::BandSpec;
use mosyn_data::Split;
use mosyn_elbo::candle_core::{DType, Device};
use mosyn_elbo::{BandBatch, BandElbo, ElboCtx};
use mosyn_latent_ode::{LatentOde, LatentOdeConfig};
use mosyn_train::{Quiet, TrainConfig, TrainData, Trainer};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let steps: usize = std::env::args().nth(1).map_or(Ok(300), |s| s.parse())?;
    let data = mosyn_data::embedded::embedded_dataset(32, 8)?;
    let spec = BandSpec::with_bands(3);
    let train = TrainData::from_dataset(&data, spec)?;
    let fps = train.fps;
    let config = TrainConfig { steps: Some(steps), ..TrainConfig::default() };
    let mut trainer = Trainer::<LatentOde>::new(&LatentOdeConfig::default(), train, config, None, ())?;
    let summary = trainer.run(&mut Quiet)?;
    if let (Some(valid), Some(gauss)) = (&summary.valid, summary.valid_baseline) {
        println!(
            "{steps} steps in {:.1} s: validation sequence ELBO {:.3} nats per frame-dimension (per-dimension \
             Gaussian {gauss:.3})",
            summary.seconds, valid.sequence_elbo
        );
    }

    // One ELBO of eight validation windows, and what the solver did for it.
    let windows: Vec<_> = data.windows(Split::Valid).into_iter().take(8).collect();
    let owned = windows.iter().map(|&w| data.window(Split::Valid, w)).collect::<Result<Vec<_>, _>>()?;
    let views: Vec<_> = owned.iter().map(|w| w.view()).collect();
    let batch = BandBatch::from_windows(&views, &spec, fps, DType::F32, &Device::Cpu)?;
    let elbo = trainer.model.elbo(&batch, &mut ElboCtx::eval(0))?.values()?;
    println!(
        "band ELBO of {} windows: {:.3} nats per frame-dimension, {} function evaluations",
        views.len(),
        elbo.elbo_per_frame_dim,
        trainer.model.last_nfe()
    );

    // 16 motions of 4 s from the prior: the RMS change of the decoded means per frame, second by second.
    let frames = (4.0 * fps).round() as usize;
    let g = trainer.model.generate(16, frames, fps, &mut ElboCtx::eval(1))?;
    let (mean, _) = g.combined()?; // (16, frames, D)
    let step = (mean.narrow(1, 1, frames - 1)? - mean.narrow(1, 0, frames - 1)?)?.sqr()?.mean((0, 2))?;
    let step: Vec<f32> = step.to_dtype(DType::F32)?.to_vec1()?;
    // The same for the validation windows, the motion a viewer compares with.
    let (sum, count) = owned.iter().fold((0.0, 0usize), |(s, c), w| {
        let diff = &w.slice(ndarray::s![1.., ..]) - &w.slice(ndarray::s![..-1, ..]);
        (s + diff.mapv(|v| v * v).sum(), c + diff.len())
    });
    println!("validation windows: RMS frame-to-frame change {:.4}", (sum / count as f64).sqrt());
    let per_second = fps.round() as usize;
    for (s, chunk) in step.chunks(per_second).enumerate() {
        let rms = (chunk.iter().map(|v| f64::from(*v)).sum::<f64>() / chunk.len() as f64).sqrt();
        println!("second {}: RMS frame-to-frame change of the means {rms:.4}", s + 1);
    }
    Ok(())
}
