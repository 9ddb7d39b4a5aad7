//! `cargo xtask`: project automation with no dependencies beyond std, clap and indicatif (the experiment's
//! progress bar).
//!
//! - `cargo xtask ci`: what CI runs — format check, clippy with warnings denied, the test suite, the smoke
//!   experiment.
//! - `cargo xtask bench [--quick] [--peer] [--rounds N]`: the benchmark suite, next to PyTorch with `--peer`.
//! - `cargo xtask experiment [--preset smoke|quick|standard|full] ...`: the three models with and without bands, trained,
//!   evaluated and reported.
#![allow(clippy::print_stdout, clippy::print_stderr)]

use std::path::PathBuf;
use std::process::{Command, ExitCode};
use std::time::Instant;

use clap::{Parser, Subcommand, ValueEnum};
use mosyn_experiment::ModelKind;

mod bench;
mod epochs;
mod experiment;
mod progress;
mod slurm;

#[derive(Parser)]
#[command(name = "cargo xtask", about = "mosyn project automation")]
struct Cli {
    #[command(subcommand)]
    task: Task,
}

// Parsed once per process: the experiment's many options need no box.
#[allow(clippy::large_enum_variant)]
#[derive(Subcommand)]
enum Task {
    /// Format check, clippy (warnings are errors), `cargo test --workspace`, then the smoke experiment: what CI
    /// runs.
    Ci {
        /// Skip the format check, clippy and the smoke experiment; only run the tests.
        #[arg(long)]
        tests_only: bool,
    },
    /// The workspace benchmarks at one thread as one table (`target/bench/results.json`); with `--peer`, the
    /// PyTorch / numpy peers of the same workloads in alternation, with ratios.
    Bench {
        /// Fewer samples per benchmark.
        #[arg(long)]
        quick: bool,
        /// Run the peers too (needs `scripts/peer/setup.sh`).
        #[arg(long)]
        peer: bool,
        /// Alternating rounds; medians over them.
        #[arg(long, default_value_t = 1)]
        rounds: usize,
        /// Only the epoch benchmark (one training epoch of every model), not the divan benches.
        #[arg(long)]
        epochs_only: bool,
    },
    /// Trains and evaluates every model x band count x seed with the `mosyn` binary and writes report.md,
    /// results.json and figures to --out (default target/experiments/<preset>/).
    Experiment {
        /// smoke (CI, about a minute), quick (README's main command, about 14 minutes on 2 cores), standard (under
        /// an hour), full (the paper-sized models, hours).
        #[arg(long, value_enum, default_value_t = experiment::PresetName::Quick)]
        preset: experiment::PresetName,
        /// Data folder in the CMU layout (default: the embedded set).
        #[arg(long)]
        data: Option<PathBuf>,
        /// Models, comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "latent-ode,vrnn,storn")]
        models: Vec<ModelKind>,
        /// Band counts, comma-separated (1 = no decomposition).
        #[arg(long, value_delimiter = ',', default_value = "1,3")]
        bands: Vec<usize>,
        /// Seeds, comma-separated (default: the preset's).
        #[arg(long, value_delimiter = ',')]
        seeds: Option<Vec<u64>>,
        /// Training steps per run (default: the preset's).
        #[arg(long)]
        steps: Option<usize>,
        /// Train on the recorded takes alone (by default the VRNN's and STORN's runs also train on their mirror
        /// images, `mosyn train --mirror`; a data folder whose skeleton cannot be mirrored needs this).
        #[arg(long)]
        no_mirror: bool,
        /// Train every run on the takes cut where the root jumps faster than this many degrees a second (`mosyn
        /// train --cut-root-jumps`, docs/data.md: the CMU training takes' recording glitches). By default the
        /// VRNN's and STORN's runs are cut at 1000 and the latent ODE's are not.
        #[arg(long, value_name = "DEG")]
        cut_root_jumps: Option<f64>,
        /// Train every run on the training takes as recorded (by default the VRNN's and STORN's are cut at root
        /// jumps over 1000 degrees a second).
        #[arg(long, conflicts_with = "cut_root_jumps")]
        no_cut: bool,
        /// Train every run with each hinge joint modelled by its one angle (`mosyn train --hinge-angles`,
        /// docs/data.md, "Hinge joints"): another model space.
        #[arg(long)]
        hinge_angles: bool,
        /// Frames the VRNN's and STORN's samples draw and drop before they begin (`mosyn sample --burn-in`;
        /// docs/training.md, "Innovations"); by default `mosyn sample`'s.
        #[arg(long, value_name = "FRAMES")]
        burn_in: Option<usize>,
        /// A run configuration for one model's runs, MODEL=FILE (`mosyn train --config FILE`; once per model),
        /// e.g. `vrnn=ar.json` for an option of docs/training.md.
        #[arg(long = "config", value_name = "MODEL=FILE", value_parser = model_config_arg)]
        configs: Vec<(ModelKind, PathBuf)>,
        /// Runs at a time, one thread each (default: the number of cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Output folder.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Where the runs go: local (this machine, --jobs at a time) or slurm (one job array, submitted with
        /// sbatch; docs/cluster.md).
        #[arg(long, value_enum, default_value_t = Launcher::Local)]
        launcher: Launcher,
        /// The cluster's choices (with --launcher slurm).
        #[command(flatten)]
        slurm: slurm::SlurmOptions,
        /// Write the report of the experiment folder DIR from what its runs left (after --no-wait), with the
        /// choices it was launched with.
        #[arg(long, value_name = "DIR", conflicts_with_all = ["preset", "out", "launcher"])]
        report: Option<PathBuf>,
    },
}

