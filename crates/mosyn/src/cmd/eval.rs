//! `mosyn eval RUN_DIR`: test band ELBO, sequence ELBO and IWAE bound, in nats per frame-dimension.

use std::path::PathBuf;

use anyhow::Result;
use candle_core::Device;
use mosyn_data::Split;
use mosyn_train::{EvalOptions, evaluate, gaussian_baseline, write_text_atomic};

use crate::model_kind::{Registered, with_model};
use crate::records::EvalRecord;
use crate::run::{RunConfig, windows};

/// Arguments of `eval`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The run folder.
    pub run: PathBuf,
    /// Data folder (default: the run's).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Importance samples for the IWAE bound (0: skip it).
    #[arg(long, default_value_t = 16)]
    pub iwae: usize,
    /// Where to write the JSON report.
    #[arg(long)]
    pub out: PathBuf,
    /// Use the last checkpoint's weights instead of the best validation weights.
    #[arg(long)]
    pub last: bool,
}

fn eval<M: Registered>(a: &Args, c: &RunConfig) -> Result<()> {
    let data = c.dataset(a.data.as_deref())?;
    let (model, _) = c.load_model::<M>(&a.run, data.space.dims(), a.last)?;
    let test = windows(&data, Split::Test)?;
    anyhow::ensure!(!test.is_empty(), "no test windows of {} frames", data.config.window);
    let fps = data.test.first().map_or(1.0, |t| t.fps);
    let opts = EvalOptions {
        batch: c.train.batch_size,
        iwae_samples: a.iwae,
        seed: c.train.seed,
        dtype: c.dtype(),
        device: Device::Cpu,
    };
    let report = evaluate(&model, &test, &c.bands, fps, &opts)?;
    // The per-dimension Gaussian of the training frames, scored on the same test windows: the floor every model
    // should clear.
    let baseline = gaussian_baseline(&windows(&data, Split::Train)?, &test, 1e-6);
    let record = EvalRecord {
        run: a.run.clone(),
        model: c.model(),
        bands: c.bands.bands,
        split: "test".into(),
        test: report,
        gaussian_baseline: baseline,
    };
    write_text_atomic(&a.out, &serde_json::to_string_pretty(&record)?)?;
    let report = &record.test;
    let iwae = report.iwae.map_or(String::new(), |v| format!(", IWAE({}) {v:.4}", a.iwae));
    let kl: Vec<String> = report.band_kl.iter().map(|v| format!("{v:.1}")).collect();
    let au = match (&report.active_units, report.latent_units) {
        (Some(au), Some(l)) => {
            let au: Vec<String> = au.iter().map(|u| format!("{u}/{l}")).collect();
            format!("; active units per band {}", au.join(", "))
        }
        _ => String::new(),
    };
    crate::emit(&format!(
        "test ({} windows): band ELBO {:.4}, sequence ELBO {:.4}{iwae} nats per frame-dimension; KL per band {} nats per window{au}\n",
        report.windows,
        report.band_elbo,
        report.sequence_elbo,
        kl.join(", ")
    ))
}

/// Runs the evaluation.
pub fn run(a: &Args) -> Result<()> {
    let c = RunConfig::load(&a.run)?;
    with_model!(c.model(), M => eval::<M>(a, &c))
}
