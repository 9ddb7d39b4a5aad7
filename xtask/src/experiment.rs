//! `cargo xtask experiment`: trains every model x band count x seed with the `mosyn` binary, evaluates each run
//! (likelihoods, the benchmark protocol, samples, a prediction figure), then has `mosyn report` write
//! `report.md`, `results.json` and the figures. Runs go in parallel, one thread each.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use crate::progress::{Progress, fmt_secs};
use crate::slurm::{self, RunJob, SlurmOptions};
use mosyn_experiment::{CommandRecord, ExperimentRecord, ModelKind, RunEntry, Settings, SlurmRecord};

use crate::{cargo, root};

/// What a preset fixes.
#[derive(Debug, Clone, Copy)]
pub struct Preset {
    /// The preset's name (`--preset`, the default output folder, `experiment.json`).
    name: &'static str,
    /// Training steps per run.
    steps: usize,
    /// Training windows' length in frames (the dataset's default is 32).
    window: usize,
    /// Model size preset of the latent ODE, and of VRNN / STORN.
    latent_ode_size: &'static str,
    recurrent_size: &'static str,
    /// Importance samples of the IWAE bound.
    iwae: usize,
    /// Protocol windows per action, and continuations per window.
    windows: usize,
    samples: usize,
    /// Unconditional samples (all measured) and their length in frames; files are written for the first
    /// `gen_write` of them. The draws' energies are heavy-tailed: with 32 draws, STORN's base-band ratio at 128
    /// frames read 1.30-2.15 for one run as only the draws' seed changed.
    gen_n: usize,
    gen_write: usize,
    gen_frames: usize,
    /// The same samples at the training windows' length (the dataset's default, 32 frames): how much of the
    /// long samples' difference from the data comes with the horizon.
    gen_short_frames: usize,
    /// Long samples (the paper's chunk length), and the frames at their end measured on their own against
    /// test windows of that length: does the motion drift with time?
    gen_long_frames: usize,
    gen_tail_frames: usize,
    seeds: &'static [u64],
}

/// `standard`'s training steps and latent-ODE size. Measured at 75-frame windows (longer than the preset's now),
/// 3 bands, two runs at a time on 2 cores: a step of the DVAE-sized VRNN takes 0.28 s, STORN 0.17 s, the small latent ODE 0.26 s and the paper's
/// (latent 96, widths 128) 0.99 s. With the paper's latent ODE an hour buys about 1100 steps; with the small one,
/// 1800 steps of every model fit in about 45 minutes of training.
const STANDARD_STEPS: usize = 1800;
const STANDARD_LATENT_ODE: &str = "small";

/// The four presets: `smoke` (CI, a few minutes), `quick` (README's main command, at most 15 minutes on 2 cores),
/// `standard` (at most an hour on 2 cores: DVAE-sized recurrent models, windows as long in time as the CMU
/// protocol's 75 frames), `full` (the paper-sized models; hours).
pub const PRESETS: [Preset; 4] = [
    Preset {
        name: "smoke",
        steps: 30,
        window: 32,
        latent_ode_size: "small",
        recurrent_size: "small",
        iwae: 4,
        windows: 8,
        samples: 8,
        gen_n: 8,
        gen_write: 8,
        gen_frames: 64,
        gen_short_frames: 32,
        gen_long_frames: 128,
        gen_tail_frames: 64,
        seeds: &[1],
    },
    Preset {
        name: "quick",
        // 1500: the banded VRNN's mean prediction at 1500 steps beat 600's at every horizon on 3 seeds
        // (80 ms 0.391 against 0.405, 400 ms 1.308 against 1.343); 3000 did not help the VRNN without bands.
        steps: 1500,
        window: 32,
        latent_ode_size: "small",
        recurrent_size: "small",
        iwae: 16,
        windows: 8,
        samples: 50,
        gen_n: 128,
        gen_write: 8,
        gen_frames: 128,
        gen_short_frames: 32,
        gen_long_frames: 512,
        gen_tail_frames: 128,
        seeds: &[1, 2, 3],
    },
    Preset {
        name: "standard",
        steps: STANDARD_STEPS,
        // The protocol's window in time: its 75 frames (50 context, 25 predicted) of the 60 frames/s files are
        // 1.25 s, 38 frames at the models' 30 frames/s.
        window: 38,
        latent_ode_size: STANDARD_LATENT_ODE,
        recurrent_size: "dvae",
        iwae: 16,
        windows: 8,
        samples: 50,
        gen_n: 128,
        gen_write: 8,
        gen_frames: 128,
        gen_short_frames: 38,
        gen_long_frames: 512,
        gen_tail_frames: 128,
        seeds: &[1, 2, 3],
    },
    Preset {
        name: "full",
        steps: 20_000,
        window: 32,
        latent_ode_size: "paper",
        recurrent_size: "dvae",
        iwae: 64,
        windows: 256,
        samples: 50,
        gen_n: 128,
        gen_write: 8,
        gen_frames: 300,
        gen_short_frames: 32,
        gen_long_frames: 512,
        gen_tail_frames: 128,
        seeds: &[1, 2, 3],
    },
];