/// Where the runs of an experiment go.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Launcher {
    /// This machine, `--jobs` at a time.
    Local,
    /// One Slurm job array, submitted with sbatch.
    Slurm,
}

/// `s` as a JSON string literal.
pub(crate) fn json_str(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            c if (c as u32) < 0x20 => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// The workspace root (xtask lives one level below it).
pub(crate) fn root() -> PathBuf {
    let r = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    r.canonicalize().unwrap_or(r)
}

/// Writes a file the way every file of the workspace is written (`mosyn_data::write_bytes_atomic`: a synced
/// temporary file beside it, renamed over it, removed on failure, the old file kept); the error names the file.
pub(crate) fn write_file(path: &std::path::Path, text: impl AsRef<[u8]>) -> Result<(), String> {
    mosyn_data::write_bytes_atomic(path, text.as_ref()).map_err(|e| e.to_string())
}

pub(crate) fn cargo() -> Command {
    let mut c = Command::new(std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into()));
    c.current_dir(root());
    c
}

/// Runs one step, printing its command line and wall time; `Err` with its name when it fails.
fn step(name: &str, mut cmd: Command) -> Result<(), String> {
    let shown = format!("{cmd:?}").replace('"', "");
    eprintln!("==> {name}: {shown}");
    let t = Instant::now();
    let status = cmd.status().map_err(|e| format!("{name}: cannot start: {e}"))?;
    eprintln!(
        "    {name}: {} in {:.1} s",
        if status.success() { "ok" } else { "FAILED" },
        t.elapsed().as_secs_f64()
    );
    if status.success() { Ok(()) } else { Err(format!("{name} failed ({status})")) }
}

