//! `experiment.json`: what an experiment ran (its preset and settings, every run, every command with its wall
//! time and outcome, the launcher), written by `cargo xtask experiment` once the grid is done and read back
//! by `mosyn report`.

use std::path::PathBuf;

use crate::ModelKind;

/// The record of one experiment. Fields a file written before they were recorded leaves out read as their
/// defaults.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct ExperimentRecord {
    /// The experiment preset (`smoke`, `quick`, `standard`, `full`).
    pub preset: String,
    /// `local` or `slurm`.
    pub launcher: String,
    /// The Slurm job and its tasks, when the grid ran as a job array.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub slurm: Option<SlurmRecord>,
    /// The data folder the runs trained on (`None`: the embedded CMU set).
    pub data: Option<PathBuf>,
    /// The git revision of the code that ran.
    pub git_revision: String,
    /// When the grid finished, seconds since the Unix epoch.
    pub finished_unix: u64,
    /// Runs at a time (local launcher) or tasks in the job array.
    pub jobs: usize,
    /// Wall time of the whole grid, seconds.
    pub wall_seconds: f64,
    /// What every run was given.
    pub settings: Settings,
    /// Every run of the grid.
    pub runs: Vec<RunEntry>,
    /// Every command that ran, in order.
    pub commands: Vec<CommandRecord>,
}

/// The settings every run of an experiment shares.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct Settings {
    /// Training steps.
    pub steps: usize,
    /// Importance samples of the IWAE bound.
    pub iwae: usize,
    /// Benchmark windows per action.
    pub windows: usize,
    /// Sampled continuations per benchmark window.
    pub samples: usize,
    /// Unconditional samples drawn per run.
    pub gen_n: usize,
    /// How many of them are written as files.
    pub gen_write: usize,
    /// Frames of the unconditional samples.
    pub gen_frames: usize,
    /// Frames of the short samples (the training windows' length).
    pub gen_short_frames: usize,
    /// Frames of the long samples.
    pub gen_long_frames: usize,
    /// Frames at the end of the long samples measured on their own.
    pub gen_tail_frames: usize,
}

/// One run of the grid: a model, a band count, a seed.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunEntry {
    /// `model-kK-sS`, its folder's name under `runs/`.
    pub id: String,
    /// The model.
    pub model: ModelKind,
    /// Band count.
    pub bands: usize,
    /// Seed.
    pub seed: u64,
    /// Its folder.
    #[serde(default)]
    pub dir: PathBuf,
}

/// One command of a run, as it ran.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct CommandRecord {
    /// The run's id.
    pub run: String,
    /// The step (`train`, `eval`, `benchmark`, `sample`, ...).
    pub step: String,
    /// The command line.
    pub command: String,
    /// Its wall time, seconds.
    pub seconds: f64,
    /// Whether it succeeded.
    pub ok: bool,
}

/// A grid run as a Slurm job array.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct SlurmRecord {
    /// The job id (`None` when the queue no longer knew it).
    pub job_id: Option<String>,
    /// Every run's task.
    pub tasks: Vec<SlurmTask>,
}

/// One task of the job array.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct SlurmTask {
    /// The run's id.
    pub run: String,
    /// `JOB_TASK`.
    pub task: String,
    /// The node it ran on.
    pub node: String,
    /// Its final state (`COMPLETED`, `FAILED`, ...).
    pub state: String,
    /// Its wall time, seconds.
    pub seconds: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A record in the shape the runner wrote before it used this type (hand-formatted JSON, 3885896), and one
    /// from before the launcher, the Slurm record and the sample lengths were recorded.
    #[test]
    fn records_written_before_read_back() {
        let text = r#"{
  "preset": "quick", "launcher": "local", "data": null, "git_revision": "3885896", "finished_unix": 1766370000,
  "jobs": 2, "wall_seconds": 726.0,
  "settings": {"steps": 1500, "iwae": 16, "windows": 50, "samples": 50, "gen_n": 128, "gen_write": 8, "gen_frames": 128, "gen_short_frames": 32, "gen_long_frames": 512, "gen_tail_frames": 128},
  "runs": [{"id": "vrnn-k3-s1", "model": "vrnn", "bands": 3, "seed": 1, "dir": "target/experiments/quick/runs/vrnn-k3-s1"}],
  "commands": [{"run": "vrnn-k3-s1", "step": "train", "command": "mosyn train ...", "seconds": 61.25, "ok": true}]
}"#;
        let r: ExperimentRecord = serde_json::from_str(text).unwrap();
        assert_eq!((r.runs[0].model, r.runs[0].bands, r.settings.gen_tail_frames), (ModelKind::Vrnn, 3, 128));
        assert!(r.slurm.is_none() && r.commands[0].ok);
        let back: ExperimentRecord = serde_json::from_str(&serde_json::to_string(&r).unwrap()).unwrap();
        assert_eq!(back, r);
        let old = r#"{"preset": "quick", "settings": {"steps": 600}, "runs": [{"id": "storn-k1-s2", "model": "storn", "bands": 1, "seed": 2}], "commands": []}"#;
        let r: ExperimentRecord = serde_json::from_str(old).unwrap();
        assert_eq!((r.settings.steps, r.settings.gen_long_frames, r.runs[0].seed), (600, 0, 2));
        // The quick experiment's whole record (80526c1) writes back field for field.
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/runs/experiment-80526c1.json");
        let text = std::fs::read_to_string(path).unwrap();
        let r: ExperimentRecord = serde_json::from_str(&text).unwrap();
        assert_eq!((r.runs.len(), r.commands.len(), r.settings.steps), (18, 121, 1500));
        let written: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(serde_json::to_value(&r).unwrap(), written);
        let bad = r#"{"runs": [{"id": "x", "model": "lstm", "bands": 1, "seed": 1}]}"#;
        assert!(serde_json::from_str::<ExperimentRecord>(bad).unwrap_err().to_string().contains("lstm"));
    }
}
