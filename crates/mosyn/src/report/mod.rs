//! The report of an experiment folder (`cargo xtask experiment`): every run's records read back
//! ([`RunFiles`]), aggregated per model x band count over seeds ([`results::Results`], `results.json`), and the
//! markdown report and figures drawn from them.

pub mod figures;
pub mod markdown;
pub mod results;
pub mod stat;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use mosyn_experiment::{ExperimentRecord, ModelKind};
use mosyn_train::TrainSummary;

pub use results::results;

use crate::records::{BenchmarkRecord, EvalRecord, MotionRecord, read};
use crate::run::RunConfig;

/// The records of one run, as written by `mosyn train / eval / benchmark / sample` (`None`: the file is not
/// there).
#[derive(Debug, Clone)]
pub struct RunFiles {
    /// `model-kK-sS`.
    pub id: String,
    /// The model.
    pub model: ModelKind,
    /// Band count.
    pub bands: usize,
    /// Seed.
    pub seed: u64,
    /// The run folder.
    pub dir: PathBuf,
    /// `config.json`.
    pub config: Option<RunConfig>,
    /// `summary.json`.
    pub summary: Option<TrainSummary>,
    /// `eval.json`.
    pub eval: Option<EvalRecord>,
    /// `benchmark.json`.
    pub benchmark: Option<BenchmarkRecord>,
    /// `samples/motion_stats.json`.
    pub motion: Option<MotionRecord>,
    /// `samples_short/motion_stats.json` (the same at the training windows' length).
    pub motion_short: Option<MotionRecord>,
    /// `samples_long/motion_stats.json` (long samples, with their last frames measured as `tail`).
    pub motion_long: Option<MotionRecord>,
}

/// Reads `experiment.json` and the records of every run it lists; a file that is not its record is an error
/// naming it.
pub fn load(dir: &Path) -> Result<(ExperimentRecord, Vec<RunFiles>)> {
    let path = dir.join("experiment.json");
    let exp: ExperimentRecord = read(&path)?
        .with_context(|| format!("{}: not found (run `cargo xtask experiment` first)", path.display()))?;
    let mut out = Vec::new();
    for r in &exp.runs {
        let run_dir = dir.join("runs").join(&r.id);
        let config =
            if run_dir.join("config.json").is_file() { Some(RunConfig::load(&run_dir)?) } else { None };
        out.push(RunFiles {
            config,
            summary: read(&run_dir.join("summary.json"))?,
            eval: read(&run_dir.join("eval.json"))?,
            benchmark: read(&run_dir.join("benchmark.json"))?,
            motion: read(&run_dir.join("samples/motion_stats.json"))?,
            motion_short: read(&run_dir.join("samples_short/motion_stats.json"))?,
            motion_long: read(&run_dir.join("samples_long/motion_stats.json"))?,
            id: r.id.clone(),
            model: r.model,
            bands: r.bands,
            seed: r.seed,
            dir: run_dir,
        });
    }
    Ok((exp, out))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_without_its_records_is_named() {
        let runs = vec![RunFiles {
            id: "storn-k1-s1".into(),
            model: ModelKind::Storn,
            bands: 1,
            seed: 1,
            dir: PathBuf::from("/nowhere/storn-k1-s1"),
            config: None,
            summary: None,
            eval: None,
            benchmark: None,
            motion: None,
            motion_short: None,
            motion_long: None,
        }];
        let e = results(&ExperimentRecord::default(), &runs).unwrap_err().to_string();
        assert!(e.contains("storn-k1-s1/eval.json"), "{e}");
    }
}