fn ci(tests_only: bool) -> Result<(), String> {
    if !tests_only {
        let mut fmt = cargo();
        fmt.args(["fmt", "--all", "--check"]);
        step("fmt", fmt)?;
        let mut clippy = cargo();
        clippy.args(["clippy", "--workspace", "--all-targets", "--", "-D", "warnings"]);
        step("clippy", clippy)?;
    }
    let mut test = cargo();
    test.args(["test", "--workspace"]);
    step("test", test)?;
    if tests_only {
        return Ok(());
    }
    // The main job end to end: every model x band count trained, evaluated and reported; `mosyn report` fails
    // unless results.json has every row with finite numbers.
    eprintln!("==> experiment: cargo xtask experiment --preset smoke");
    let t = Instant::now();
    experiment::experiment(&experiment::Options {
        preset: experiment::PresetName::Smoke,
        data: None,
        models: ModelKind::ALL.to_vec(),
        bands: vec![1, 3],
        seeds: None,
        out: None,
        jobs: None,
        steps: None,
        no_mirror: false,
        cut_root_jumps: None,
        no_cut: false,
        hinge_angles: false,
        burn_in: None,
        configs: Vec::new(),
        slurm: None,
        args: Vec::new(),
    })?;
    eprintln!("    experiment: ok in {:.1} s", t.elapsed().as_secs_f64());
    Ok(())
}

/// `--config MODEL=FILE`: a model the experiment knows and a file that is there, made absolute (the commands
/// recorded in `experiment.json` and a Slurm task's script then name it wherever they run).
fn model_config_arg(v: &str) -> Result<(ModelKind, PathBuf), String> {
    let (model, file) = v.split_once('=').ok_or_else(|| format!("{v}: expected MODEL=FILE"))?;
    let model = ModelKind::from_str(model, true).map_err(|_| format!("{v}: no model {model}"))?;
    let file = std::path::absolute(file).map_err(|e| format!("{v}: {e}"))?;
    if !file.is_file() {
        return Err(format!("{}: no such file", file.display()));
    }
    Ok((model, file))
}

/// The choices of `cargo xtask experiment`; `None` for another task or with `--report`.
fn experiment_options(t: Task) -> Option<experiment::Options> {
    let Task::Experiment {
        preset,
        data,
        models,
        bands,
        seeds,
        steps,
        no_mirror,
        cut_root_jumps,
        no_cut,
        hinge_angles,
        burn_in,
        configs,
        jobs,
        out,
        launcher,
        slurm,
        report: None,
    } = t
    else {
        return None;
    };
    Some(experiment::Options {
        preset,
        data,
        models,
        bands,
        seeds,
        out,
        jobs,
        steps,
        no_mirror,
        cut_root_jumps,
        no_cut,
        hinge_angles,
        burn_in,
        configs,
        slurm: (launcher == Launcher::Slurm).then_some(slurm),
        args: std::env::args().skip_while(|a| a != "experiment").skip(1).collect(),
    })
}

/// `--report DIR`: the experiment folder's own choices (`launch.args`, the arguments it was launched with),
/// its runs' results as they are, and the report.
fn report_later(dir: &std::path::Path) -> Result<(), String> {
    let path = dir.join("launch.args");
    let text = std::fs::read_to_string(&path).map_err(|e| {
        format!("{}: {e} (a folder launched by cargo xtask experiment has it)", path.display())
    })?;
    let args = std::iter::once("cargo xtask".to_string())
        .chain(std::iter::once("experiment".to_string()))
        .chain(text.lines().map(str::to_string));
    let cli =
        Cli::try_parse_from(args).map_err(|e| format!("{}: {}", path.display(), e.to_string().trim()))?;
    let mut o =
        experiment_options(cli.task).ok_or_else(|| format!("{}: not an experiment", path.display()))?;
    o.out = Some(dir.to_path_buf());
    experiment::report_later(&o)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.task {
        Task::Ci { tests_only } => ci(tests_only),
        Task::Bench { quick, peer, rounds, epochs_only } => bench::bench(quick, peer, rounds, epochs_only),
        Task::Experiment { report: Some(dir), .. } => report_later(&dir),
        t @ Task::Experiment { .. } => match experiment_options(t) {
            Some(o) => experiment::experiment(&o),
            None => Err("not an experiment".into()),
        },
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask: {e}");
            ExitCode::FAILURE
        }
    }
}
