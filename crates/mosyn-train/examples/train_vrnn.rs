//! Trains a banded VRNN from code on the embedded CMU set, then writes two unconditional samples as BVH files.
//!
//! Run: `RAYON_NUM_THREADS=1 cargo run --release -p mosyn-train --example train_vrnn -- [OUT_DIR] [STEPS]`
//! (default: a folder under the system's temporary directory, 300 steps; under a minute after the build).
#![allow(clippy::print_stdout)] // an example reports what it did

use mosyn_bands::BandSpec;
use mosyn_data::{Precision, write_bvh};
use mosyn_elbo::candle_core::DType;
use mosyn_elbo::{BandElbo, ElboCtx};
use mosyn_train::{Quiet, TrainConfig, TrainData, Trainer};
use mosyn_vrnn::{Vrnn, VrnnConfig};
use ndarray::Array2;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let out = args.next().map_or_else(|| std::env::temp_dir().join("mosyn-train-vrnn"), Into::into);
    let steps: usize = args.next().map_or(Ok(300), |s| s.parse())?;
    std::fs::create_dir_all(&out)?;

    // The data: takes converted to the model space (unwrapped Euler angles, the root in its ground frame,
    // normalised with training statistics), cut into 32-frame windows at 30 frames/s, as `mosyn train` does.
    let data = mosyn_data::embedded::embedded_dataset(32, 8)?;
    let fps = data.train.first().ok_or("no training takes")?.fps;
    let train = TrainData::from_dataset(&data, BandSpec::with_bands(3))?;

    // The model and the run: the small VRNN preset, 3 bands (the paper's decomposition), AdamW.
    let config = TrainConfig { steps: Some(steps), ..TrainConfig::default() };
    let mut trainer = Trainer::<Vrnn>::new(&VrnnConfig::default(), train, config, None, ())?;
    let summary = trainer.run(&mut Quiet)?;
    if let (Some(valid), Some(gauss)) = (&summary.valid, summary.valid_baseline) {
        println!(
            "{steps} steps in {:.1} s; validation sequence ELBO {:.3} nats per frame-dimension (a per-dimension \
             Gaussian: {gauss:.3})",
            summary.seconds, valid.sequence_elbo
        );
    }

    // Two samples of 4 s: each frame's mean (the frames the model fed back are in `g.draws`), back to angles.
    let g = trainer.model.generate(2, 120, fps, &mut ElboCtx::eval(7))?;
    let (mean, _) = g.combined()?; // (N, T, D) in the model space
    let mean = mean.to_dtype(DType::F64)?;
    for i in 0..2 {
        let x: Vec<Vec<f64>> = mean.get(i)?.to_vec2()?;
        let x = Array2::from_shape_vec((x.len(), data.space.dims()), x.concat())?;
        let take = data.to_skeleton_take(&format!("sample_{i}"), fps, x.view())?;
        let path = out.join(format!("sample_{i}.bvh"));
        mosyn_data::write_bytes_atomic(&path, write_bvh(&take.to_bvh()?, Precision::Decimals(6)).as_bytes())?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
