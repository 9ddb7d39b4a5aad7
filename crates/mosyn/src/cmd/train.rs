//! `mosyn train`: train a banded generative model; the run folder gets `config.json`, `model.safetensors` (best
//! validation weights), `checkpoint/` (last), `metrics.jsonl` and `summary.json`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use mosyn_bands::{Boundary, Filter};
use mosyn_data::{Floor, Representation, RootFrame};
use mosyn_train::{LrSchedule, OptimizerConfig, Trainer, write_text_atomic};

use crate::model_kind::{ModelConfig, ModelKind, Preset, Registered, with_model};
use crate::progress::Progress;
use crate::run::{RunConfig, RunConfigFile, data_dir, git_revision};

/// `--optimizer`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Optimizer {
    /// AdamW, weight decay 1e-4.
    Adamw,
    /// SGD with momentum 0.9.
    Sgd,
}

/// `--schedule`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Schedule {
    /// A constant learning rate.
    Constant,
    /// The paper's: x0.5 every 50 epochs.
    Step,
    /// Cosine over the run's steps.
    Cosine,
}

/// Arguments of `train`.
#[derive(clap::Args, Debug, Default)]
pub struct Args {
    /// Model.
    #[arg(long, value_enum)]
    pub model: Option<ModelKind>,
    /// Data folder (CMU layout or BVH folder); default: the embedded CMU set.
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Number of bands k.
    #[arg(long)]
    pub bands: Option<usize>,
    /// Smoothing filter.
    #[arg(long)]
    pub filter: Option<Filter>,
    /// Boundary rule.
    #[arg(long)]
    pub boundary: Option<Boundary>,
    /// Rotation representation: euler (unwrapped), expmap, quat, stored.
    #[arg(long)]
    pub repr: Option<Representation>,
    /// The root: ground (the default: the height of the body's lowest point and the tilt absolute, turning and
    /// horizontal steps per frame in the body's heading), heading (the same with the root's own height, as runs
    /// made before ground) or world (the stored absolute root, as runs made before the heading frame).
    #[arg(long)]
    pub root: Option<RootFrame>,
    /// Where a heading-frame root's floor is: level (the default: every window, context and take stands at
    /// height 0, whatever floor height it was captured at) or stored (as captured, as runs made before the
    /// choice). The world root is always as stored.
    #[arg(long)]
    pub floor: Option<Floor>,
    /// Keep every n-th frame.
    #[arg(long)]
    pub downsample: Option<usize>,
    /// Window length in frames.
    #[arg(long)]
    pub window: Option<usize>,
    /// Frames between windows.
    #[arg(long)]
    pub stride: Option<usize>,
    /// Also train on every training take's mirror image (left and right exchanged): twice the training
    /// windows. The skeleton's halves must mirror each other at rest (the CMU set and CMU BVH files do).
    #[arg(long)]
    pub mirror: bool,
    /// Cut the training takes where the body's root turns faster than this many degrees a second between two
    /// frames (recording glitches; 1000 is 33 degrees a frame at 30 frames/s), so that no training window spans
    /// one. Validation and test takes and the model space stay as recorded (docs/data.md).
    #[arg(long, value_name = "DEGREES_PER_SECOND")]
    pub cut_root_jumps: Option<f64>,
    /// Model the root's horizontal steps companded (the square root of their length, direction kept): a planted
    /// foot's zero step and a landing foot's large one average to less sliding. Another model space
    /// (docs/data.md, "The ground frame").
    #[arg(long)]
    pub compand_steps: bool,
    /// Model every hinge joint (the CMU knees, elbows, wrists, fingers and toes) by its one angle about its
    /// axis: it cannot be drawn turning about another. Another model space (docs/data.md, "Hinge joints").
    #[arg(long)]
    pub hinge_angles: bool,
    /// Windows per step.
    #[arg(long)]
    pub batch: Option<usize>,
    /// Epochs.
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Total steps (ends training instead of --epochs; with --resume, the new total).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Learning rate.
    #[arg(long)]
    pub lr: Option<f64>,
    /// Optimiser.
    #[arg(long, value_enum)]
    pub optimizer: Option<Optimizer>,
    /// Learning-rate schedule.
    #[arg(long, value_enum)]
    pub schedule: Option<Schedule>,
    /// KL warm-up steps.
    #[arg(long)]
    pub kl_warmup: Option<usize>,
    /// Early stopping after this many epochs without a better validation sequence ELBO.
    #[arg(long)]
    pub patience: Option<usize>,
    /// Seed of weights, batches and noise.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Model size preset: small, paper, seed (latent-ode); small, dvae, large (vrnn, storn). With --config, the
    /// fields its model_config names are laid over the preset's.
    #[arg(long, value_enum)]
    pub preset: Option<Preset>,
    /// A JSON run configuration (any of the fields of config.json); flags override it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The run folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Continue the run in --out from its checkpoint: only --steps / --epochs may change; other flags must equal
    /// the run's (so the original command line with --resume appended works).
    #[arg(long)]
    pub resume: bool,
}

