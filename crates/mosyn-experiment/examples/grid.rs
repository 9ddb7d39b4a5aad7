//! Reads an experiment's record (`experiment.json`, as `cargo xtask experiment` writes it) and prints its grid:
//! every model x band count with its seeds, and the wall time each step of their runs took.
//!
//! Run: `cargo run -p mosyn-experiment --example grid -- [EXPERIMENT_JSON]` (default: the quick experiment's
//! record at 80526c1, `fixtures/runs/experiment-80526c1.json`).
#![allow(clippy::print_stdout)] // an example reports what it did

use std::collections::BTreeMap;
use std::path::PathBuf;

use mosyn_experiment::{ExperimentRecord, ModelKind};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args().nth(1).map(PathBuf::from).unwrap_or_else(|| {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/runs/experiment-80526c1.json")
    });
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let exp: ExperimentRecord =
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    println!(
        "preset {} at {}: {} runs of {} steps, {} at a time, {:.0} s of wall time",
        exp.preset,
        &exp.git_revision[..exp.git_revision.len().min(7)],
        exp.runs.len(),
        exp.settings.steps,
        exp.jobs,
        exp.wall_seconds
    );
    // Seconds per (model, bands) and step, summed over seeds.
    let mut seconds: BTreeMap<(&str, usize), BTreeMap<&str, f64>> = BTreeMap::new();
    let mut seeds: BTreeMap<(&str, usize), Vec<u64>> = BTreeMap::new();
    for r in &exp.runs {
        seeds.entry((r.model.name(), r.bands)).or_default().push(r.seed);
        for c in exp.commands.iter().filter(|c| c.run == r.id) {
            *seconds.entry((r.model.name(), r.bands)).or_default().entry(&c.step).or_default() += c.seconds;
        }
    }
    for m in ModelKind::ALL {
        for ((name, bands), steps) in seconds.iter().filter(|((n, _), _)| *n == m.name()) {
            let s = &seeds[&(*name, *bands)];
            let steps: Vec<String> = steps.iter().map(|(k, v)| format!("{k} {v:.0} s")).collect();
            println!("{:<10} k={bands} seeds {s:?}: {}", m.label(), steps.join(", "));
        }
    }
    let failed = exp.commands.iter().filter(|c| !c.ok).count();
    println!("{} commands, {failed} failed", exp.commands.len());
    Ok(())
}
