//! `mosyn report DIR [--data DIR]`: the report of an experiment folder written by `cargo xtask experiment`:
//! `results.json` (every model x band count over seeds), `report.md` and `figures/`. Fails, naming what is
//! missing or not finite, rather than write a partial report.

use std::path::PathBuf;

use anyhow::{Context, Result};
use mosyn_train::write_text_atomic;

use crate::report::{figures, load, markdown, results};

/// Arguments of `report`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The experiment folder (holds experiment.json and runs/).
    pub dir: PathBuf,
    /// Data folder the runs were trained on (default: each run's own).
    #[arg(long)]
    pub data: Option<PathBuf>,
}

/// Writes the report.
pub fn run(a: &Args) -> Result<()> {
    let (exp, runs) = load(&a.dir)?;
    let res = results(&exp, &runs)?;
    std::fs::create_dir_all(a.dir.join("figures"))
        .with_context(|| format!("{}: cannot create figures/", a.dir.display()))?;
    let mut figs = figures::error_vs_horizon(&a.dir, &res)?;
    figs.extend(figures::decomposition(&a.dir, &runs, a.data.as_deref())?);
    figs.extend(figures::stick_figures(&a.dir, &runs)?);
    figs.extend(figures::training_curves(&a.dir, &runs)?);
    write_text_atomic(&a.dir.join("results.json"), &serde_json::to_string_pretty(&res)?)?;
    let md = markdown::report(&res, &figs);
    write_text_atomic(&a.dir.join("report.md"), &md)?;
    crate::emit(&format!(
        "{} rows, {} figures -> {}\n",
        res.rows.len(),
        figs.len(),
        a.dir.join("report.md").display()
    ))
}