/// A `--config` file, as written (its `model_config` may name only some fields).
fn read_config_file(p: &Path) -> Result<RunConfigFile> {
    let text = std::fs::read_to_string(p).with_context(|| format!("{}: cannot read", p.display()))?;
    serde_json::from_str::<RunConfigFile>(&text)
        .with_context(|| format!("{}: not a valid run configuration", p.display()))
}

/// A configuration as written, typed; `source` names where it came from.
fn typed(f: RunConfigFile, source: &Path) -> Result<RunConfig> {
    RunConfig::try_from(f).map_err(|e| anyhow::anyhow!("{}: {e}", source.display()))
}

/// The run configuration from defaults, preset, config file and flags (in that order of precedence). With
/// `--preset`, the fields the file's `model_config` names are laid over the preset's (a file that names only
/// `input_noise` gets every other setting from the preset, not the serde defaults that old runs read as).
fn build_config(a: &Args) -> Result<RunConfig> {
    let Some(p) = &a.config else {
        let mut c = RunConfig::default();
        apply_flags(&mut c, a)?;
        return Ok(c);
    };
    let file = read_config_file(p)?;
    let named = file.model_config.as_object().cloned().unwrap_or_default();
    let mut c = typed(file, p)?;
    let file_model = c.model();
    apply_flags(&mut c, a)?;
    if a.preset.is_some() && c.model() == file_model && !named.is_empty() {
        let mut merged = c.model_config.to_json();
        if let Some(m) = merged.as_object_mut() {
            m.extend(named);
        }
        c.model_config = ModelConfig::from_json(c.model(), merged)
            .with_context(|| format!("{}: model_config over the preset", p.display()))?;
    }
    Ok(c)
}

/// The command line's flags over `c`.
fn apply_flags(c: &mut RunConfig, a: &Args) -> Result<()> {
    if let Some(m) = a.model
        && m != c.model()
    {
        // Another model's settings do not carry over; only its defaults (or a preset's) may be replaced.
        if a.preset.is_none() && c.model_config != ModelConfig::default_of(c.model()) {
            bail!(
                "the configuration's model_config is {}'s; --model {m} needs its own (leave it out, or use --preset)",
                c.model()
            );
        }
        c.model_config = ModelConfig::default_of(m);
    }
    if let Some(p) = a.preset {
        c.model_config = ModelConfig::preset(c.model(), p).map_err(anyhow::Error::msg)?;
    }
    let d = &mut c.dataset;
    if let Some(v) = a.repr {
        d.representation = v;
    }
    if let Some(v) = a.root {
        d.root = v;
    }
    if let Some(v) = a.floor {
        d.floor = v;
    }
    if let Some(v) = a.downsample {
        d.downsample = v;
    }
    if let Some(v) = a.window {
        d.window = v;
    }
    if let Some(v) = a.stride {
        d.stride = v;
    }
    if a.mirror {
        d.mirror = true;
    }
    if let Some(v) = a.cut_root_jumps {
        d.cut_root_jumps = Some(v);
    }
    if a.compand_steps {
        d.compand_steps = true;
    }
    if a.hinge_angles {
        d.hinge_angles = true;
    }
    if let Some(v) = a.bands {
        c.bands.bands = v;
    }
    if let Some(v) = a.filter {
        c.bands.filter = v;
    }
    if let Some(v) = a.boundary {
        c.bands.boundary = v;
    }
    let t = &mut c.train;
    if let Some(v) = a.batch {
        t.batch_size = v;
    }
    if let Some(v) = a.epochs {
        t.epochs = v;
    }
    if a.steps.is_some() {
        t.steps = a.steps;
    }
    if let Some(v) = a.lr {
        t.lr = v;
    }
    if let Some(v) = a.kl_warmup {
        t.kl_warmup_steps = v;
    }
    if a.patience.is_some() {
        t.patience = a.patience;
    }
    if let Some(v) = a.seed {
        t.seed = v;
    }
    if let Some(o) = a.optimizer {
        t.optimizer = match o {
            Optimizer::Adamw => OptimizerConfig::default(),
            Optimizer::Sgd => OptimizerConfig::sgd(),
        };
    }
    if let Some(s) = a.schedule {
        t.schedule = match s {
            Schedule::Constant => LrSchedule::Constant,
            Schedule::Step => LrSchedule::paper(),
            Schedule::Cosine => {
                LrSchedule::Cosine { steps: t.steps.unwrap_or(0), min_factor: 0.05, warmup: 0 }
            }
        };
    }
    if a.data.is_some() {
        c.data.clone_from(&a.data);
    }
    Ok(())
}

