//! `mosyn`: the command line of the mosyn workspace — inspect, decompose and convert motion capture; train,
//! evaluate, sample and predict with banded generative models.
#![allow(clippy::print_stdout, clippy::print_stderr)]

mod animate;
mod cmd;
mod input;
mod model_kind;
mod plot;
mod progress;
mod records;
mod report;
mod run;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// mimalloc keeps the large per-step buffers of training mapped between steps; glibc malloc gave them back to the
/// OS and faulted them in again each step (a quarter of a VRNN step, docs/performance.md).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Generative models of human motion built on motion decomposition.
#[derive(Parser, Debug)]
#[command(name = "mosyn", version, about, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Show a motion file's format, frames, frame rate, joints, channels and value ranges.
    Inspect(cmd::inspect::Args),
    /// Split a motion into k bands (base + textures) and save them as a (K, T, D) float64 .npy.
    Decompose(cmd::decompose::Args),
    /// Convert a motion file to BVH, Euler angles, exponential maps, quaternions or joint positions.
    Convert(cmd::convert::Args),
    /// Train a banded generative model (latent ODE, VRNN, STORN) into a run folder.
    Train(Box<cmd::train::Args>),
    /// Evaluate a run on its test takes: band ELBO, sequence ELBO, IWAE bound.
    Eval(cmd::eval::Args),
    /// Draw unconditional samples from a run (BVH, CSV, PNG).
    Sample(cmd::sample::Args),
    /// Continue the first frames of a take with a run (BVH, CSV, PNG).
    Predict(cmd::predict::Args),
    /// The CMU motion-prediction protocol: Euler-angle errors of the zero-velocity baseline and of a run.
    Benchmark(cmd::benchmark::Args),
    /// An animated stick figure (GIF) of a take, or of two side by side in step.
    Render(cmd::render::Args),
    /// The report of an experiment folder (`cargo xtask experiment`): report.md, results.json, figures.
    Report(cmd::report::Args),
}

/// Writes `text` to stdout; a closed pipe (`mosyn inspect F | head`) ends output quietly.
pub fn emit(text: &str) -> anyhow::Result<()> {
    use std::io::Write;
    let mut stdout = std::io::stdout().lock();
    match stdout.write_all(text.as_bytes()).and_then(|()| stdout.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
            Err(anyhow::anyhow!("writing to stdout: {e}"))
        }
        _ => Ok(()),
    }
}

/// `tracing` to stderr at the level in `MOSYN_LOG` (error, warn, info, debug, trace; default warn).
fn init_logging() {
    let level = match std::env::var("MOSYN_LOG").unwrap_or_default().to_ascii_lowercase().as_str() {
        "error" => tracing::Level::ERROR,
        "info" => tracing::Level::INFO,
        "debug" => tracing::Level::DEBUG,
        "trace" => tracing::Level::TRACE,
        _ => tracing::Level::WARN,
    };
    let _ = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_max_level(level)
        .with_target(false)
        .try_init();
}

/// A build for x86-64-v3 (`.cargo/config.toml`) on a CPU without AVX2 or FMA: say so rather than die of an
/// illegal instruction later (this check runs before any of the kernels).
fn cpu_lacks_build_features() -> Option<&'static str> {
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2", target_feature = "fma"))]
    if !(std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")) {
        return Some(
            "this mosyn was built for x86-64-v3 (AVX2, FMA), which this CPU lacks; rebuild with \
                     RUSTFLAGS=\"-C target-cpu=x86-64\"",
        );
    }
    None
}

fn main() -> ExitCode {
    if let Some(why) = cpu_lacks_build_features() {
        eprintln!("mosyn: error: {why}");
        return ExitCode::FAILURE;
    }
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(
                e.kind(),
                ErrorKind::DisplayHelp
                    | ErrorKind::DisplayVersion
                    | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
            ) {
                e.exit();
            }
            // One line: clap's first line names the option and the value, and its list of the values an option
            // takes (where it has one) follows it.
            let text = e.render().to_string();
            let first = text.lines().next().unwrap_or("invalid arguments").trim_start_matches("error: ");
            match text.lines().map(str::trim).find(|l| l.starts_with("[possible values:")) {
                Some(values) => eprintln!("mosyn: {first} {values}"),
                None => eprintln!("mosyn: {first}"),
            }
            return ExitCode::from(2);
        }
    };
    init_logging();
    let result = match cli.command {
        Command::Inspect(a) => cmd::inspect::run(&a),
        Command::Decompose(a) => cmd::decompose::run(&a),
        Command::Convert(a) => cmd::convert::run(&a),
        Command::Train(a) => cmd::train::run(&a),
        Command::Eval(a) => cmd::eval::run(&a),
        Command::Sample(a) => cmd::sample::run(&a),
        Command::Predict(a) => cmd::predict::run(&a),
        Command::Benchmark(a) => cmd::benchmark::run(&a),
        Command::Render(a) => cmd::render::run(&a),
        Command::Report(a) => cmd::report::run(&a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("mosyn: error: {}", one_line(&e));
            ExitCode::FAILURE
        }
    }
}

/// An error and its causes on one line, `outer: cause: ...`, leaving out a cause whose text the line already
/// holds (an error that prints its source in its own message and also returns it as its source).
fn one_line(e: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if line.is_empty() {
            line = text;
        } else if !line.contains(&text) {
            line.push_str(": ");
            line.push_str(&text);
        }
    }
    line
}

#[cfg(test)]
mod one_line_tests {
    use super::one_line;

    /// Each cause once: a source already in its error's message is not repeated.
    #[test]
    fn causes_in_order_and_none_twice() {
        #[derive(Debug)]
        struct Inner;
        impl std::fmt::Display for Inner {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("line 1: the file is empty")
            }
        }
        impl std::error::Error for Inner {}
        #[derive(Debug)]
        struct File(Inner);
        impl std::fmt::Display for File {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(f, "a.txt: {}", self.0)
            }
        }
        impl std::error::Error for File {
            fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
                Some(&self.0)
            }
        }
        let e = anyhow::Error::new(File(Inner)).context("the training takes");
        assert_eq!(one_line(&e), "the training takes: a.txt: line 1: the file is empty");
        let plain = anyhow::anyhow!("inner").context("outer");
        assert_eq!(one_line(&plain), "outer: inner");
    }
}