/// The experiment presets by name (`--preset`); [`PRESETS`] holds what each sets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PresetName {
    /// CI's: about a minute.
    Smoke,
    /// README's main command: about 14 minutes on 2 cores.
    Quick,
    /// Under an hour on 2 cores.
    Standard,
    /// The paper-sized models: hours.
    Full,
}

impl PresetName {
    /// The name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            PresetName::Smoke => "smoke",
            PresetName::Quick => "quick",
            PresetName::Standard => "standard",
            PresetName::Full => "full",
        }
    }
}

/// The command line's choices.
#[derive(Debug, Clone)]
pub struct Options {
    pub preset: PresetName,
    pub data: Option<PathBuf>,
    pub models: Vec<ModelKind>,
    pub bands: Vec<usize>,
    pub seeds: Option<Vec<u64>>,
    pub out: Option<PathBuf>,
    pub jobs: Option<usize>,
    pub steps: Option<usize>,
    /// Train on the recorded takes alone, without `mosyn train --mirror`.
    pub no_mirror: bool,
    /// Train every run on the takes cut where the root jumps faster than this many degrees a second
    /// (`mosyn train --cut-root-jumps`; `None`: each model's default, [`cut_by_default`]).
    pub cut_root_jumps: Option<f64>,
    /// Train every run on the training takes as recorded.
    pub no_cut: bool,
    /// Train every run with each hinge joint modelled by its angle (`mosyn train --hinge-angles`).
    pub hinge_angles: bool,
    /// Frames the VRNN's and STORN's samples draw and drop first (`mosyn sample --burn-in`; `None`: its default).
    pub burn_in: Option<usize>,
    /// A run configuration per model (`mosyn train --config`): its runs train with it.
    pub configs: Vec<(ModelKind, PathBuf)>,
    /// The Slurm launcher's choices; `None`: the runs go on this machine.
    pub slurm: Option<SlurmOptions>,
    /// The command line's arguments after `experiment` (written to `launch.args` for `--report DIR`).
    pub args: Vec<String>,
}

/// One run of the grid.
#[derive(Debug, Clone)]
struct Run {
    model: ModelKind,
    bands: usize,
    seed: u64,
    id: String,
    dir: PathBuf,
    /// Relative cost, for the ETA.
    weight: f64,
}

/// A finished command of a run.
#[derive(Debug, Clone)]
struct Done {
    run: String,
    step: &'static str,
    command: String,
    seconds: f64,
    ok: bool,
}

fn cost(model: ModelKind, bands: usize) -> f64 {
    // All of a run's commands in the quick preset at 37510af (mean seconds per run over 3 seeds): latent ODE 72 / 171
    // (1 / 3 bands), VRNN 48 / 114, STORN 47 / 107.
    let m = match model {
        ModelKind::LatentOde => 1.6,
        ModelKind::Vrnn => 1.1,
        ModelKind::Storn => 1.0,
    };
    m * (0.1 + 0.3 * bands as f64)
}

/// Whether a model's runs also train on the training takes' mirror images (`mosyn train --mirror`). The VRNN and
/// STORN do: on the recorded takes alone their validation ELBO peaks at about step 700 of the quick preset's 1500
/// and falls after it, and with the mirror images it still rises at the end; the one-band models' mean
/// prediction is then better at 80-560 ms beyond the seeds' spread, and STORN's bends past the training
/// takes' range fall from 11% of frames to 2%. The latent ODE does not: its validation peak stays near step 350
/// and its test likelihood (-1.42 -> -1.46 with 3 bands) and 1 s prediction (1.79 -> 1.82) get worse (quick
/// settings, 3 seeds each; docs/training.md, "Mirrored takes").
fn mirrored(model: ModelKind) -> bool {
    model != ModelKind::LatentOde
}

