//! `cargo xtask`: project automation with no dependencies beyond std and clap.
//!
//! - `cargo xtask ci`: what CI runs — format check, clippy with warnings denied, the test suite.
//! - `cargo xtask bench [--quick] [--peer] [--rounds N]`: the benchmark suite, next to PyTorch with `--peer`.
#![allow(clippy::print_stdout, clippy::print_stderr)]

use std::path::PathBuf;
use std::process::{Command, ExitCode};
use std::time::Instant;

use clap::{Parser, Subcommand};

mod bench;

#[derive(Parser)]
#[command(name = "cargo xtask", about = "mosyn project automation")]
struct Cli {
    #[command(subcommand)]
    task: Task,
}

#[derive(Subcommand)]
enum Task {
    /// Format check, clippy (warnings are errors), and `cargo test --workspace`: what CI runs.
    Ci {
        /// Skip the format check and clippy; only run the tests.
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
    },
}

/// The workspace root (xtask lives one level below it).
pub(crate) fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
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
    step("test", test)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.task {
        Task::Ci { tests_only } => ci(tests_only),
        Task::Bench { quick, peer, rounds } => bench::bench(quick, peer, rounds),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask: {e}");
            ExitCode::FAILURE
        }
    }
}
