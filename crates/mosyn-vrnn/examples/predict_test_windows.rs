//! Trains a banded VRNN from code on the embedded CMU set, then continues held-out windows: 25 observed frames,
//! 13 predicted (the CMU protocol's 1.25 s at 30 frames/s), the mean of 16 continuations against zero velocity.
//!
//! Run: `RAYON_NUM_THREADS=1 cargo run --release -p mosyn-vrnn --example predict_test_windows -- [STEPS]`
//! (default 300 steps; under a minute after the build).
#![allow(clippy::print_stdout)] // an example reports what it did

use mosyn_bands::BandSpec;
use mosyn_data::Split;
use mosyn_elbo::candle_core::{DType, Device};
use mosyn_elbo::{BandBatch, BandElbo, ElboCtx};
use mosyn_train::{Quiet, TrainConfig, TrainData, Trainer};
use mosyn_vrnn::{Vrnn, VrnnConfig};
use ndarray::s;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let steps: usize = std::env::args().nth(1).map_or(Ok(300), |s| s.parse())?;
    let (context, horizon) = (25, 13);
    let data = mosyn_data::embedded::embedded_dataset(context + horizon, 8)?;
    let spec = BandSpec::with_bands(3);
    let train = TrainData::from_dataset(&data, spec)?;
    let fps = train.fps;
    let config = TrainConfig { steps: Some(steps), ..TrainConfig::default() };
    let mut trainer = Trainer::<Vrnn>::new(&VrnnConfig::default(), train, config, None, ())?;
    trainer.run(&mut Quiet)?;

    // Every 4th test window: the observed frames in, 16 continuations out, their mean scored per frame.
    let mut err = vec![(0.0, 0.0); horizon]; // (model, zero velocity), summed RMS over windows
    let test = data.windows(Split::Test);
    let picked: Vec<_> = test.into_iter().step_by(4).collect();
    for &w in &picked {
        let x = data.window(Split::Test, w)?;
        let seen = x.slice(s![..context, ..]);
        let batch = BandBatch::from_windows(&[seen], &spec, fps, DType::F32, &Device::Cpu)?;
        let g = trainer.model.predict(&batch, horizon, 16, &mut ElboCtx::eval(1))?;
        let (mean, _) = g.combined()?; // (16, horizon, D): each continuation's per-frame mean
        let mean: Vec<Vec<f32>> = mean.to_dtype(DType::F32)?.mean(0)?.to_vec2()?;
        let last = x.row(context - 1);
        for (f, e) in err.iter_mut().enumerate() {
            let truth = x.row(context + f);
            let rms = |p: &dyn Fn(usize) -> f64| {
                (truth.iter().enumerate().map(|(d, t)| (p(d) - t).powi(2)).sum::<f64>() / truth.len() as f64)
                    .sqrt()
            };
            e.0 += rms(&|d| f64::from(mean[f][d]));
            e.1 += rms(&|d| last[d]);
        }
    }
    let n = picked.len() as f64;
    println!(
        "{} held-out windows, RMS error per frame in the model space (normalised angles):",
        picked.len()
    );
    println!("{:>6} {:>8} {:>14}", "ms", "VRNN", "zero velocity");
    for (f, (m, z)) in err.iter().enumerate() {
        println!("{:>6.0} {:>8.3} {:>14.3}", 1000.0 * (f + 1) as f64 / fps, m / n, z / n);
    }
    Ok(())
}