/// Whether a model's runs train on the takes cut at root jumps over
/// [`mosyn_data::ROOT_JUMP_DEGREES_PER_SECOND`] unless the command line says otherwise. The VRNN and STORN do: the
/// CMU training takes' recording glitches (the root flipping by 80-156 degrees in a frame) make their fitted
/// autoregression's least-squares fit and their heads' variances of the root's channels several times too wide,
/// and their draws tremble (docs/notes/2026-12-24-fitted-autoregression.md). The latent ODE does not: it fits no
/// recursion, and its runs were measured on the recorded takes.
fn cut_by_default(model: ModelKind) -> bool {
    model != ModelKind::LatentOde
}

/// The root-jump limit a run's training takes are cut at, if any.
fn cut(o: &Options, model: ModelKind) -> Option<f64> {
    let default = cut_by_default(model).then_some(mosyn_data::ROOT_JUMP_DEGREES_PER_SECOND);
    if o.no_cut { None } else { o.cut_root_jumps.or(default) }
}

/// The test take `<action>_1` of a CMU-layout data folder (the embedded set by default), for prediction
/// figures and animations.
fn test_take(data: Option<&Path>, action: &str) -> Option<PathBuf> {
    let dir = data.map_or_else(|| root().join("fixtures/cmu"), Path::to_path_buf);
    ["txt.gz", "txt"].iter().map(|e| dir.join(format!("test/{action}/{action}_1.{e}"))).find(|p| p.is_file())
}

/// The actions whose first test take the first seed's runs predict: walking (into `predict/`), and one more
/// action for the report's animations (into `predict_<action>/`).
const PREDICTED_ACTIONS: [(&str, &str); 2] = [("walking", "predict"), ("jumping", "predict_jumping")];

/// The mosyn commands of one run, in order: train, eval, benchmark, sample, and for the first seed a prediction
/// of a test take (its figure of ground truth and continuations).
fn commands(
    p: &Preset,
    o: &Options,
    r: &Run,
    steps: usize,
    first_seed: bool,
) -> Vec<(&'static str, Vec<String>)> {
    let d = r.dir.display().to_string();
    let data: Vec<String> =
        o.data.iter().flat_map(|p| ["--data".to_string(), p.display().to_string()]).collect();
    let size = if r.model == ModelKind::LatentOde { p.latent_ode_size } else { p.recurrent_size };
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    let mut train = s(&["train", "--model", r.model.name(), "--preset", size]);
    train.extend(s(&["--bands", &r.bands.to_string(), "--seed", &r.seed.to_string()]));
    train.extend(s(&["--steps", &steps.to_string(), "--window", &p.window.to_string(), "--out", &d]));
    if mirrored(r.model) && !o.no_mirror {
        train.push("--mirror".into());
    }
    if let Some(deg) = cut(o, r.model) {
        train.extend(s(&["--cut-root-jumps", &deg.to_string()]));
    }
    if o.hinge_angles {
        train.push("--hinge-angles".into());
    }
    for (_, file) in o.configs.iter().filter(|(m, _)| *m == r.model) {
        train.extend(s(&["--config", &file.display().to_string()]));
    }
    train.extend(data.clone());
    let mut eval = s(&["eval", &d, "--iwae", &p.iwae.to_string(), "--out", &format!("{d}/eval.json")]);
    eval.extend(data.clone());
    let mut bench = s(&["benchmark", &d, "--windows", &p.windows.to_string()]);
    bench.extend(s(&["--samples", &p.samples.to_string(), "--out", &format!("{d}/benchmark.json")]));
    bench.extend(data.clone());
    let sample = |frames: usize, dir: &str| {
        let mut v = s(&["sample", &d, "--n", &p.gen_n.to_string(), "--frames", &frames.to_string()]);
        if dir == "samples_long" {
            v.extend(s(&["--tail", &p.gen_tail_frames.to_string()]));
        }
        if let Some(b) = o.burn_in {
            v.extend(s(&["--burn-in", &b.to_string()]));
        }
        v.extend(s(&["--write", &p.gen_write.to_string()]));
        v.extend(s(&["--out", &format!("{d}/{dir}")]));
        v.extend(data.clone());
        v
    };
    let mut out = vec![
        ("train", train),
        ("eval", eval),
        ("benchmark", bench),
        ("sample", sample(p.gen_frames, "samples")),
        ("sample-short", sample(p.gen_short_frames, "samples_short")),
        ("sample-long", sample(p.gen_long_frames, "samples_long")),
    ];
    for (action, folder) in PREDICTED_ACTIONS {
        let Some(take) = test_take(o.data.as_deref(), action).filter(|_| first_seed) else { continue };
        let mut predict = s(&["predict", &d, "--input", &take.display().to_string()]);
        predict.extend(s(&[
            "--context",
            "25",
            "--horizon",
            "30",
            "--samples",
            "3",
            "--out",
            &format!("{d}/{folder}"),
        ]));
        out.push((folder, predict));
    }
    out
}

