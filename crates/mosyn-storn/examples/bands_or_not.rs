//! The paper's question on a small scale: trains STORN from code on the embedded CMU set with one band and with
//! three, the same seed and steps, and prints each one's validation likelihood against a per-dimension Gaussian.
//!
//! Run: `RAYON_NUM_THREADS=1 cargo run --release -p mosyn-storn --example bands_or_not -- [STEPS]`
//! (default 300 steps a model; about a minute after the build).
#![allow(clippy::print_stdout)] // an example reports what it did

use mosyn_bands::BandSpec;
use mosyn_storn::{Storn, StornConfig};
use mosyn_train::{Quiet, TrainConfig, TrainData, Trainer};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let steps: usize = std::env::args().nth(1).map_or(Ok(300), |s| s.parse())?;
    let data = mosyn_data::embedded::embedded_dataset(32, 8)?;
    println!("STORN, {steps} steps; validation in nats per frame-dimension (higher is better)");
    println!("{:>6} {:>14} {:>10} {:>22}", "bands", "sequence ELBO", "band ELBO", "per-dimension Gaussian");
    for bands in [1, 3] {
        let train = TrainData::from_dataset(&data, BandSpec::with_bands(bands))?;
        let config = TrainConfig { steps: Some(steps), seed: 1, ..TrainConfig::default() };
        let mut trainer = Trainer::<Storn>::new(&StornConfig::default(), train, config, None, ())?;
        let summary = trainer.run(&mut Quiet)?;
        let valid = summary.valid.ok_or("no validation windows")?;
        let gauss = summary.valid_baseline.unwrap_or(f64::NAN);
        // The sequence ELBO scores x itself under Eq. 4, so it compares across band counts; the band ELBO
        // scores each band separately and does not.
        println!("{bands:>6} {:>14.3} {:>10.3} {gauss:>22.3}", valid.sequence_elbo, valid.band_elbo);
    }
    Ok(())
}