/// The first field where two configurations differ (a dotted path), with both values.
fn first_difference(
    path: &str,
    saved: &serde_json::Value,
    given: &serde_json::Value,
) -> Option<(String, String, String)> {
    use serde_json::Value;
    match (saved, given) {
        (Value::Object(x), Value::Object(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            keys.into_iter().find_map(|k| {
                let at = if path.is_empty() { k.clone() } else { format!("{path}.{k}") };
                first_difference(&at, x.get(k).unwrap_or(&Value::Null), y.get(k).unwrap_or(&Value::Null))
            })
        }
        _ if saved == given => None,
        _ => Some((path.to_string(), saved.to_string(), given.to_string())),
    }
}

/// With `--resume`: the run's own `config.json`, with `--steps` / `--epochs` as given. Every other flag (and a
/// `--config` file) must agree with it, so the original command line with `--resume` appended works; a flag that
/// differs is refused, naming the field, the saved value and the given one.
fn resume_config(a: &Args) -> Result<RunConfig> {
    let saved = RunConfig::load(&a.out)?;
    let mut given = match &a.config {
        Some(p) => {
            // A config file names some model fields; the saved config has them all (defaults filled in), so
            // the file's are laid over the saved ones before it is typed.
            let mut file = read_config_file(p)?;
            if let (Some(had), Some(named)) =
                (saved.model_config.to_json().as_object(), file.model_config.as_object())
                && file.model == saved.model()
            {
                let mut merged = had.clone();
                merged.extend(named.iter().map(|(k, v)| (k.clone(), v.clone())));
                file.model_config = serde_json::Value::Object(merged);
            }
            typed(file, p)?
        }
        None => saved.clone(),
    };
    apply_flags(&mut given, a)?;
    let mut c = saved.clone();
    c.train.steps = given.train.steps;
    c.train.epochs = given.train.epochs;
    // What the flags may not change: everything but the length and the record of how the run was made. A
    // cosine schedule keeps the length it was made for.
    if let (LrSchedule::Cosine { .. }, LrSchedule::Cosine { .. }) =
        (&saved.train.schedule, &given.train.schedule)
    {
        given.train.schedule = saved.train.schedule.clone();
    }
    given.command.clone_from(&saved.command);
    given.git_revision.clone_from(&saved.git_revision);
    given.data_checksum.clone_from(&saved.data_checksum);
    given.version.clone_from(&saved.version);
    if let Some((field, was, now)) =
        first_difference("", &serde_json::to_value(&c)?, &serde_json::to_value(&given)?)
    {
        bail!(
            "{}: with --resume only --steps and --epochs may change, but {field} would be {now} (the run has {was})",
            a.out.join("config.json").display()
        );
    }
    Ok(c)
}

fn train<M: Registered>(a: &Args, mut c: RunConfig) -> Result<()> {
    let model_cfg: M::Config = c.model_config::<M>()?.clone();
    let source = if a.resume {
        a.out.join("config.json").display().to_string()
    } else {
        a.config.as_ref().map_or_else(|| "the command line".into(), |p| p.display().to_string())
    };
    c.train.validate().map_err(anyhow::Error::msg)?;
    c.bands.validate()?;
    c.check(&source)?;
    let data = c.dataset(None)?;
    let td = mosyn_train::TrainData::from_dataset(&data, c.bands)?;
    c.check_size::<M>(&model_cfg, td.dims(), &source)?;
    if let LrSchedule::Cosine { steps: 0, .. } = c.train.schedule {
        let total = c.train.steps.unwrap_or(c.train.epochs * td.train.len().div_ceil(c.train.batch_size));
        c.train.schedule = LrSchedule::Cosine { steps: total, min_factor: 0.05, warmup: 0 };
    }
    std::fs::create_dir_all(&a.out).with_context(|| format!("{}: cannot create", a.out.display()))?;
    let run_json = serde_json::to_value(&c)?;
    // Said once the run (and, resuming, its checkpoint) has loaded, so a refused run prints one line.
    let about = format!(
        "mosyn train: {} x {} bands on {} ({} train / {} valid windows of {} frames, {} dims at {:.1} fps) -> {}",
        c.model(),
        c.bands.bands,
        data_dir(c.data.as_deref())?.display(),
        td.train.len(),
        td.valid.len(),
        c.dataset.window,
        td.dims(),
        td.fps,
        a.out.display()
    );
    let text = serde_json::to_string_pretty(&run_json)?;
    let mut trainer = if a.resume {
        Trainer::<M>::resume(&model_cfg, td, c.train.clone(), &a.out, run_json)?
    } else {
        Trainer::<M>::new(&model_cfg, td, c.train.clone(), Some(&a.out), run_json)?
    };
    // Only once the run (and, resuming, its checkpoint) has loaded: a failed resume leaves config.json as it was.
    write_text_atomic(&a.out.join("config.json"), &text)?;
    if a.resume {
        eprintln!("{about}, resuming at step {}", trainer.state().step);
    } else {
        eprintln!("{about}");
    }
    let mut progress = Progress::new();
    let result = trainer.run(&mut progress);
    progress.finish();
    let s = result?;
    let valid = s.valid.as_ref().map_or("no validation takes".to_string(), |v| {
        let base = s.valid_baseline.map_or(String::new(), |b| format!(" (per-dim Gaussian {b:.4})"));
        format!("valid band ELBO {:.4}, sequence ELBO {:.4}{base}", v.band_elbo, v.sequence_elbo)
    });
    // What the run cost: steps per second over the whole run (validation included) and the process's peak
    // resident memory, for `cargo xtask bench`.
    let rss = peak_rss_mb();
    let resources = serde_json::json!({
        "steps": s.steps,
        "seconds": s.seconds,
        "steps_per_second": s.steps as f64 / s.seconds.max(1e-9),
        "peak_rss_mb": rss,
        "threads": std::env::var("RAYON_NUM_THREADS").ok(),
    });
    write_text_atomic(&a.out.join("resources.json"), &serde_json::to_string_pretty(&resources)?)?;
    let shrunk = s.noise_shrinkage.map_or(String::new(), |a| format!("; noise correlation shrunk by {a}"));
    crate::emit(&format!(
        "{} steps, {} epochs ({}), {:.1} s; train band ELBO {:.4}, sequence ELBO {:.4}; {valid} (nats per frame-dimension){shrunk}\n",
        s.steps, s.epochs, s.stopped, s.seconds, s.train.band_elbo, s.train.sequence_elbo
    ))
}

/// The process's peak resident memory in MiB (`VmHWM` of `/proc/self/status`; `None` where there is none).
fn peak_rss_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// Runs training (or resumes it).
pub fn run(a: &Args) -> Result<()> {
    let c = if a.resume {
        resume_config(a)?
    } else {
        let mut c = build_config(a)?;
        c.command = std::env::args().collect();
        c.git_revision = git_revision();
        c.data_checksum = mosyn_data::folder_checksum(&data_dir(c.data.as_deref())?)?;
        c
    };
    with_model!(c.model(), M => train::<M>(a, c))
}

#[cfg(test)]
mod tests {
    use super::*;
    use mosyn_vrnn::VrnnConfig;

    /// `--preset` with a `--config` whose model_config names one field: that field from the file, every other
    /// from the preset; without `--preset` the file reads as written (what it leaves out at the serde defaults
    /// that runs made before a field read as); another `--model` takes the preset alone.
    #[test]
    fn a_preset_fills_what_the_config_file_leaves_out() {
        let dir = std::env::temp_dir().join(format!("mosyn-train-preset-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("c.json");
        std::fs::write(&file, r#"{"model": "vrnn", "model_config": {"input_noise": 0.0}}"#).unwrap();
        let args = |preset, model| Args {
            config: Some(file.clone()),
            preset,
            model,
            out: dir.join("run"),
            ..Args::default()
        };
        for (preset, base) in [(Preset::Small, VrnnConfig::default()), (Preset::Dvae, VrnnConfig::dvae())] {
            let c = build_config(&args(Some(preset), None)).unwrap();
            assert_eq!(
                c.model_config,
                ModelConfig::Vrnn(VrnnConfig { input_noise: 0.0, ..base }),
                "{preset:?}"
            );
        }
        let c = build_config(&args(None, None)).unwrap();
        let ModelConfig::Vrnn(v) = c.model_config else { panic!("a vrnn file gives a vrnn") };
        assert!(v.input_noise == 0.0 && !v.residual && !v.carry, "read as written: {v:?}");
        let c = build_config(&args(Some(Preset::Small), Some(ModelKind::Storn))).unwrap();
        assert_eq!(c.model_config, ModelConfig::preset(ModelKind::Storn, Preset::Small).unwrap());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