fn run_one(bin: &Path, step: &'static str, args: &[String], log: &Path) -> Done {
    let shown = format!("mosyn {}", args.join(" "));
    let t = Instant::now();
    let ok = std::fs::File::create(log)
        .and_then(|f| {
            let e = f.try_clone()?;
            Command::new(bin)
                .args(args)
                .env("RAYON_NUM_THREADS", "1")
                .stdin(Stdio::null())
                .stdout(f)
                .stderr(e)
                .status()
        })
        .map(|s| s.success())
        .unwrap_or(false);
    Done { run: String::new(), step, command: shown, seconds: t.elapsed().as_secs_f64(), ok }
}

fn unix_now() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0)
}

fn git_revision() -> String {
    Command::new("git")
        .args(["rev-parse", "HEAD"])
        .current_dir(root())
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".into())
}

/// Writes `experiment.json`: the choices, every command with its wall time and status, the revision.
fn write_record(
    g: &Grid,
    o: &Options,
    done: &[Done],
    wall: f64,
    jobs: usize,
    slurm: Option<SlurmRecord>,
) -> Result<(), String> {
    let (out, p) = (&g.out, &g.p);
    // Times to the hundredth of a second: the record is read by people as well as by `mosyn report`.
    let hundredths = |x: f64| (x * 100.0).round() / 100.0;
    let record = ExperimentRecord {
        preset: p.name.to_string(),
        launcher: if slurm.is_some() { "slurm" } else { "local" }.to_string(),
        slurm,
        data: o.data.clone(),
        git_revision: git_revision(),
        finished_unix: unix_now(),
        jobs,
        wall_seconds: (wall * 10.0).round() / 10.0,
        settings: Settings {
            steps: o.steps.unwrap_or(p.steps),
            iwae: p.iwae,
            windows: p.windows,
            samples: p.samples,
            gen_n: p.gen_n,
            gen_write: p.gen_write,
            gen_frames: p.gen_frames,
            gen_short_frames: p.gen_short_frames,
            gen_long_frames: p.gen_long_frames,
            gen_tail_frames: p.gen_tail_frames,
        },
        runs: g
            .runs
            .iter()
            .map(|r| RunEntry {
                id: r.id.clone(),
                model: r.model,
                bands: r.bands,
                seed: r.seed,
                dir: r.dir.clone(),
            })
            .collect(),
        commands: done
            .iter()
            .map(|d| CommandRecord {
                run: d.run.clone(),
                step: d.step.to_string(),
                command: d.command.clone(),
                seconds: hundredths(d.seconds),
                ok: d.ok,
            })
            .collect(),
    };
    let text = serde_json::to_string_pretty(&record).map_err(|e| format!("experiment.json: {e}"))?;
    crate::write_file(&out.join("experiment.json"), format!("{text}\n"))
}

/// What every launcher needs: the preset, the steps, the seeds, the experiment folder, the built binary and
/// the runs.
struct Grid {
    p: Preset,
    steps: usize,
    seeds: Vec<u64>,
    out: PathBuf,
    bin: PathBuf,
    runs: Vec<Run>,
}

fn grid(o: &Options) -> Result<Grid, String> {
    let p = *PRESETS
        .iter()
        .find(|p| p.name == o.preset.name())
        .ok_or_else(|| format!("no preset '{}'", o.preset.name()))?;
    if o.bands.is_empty() || o.bands.contains(&0) {
        return Err("--bands needs band counts of at least 1".into());
    }
    for (i, (m, _)) in o.configs.iter().enumerate() {
        if o.configs[..i].iter().any(|(n, _)| n == m) {
            return Err(format!("--config names {} twice: one configuration per model", m.name()));
        }
    }
    let seeds = o.seeds.clone().unwrap_or_else(|| p.seeds.to_vec());
    let steps = o.steps.unwrap_or(p.steps);
    let out = o.out.clone().unwrap_or_else(|| root().join("target/experiments").join(p.name));
    let out =
        if out.is_absolute() { out } else { std::env::current_dir().map_err(|e| e.to_string())?.join(out) };
    std::fs::create_dir_all(out.join("runs")).map_err(|e| format!("{}: {e}", out.display()))?;
    // The binary, built once (a first release build takes minutes: say so).
    eprintln!("building mosyn (release) ...");
    let built = Instant::now();
    let mut build = cargo();
    build.args(["build", "--release", "-p", "mosyn", "--quiet"]);
    let status = build.status().map_err(|e| format!("cargo build: {e}"))?;
    if !status.success() {
        return Err("building mosyn failed".into());
    }
    eprintln!("built in {}", fmt_secs(built.elapsed().as_secs_f64()));
    let bin = root().join("target/release/mosyn");

    let mut runs = Vec::new();
    for &m in &o.models {
        for &k in &o.bands {
            for &s in &seeds {
                let id = format!("{m}-k{k}-s{s}");
                runs.push(Run {
                    model: m,
                    bands: k,
                    seed: s,
                    dir: out.join("runs").join(&id),
                    id,
                    weight: cost(m, k),
                });
            }
        }
    }
    Ok(Grid { p, steps, seeds, out, bin, runs })
}

/// The runs with their commands, for the Slurm launcher.
fn jobs_of(g: &Grid, o: &Options) -> Vec<RunJob> {
    g.runs
        .iter()
        .map(|r| RunJob {
            id: r.id.clone(),
            dir: r.dir.clone(),
            commands: commands(&g.p, o, r, g.steps, g.seeds.first() == Some(&r.seed)),
        })
        .collect()
}

/// The commands each task ran, as `experiment.json` lists them.
fn done_of(jobs: &[RunJob], infos: &[slurm::TaskInfo]) -> Vec<Done> {
    let mut done = Vec::new();
    for (j, t) in jobs.iter().zip(infos) {
        for (step, seconds, rc) in &t.commands {
            let Some((name, args)) = j.commands.iter().find(|c| c.0 == step) else { continue };
            done.push(Done {
                run: j.id.clone(),
                step: name,
                command: format!("mosyn {}", args.join(" ")),
                seconds: *seconds,
                ok: *rc == 0,
            });
        }
    }
    done
}

/// The grid on Slurm: submits the runs that are not complete, waits (unless `--no-wait`), then the report.
fn experiment_slurm(g: &Grid, o: &Options, s: &SlurmOptions) -> Result<(), String> {
    let jobs = jobs_of(g, o);
    let start = Instant::now();
    if ["/tmp", "/var/tmp", "/dev/shm"].iter().any(|t| g.out.starts_with(t)) {
        eprintln!(
            "warning: {} is on a machine-local path, which compute nodes usually do not share (docs/cluster.md)",
            g.out.display()
        );
    }
    let Some((job, n)) = slurm::submit(&g.out, g.p.name, &g.bin, &jobs, s)? else {
        eprintln!("every run in {} is complete: nothing to submit; writing the report", g.out.display());
        return finish_slurm(g, o, &jobs, start);
    };
    eprintln!(
        "experiment '{}': submitted job {job} ({n} of {} runs, {} steps each; {}) -> {}",
        g.p.name,
        jobs.len(),
        g.steps,
        g.out.join("experiment.sbatch").display(),
        g.out.display()
    );
    if s.no_wait {
        eprintln!(
            "not waiting: `cargo xtask experiment --report {}` writes the report once it is done",
            g.out.display()
        );
        return Ok(());
    }
    slurm::wait(&g.out, &g.bin, &jobs, &job)?;
    finish_slurm(g, o, &jobs, start)
}

/// The record and the report of a Slurm grid, from what its tasks left; an error naming each task that failed.
fn finish_slurm(g: &Grid, o: &Options, jobs: &[RunJob], start: Instant) -> Result<(), String> {
    let infos = slurm::collect(&g.out, &g.bin, jobs)?;
    let record = slurm::record(slurm::last_job_id(&g.out).as_deref(), &infos);
    let failures = slurm::failures(&g.out, jobs, &infos);
    for f in &failures {
        eprintln!("  FAILED {f}");
    }
    let pending = infos
        .iter()
        .filter(|t| matches!(t.state.as_str(), "PENDING" | "RUNNING" | "CONFIGURING" | "COMPLETING"))
        .count();
    if pending > 0 {
        return Err(format!(
            "{pending} task(s) still queued or running: write the report once they are done"
        ));
    }
    finish(g, o, done_of(jobs, &infos), start.elapsed().as_secs_f64(), jobs.len(), Some(record))?;
    if failures.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "{} run(s) did not complete; the same command resubmits only those (training resumes from its checkpoint)",
            failures.len()
        ))
    }
}

/// `cargo xtask experiment --report DIR`: the record (for a Slurm grid) and the report from what is there.
pub fn report_later(o: &Options) -> Result<(), String> {
    let g = grid(o)?;
    if o.slurm.is_some() {
        return finish_slurm(&g, o, &jobs_of(&g, o), Instant::now());
    }
    let d = run_one(
        &g.bin,
        "report",
        &["report".to_string(), g.out.display().to_string()],
        &g.out.join("report.log"),
    );
    if d.ok {
        eprintln!("report -> {}", g.out.join("report.md").display());
        Ok(())
    } else {
        Err(format!(
            "mosyn report failed: {}",
            std::fs::read_to_string(g.out.join("report.log")).unwrap_or_default().trim()
        ))
    }
}

/// Writes `experiment.json`, runs the report, writes `experiment.json` again with the report's line, and says
/// how it went.
fn finish(
    g: &Grid,
    o: &Options,
    done: Vec<Done>,
    wall: f64,
    jobs: usize,
    slurm: Option<SlurmRecord>,
) -> Result<(), String> {
    let (p, out) = (&g.p, &g.out);
    // The report reads experiment.json, so it is written before and again after (with the report's own line).
    let report_args = vec!["report".to_string(), out.display().to_string()];
    let mut all = done;
    write_record(g, o, &all, wall, jobs, slurm.clone())?;
    let mut d = run_one(&g.bin, "report", &report_args, &out.join("report.log"));
    d.run = "all".into();
    let report_ok = d.ok;
    all.push(d);
    write_record(g, o, &all, wall, jobs, slurm)?;
    let failed: Vec<String> = all.iter().filter(|d| !d.ok).map(|d| format!("{} {}", d.run, d.step)).collect();
    eprintln!(
        "experiment '{}' finished in {}: {} -> {}",
        p.name,
        fmt_secs(wall),
        if failed.is_empty() { "all runs ok".to_string() } else { format!("FAILED: {}", failed.join(", ")) },
        out.join("report.md").display()
    );
    if !report_ok {
        let log = std::fs::read_to_string(out.join("report.log")).unwrap_or_default();
        return Err(format!("mosyn report failed: {}", log.trim()));
    }
    if failed.is_empty() { Ok(()) } else { Err(format!("{} command(s) failed", failed.len())) }
}

/// Runs the experiment.
pub fn experiment(o: &Options) -> Result<(), String> {
    let g = grid(o)?;
    let args_path = g.out.join("launch.args");
    let text: String = o.args.iter().map(|a| format!("{a}\n")).collect();
    crate::write_file(&args_path, text)?;
    if let Some(s) = &o.slurm {
        return experiment_slurm(&g, o, s);
    }
    let Grid { p, steps, seeds, bin, runs, out } = &g;
    let (p, steps) = (*p, *steps);
    let total_weight: f64 = runs.iter().map(|r| r.weight).sum();
    let jobs = o.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get())).max(1);
    eprintln!(
        "experiment '{}': {} runs ({} x bands {:?} x seeds {:?}), {steps} steps each, {jobs} at a time -> {}",
        p.name,
        runs.len(),
        o.models.iter().map(|m| m.name()).collect::<Vec<_>>().join(", "),
        o.bands,
        seeds,
        out.display()
    );
    let start = Instant::now();
    // The costliest runs first (longest-processing-time order): the last runs to finish are short, so the
    // workers end together.
    let mut order = runs.clone();
    order.sort_by(|a, b| a.weight.total_cmp(&b.weight)); // popped from the end
    let queue = Arc::new(Mutex::new(order));
    let done = Arc::new(Mutex::new(Vec::<Done>::new()));
    let progress = Progress::new(runs.len(), total_weight);
    std::thread::scope(|scope| {
        for _ in 0..jobs.min(runs.len()) {
            let (queue, done, bin, o, seeds, progress) =
                (Arc::clone(&queue), Arc::clone(&done), bin.clone(), o.clone(), seeds.clone(), &progress);
            scope.spawn(move || {
                loop {
                    let Some(r) = queue.lock().map(|mut q| q.pop()).ok().flatten() else { return };
                    progress.started(&r.id);
                    let _ = std::fs::remove_dir_all(&r.dir);
                    let logs = r.dir.with_extension("logs");
                    let _ = std::fs::create_dir_all(&logs);
                    let mut failed = false;
                    let first = seeds.first() == Some(&r.seed);
                    for (step, args) in commands(&p, &o, &r, steps, first) {
                        if failed {
                            break;
                        }
                        let mut d = run_one(&bin, step, &args, &logs.join(format!("{step}.log")));
                        d.run.clone_from(&r.id);
                        failed = !d.ok;
                        if failed {
                            // At once, not at the end.
                            progress.line(&format!(
                                "  {} {step} FAILED ({}): see {}",
                                r.id,
                                d.command,
                                logs.join(format!("{step}.log")).display()
                            ));
                        }
                        if let Ok(mut g) = done.lock() {
                            g.push(d);
                        }
                    }
                    progress.finished(&r.id, !failed, r.weight);
                }
            });
        }
    });
    progress.finish();
    let done =
        Arc::try_unwrap(done).map_err(|_| "runs still held")?.into_inner().map_err(|e| e.to_string())?;
    finish(&g, o, done, start.elapsed().as_secs_f64(), jobs, None)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `--cut-root-jumps` reaches every run's training, `--config MODEL=FILE` only that model's; by default the
    /// VRNN's and STORN's runs are cut and the latent ODE's are not, and `--no-cut` cuts none.
    #[test]
    fn a_cut_reaches_every_run_and_a_config_only_its_model() {
        let o = Options {
            preset: PresetName::Quick,
            data: None,
            models: ModelKind::ALL.to_vec(),
            bands: vec![3],
            seeds: None,
            out: None,
            jobs: None,
            steps: None,
            no_mirror: false,
            cut_root_jumps: Some(500.0),
            no_cut: false,
            hinge_angles: false,
            burn_in: None,
            configs: vec![(ModelKind::Vrnn, PathBuf::from("/x/ar.json"))],
            slurm: None,
            args: Vec::new(),
        };
        let train = |o: &Options, model| {
            let r =
                Run { model, bands: 3, seed: 1, id: "r".into(), dir: PathBuf::from("/runs/r"), weight: 1.0 };
            commands(&PRESETS[1], o, &r, 10, false).remove(0).1.join(" ")
        };
        let (vrnn, storn) = (train(&o, ModelKind::Vrnn), train(&o, ModelKind::Storn));
        assert!(vrnn.contains("--cut-root-jumps 500") && vrnn.contains("--config /x/ar.json"), "{vrnn}");
        assert!(storn.contains("--cut-root-jumps 500") && !storn.contains("--config"), "{storn}");
        assert!(train(&o, ModelKind::LatentOde).contains("--cut-root-jumps 500"));
        let default = Options { cut_root_jumps: None, ..o.clone() };
        for model in [ModelKind::Vrnn, ModelKind::Storn] {
            assert!(train(&default, model).contains("--cut-root-jumps 1000"), "{model:?}");
        }
        assert!(!train(&default, ModelKind::LatentOde).contains("--cut-root-jumps"));
        let none = Options { no_cut: true, ..default };
        assert!(ModelKind::ALL.iter().all(|m| !train(&none, *m).contains("--cut-root-jumps")));
        // Two configurations for one model: refused before anything runs.
        let twice = Options { configs: vec![o.configs[0].clone(), o.configs[0].clone()], ..o.clone() };
        let err = grid(&twice).err().expect("refused");
        assert!(err.contains("--config names vrnn twice"), "{err}");
    }
}
