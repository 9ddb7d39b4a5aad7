//! A run folder: its configuration (`config.json`), and rebuilding from it the dataset, the windows and the
//! trained model.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use candle_core::{DType, Device};
use mosyn_bands::BandSpec;
use mosyn_data::{Dataset, DatasetConfig, Split, load_collection};
use mosyn_elbo::ParamStore;
use mosyn_train::TrainConfig;
use ndarray::Array2;

use crate::model_kind::{ModelConfig, ModelKind, Registered};

/// Everything that defines a run; written to `RUN_DIR/config.json`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "RunConfigFile", into = "RunConfigFile")]
pub struct RunConfig {
    /// The model and its configuration (in the file: `model`, its name, and `model_config`).
    pub model_config: ModelConfig,
    /// The decomposition.
    pub bands: BandSpec,
    /// How the data became windows.
    pub dataset: DatasetConfig,
    /// The data folder (`None`: the embedded CMU set).
    pub data: Option<PathBuf>,
    /// Training.
    pub train: TrainConfig,
    /// The command line that made the run (set by `mosyn train`).
    pub command: Vec<String>,
    /// `git rev-parse HEAD` of the source tree, when known.
    pub git_revision: String,
    /// Checksum of the data folder.
    pub data_checksum: String,
    /// mosyn's version.
    pub version: String,
}

/// `config.json` as it is written: the model's name beside its configuration's JSON object, which is read by
/// that model's type ([`ModelConfig::from_json`]). Fields a file leaves out take [`RunConfig::default`]'s.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunConfigFile {
    /// The model's name.
    pub model: ModelKind,
    /// The model's own configuration (an empty object: the model's default).
    pub model_config: serde_json::Value,
    /// See [`RunConfig::bands`].
    pub bands: BandSpec,
    /// See [`RunConfig::dataset`].
    pub dataset: DatasetConfig,
    /// See [`RunConfig::data`].
    pub data: Option<PathBuf>,
    /// See [`RunConfig::train`].
    pub train: TrainConfig,
    /// See [`RunConfig::command`].
    pub command: Vec<String>,
    /// See [`RunConfig::git_revision`].
    pub git_revision: String,
    /// See [`RunConfig::data_checksum`].
    pub data_checksum: String,
    /// See [`RunConfig::version`].
    pub version: String,
}

impl Default for RunConfigFile {
    fn default() -> Self {
        RunConfig::default().into()
    }
}

impl TryFrom<RunConfigFile> for RunConfig {
    type Error = String;
    fn try_from(f: RunConfigFile) -> std::result::Result<Self, String> {
        let model_config = ModelConfig::from_json(f.model, f.model_config)
            .map_err(|e| format!("model_config of {}: {e}", f.model))?;
        Ok(RunConfig {
            model_config,
            bands: f.bands,
            dataset: f.dataset,
            data: f.data,
            train: f.train,
            command: f.command,
            git_revision: f.git_revision,
            data_checksum: f.data_checksum,
            version: f.version,
        })
    }
}

impl From<RunConfig> for RunConfigFile {
    fn from(c: RunConfig) -> Self {
        RunConfigFile {
            model: c.model_config.kind(),
            model_config: c.model_config.to_json(),
            bands: c.bands,
            dataset: c.dataset,
            data: c.data,
            train: c.train,
            command: c.command,
            git_revision: c.git_revision,
            data_checksum: c.data_checksum,
            version: c.version,
        }
    }
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            model_config: ModelConfig::default(),
            bands: BandSpec::default(),
            // 30 frames/s, windows of ~1 s every 0.27 s.
            dataset: DatasetConfig { downsample: 2, window: 32, stride: 8, ..DatasetConfig::default() },
            data: None,
            train: TrainConfig { lr: 3e-3, kl_warmup_steps: 300, ..TrainConfig::default() },
            command: Vec::new(),
            git_revision: String::new(),
            data_checksum: String::new(),
            version: env!("CARGO_PKG_VERSION").into(),
        }
    }
}

/// What `sample` and `predict` share: where to write, which weights, which draws.
#[derive(clap::Args, Debug)]
pub struct DrawArgs {
    /// Write draws: for the VRNN and STORN the frames they fed back while generating (their ancestral samples),
    /// for the latent ODE each frame's Gaussian drawn from (default: the mean of each Gaussian, the paper's
    /// "maximum likelihood" sequences).
    #[arg(long)]
    pub noise: bool,
    /// Seed of the latent draws.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Data folder (default: the run's).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Use the last checkpoint's weights instead of the best validation weights.
    #[arg(long)]
    pub last: bool,
    /// The VRNN's and STORN's base band carries at most this much of its previous frame while they generate
    /// (a number in (0, 1], or `off` for the carry as learned; docs/training.md, "Long samples").
    #[arg(long, default_value_t = CarryLimit::DEFAULT)]
    pub carry_limit: CarryLimit,
    /// Draw the banded VRNN's and STORN's texture bands from their Gaussians too (by default they feed back
    /// their means and only the base band is drawn: docs/training.md, "Texture means").
    #[arg(long)]
    pub texture_noise: bool,
}

impl DrawArgs {
    /// The generation context these choices make: the seed, the carry limit and the texture means.
    pub fn ctx(&self) -> mosyn_elbo::ElboCtx {
        mosyn_elbo::ElboCtx {
            carry_limit: self.carry_limit.0,
            texture_means: !self.texture_noise,
            ..mosyn_elbo::ElboCtx::eval(self.seed)
        }
    }
}

/// `--carry-limit`: the largest carry coefficient of a recurrent model's base band while it feeds back its own
/// draws ([`mosyn_elbo::ElboCtx::carry_limit`]), or none.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CarryLimit(pub Option<f64>);

impl CarryLimit {
    /// 0.985: a deviation of the base band from the training mean halves in 46 frames without the model's
    /// push; 512-frame samples stay in the data's range (docs/training.md, "Long samples").
    pub const DEFAULT: CarryLimit = CarryLimit(Some(0.985));
}

impl std::str::FromStr for CarryLimit {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "off" {
            return Ok(CarryLimit(None));
        }
        match s.parse::<f64>() {
            Ok(v) if v > 0.0 && v <= 1.0 => Ok(CarryLimit(Some(v))),
            _ => Err(format!("{s:?}: a carry limit is a number in (0, 1] or `off`")),
        }
    }
}

impl std::fmt::Display for CarryLimit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.0 {
            Some(v) => write!(f, "{v}"),
            None => f.write_str("off"),
        }
    }
}

/// The data folder a run uses: `--data`, or the embedded CMU set.
pub fn data_dir(data: Option<&Path>) -> Result<PathBuf> {
    match data {
        Some(d) => Ok(d.to_path_buf()),
        None => mosyn_data::paths::embedded_cmu().context(
            "the embedded CMU data (fixtures/cmu) was not found; pass --data DIR or set MOSYN_FIXTURES",
        ),
    }
}

/// The git revision of the source tree this binary was built from, if it is a git checkout.
pub fn git_revision() -> String {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    std::process::Command::new("git")
        .arg("-C")
        .arg(root)
        .args(["rev-parse", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_default()
}

/// The most parameters a run's model may have unless `MOSYN_MAX_PARAMS` says otherwise (the paper-sized presets
/// have a few million).
pub const DEFAULT_MAX_PARAMS: usize = 50_000_000;

/// The most frames one training step may hold unless `MOSYN_MAX_STEP_FRAMES` says otherwise (the presets hold
/// 2,048 to 19,200).
pub const DEFAULT_MAX_STEP_FRAMES: usize = 1_000_000;

/// The most bytes one training step's activations may take unless `MOSYN_MAX_STEP_BYTES` says otherwise (the
/// presets estimate 30 to 400 MiB).
pub const DEFAULT_MAX_STEP_BYTES: usize = 8 << 30;

const GIB: f64 = (1u64 << 30) as f64;

/// A limit from the environment variable `name`, or `default`.
fn env_limit(name: &str, default: usize) -> Result<usize> {
    match std::env::var(name) {
        Ok(v) => v.parse().with_context(|| format!("{name}={v}: not a number")),
        Err(_) => Ok(default),
    }
}

impl RunConfig {
    /// Whether a context's texture means ([`mosyn_elbo::ElboCtx::texture_means`]) change what this run
    /// generates: a banded model that feeds back its draws.
    pub fn has_texture_means(&self, texture_means: bool) -> bool {
        texture_means && self.bands.bands > 1 && self.model().feeds_back_draws()
    }

    /// Reads `RUN_DIR/config.json`.
    pub fn load(run_dir: &Path) -> Result<RunConfig> {
        let path = run_dir.join("config.json");
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("{}: cannot read (is this a run folder?)", path.display()))?;
        let c: RunConfig = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a mosyn run configuration", path.display()))?;
        c.check(&path.display().to_string())?;
        Ok(c)
    }

    /// Checks a configuration before any work (`source` names where it came from, for the message): the
    /// training settings and the decomposition validate, and one training step holds at most
    /// `MOSYN_MAX_STEP_FRAMES` frames (default [`DEFAULT_MAX_STEP_FRAMES`]), `batch_size x window`, so that a
    /// step's memory is bounded as the parameter count is ([`RunConfig::check_size`]).
    pub fn check(&self, source: &str) -> Result<()> {
        self.train.validate().map_err(|e| anyhow::anyhow!("{source}: {e}"))?;
        self.bands.validate().map_err(|e| anyhow::anyhow!("{source}: {e}"))?;
        let limit = env_limit("MOSYN_MAX_STEP_FRAMES", DEFAULT_MAX_STEP_FRAMES)?;
        let (b, w) = (self.train.batch_size, self.dataset.window);
        match b.checked_mul(w) {
            Some(f) if f <= limit => Ok(()),
            f => bail!(
                "{source}: a training step of batch_size {b} x window {w} = {} frames is over the limit of {limit} \
                 (raise it with MOSYN_MAX_STEP_FRAMES=N)",
                f.map_or_else(|| "more than 2^64".to_string(), |f| f.to_string())
            ),
        }
    }

    /// The dataset (rebuilt from the data folder, or `data` instead).
    pub fn dataset(&self, data: Option<&Path>) -> Result<Dataset> {
        let dir = data_dir(data.or(self.data.as_deref()))?;
        let collection = load_collection(&dir)?;
        Ok(Dataset::build(collection, self.dataset.clone())?)
    }

    /// The model's dtype.
    pub fn dtype(&self) -> DType {
        if self.train.f64 { DType::F64 } else { DType::F32 }
    }

    /// The run's model.
    pub fn model(&self) -> ModelKind {
        self.model_config.kind()
    }

    /// The model's configuration as `M`'s type (a run of another model is refused).
    pub fn model_config<M: Registered>(&self) -> Result<&M::Config> {
        M::config(&self.model_config)
            .with_context(|| format!("the run is of {}, not {}", self.model(), M::KIND))
    }

    /// Refuses a model configuration that asks for more parameters than `MOSYN_MAX_PARAMS` (default
    /// [`DEFAULT_MAX_PARAMS`]), counted without allocating them; `file` is the configuration's file, for the
    /// message.
    ///
    /// The memory one training step needs is bounded as well: `batch_size x window` frames, each through the
    /// model's activations per frame ([`mosyn_elbo::ModelSize`]), kept for the backward pass (twice: values
    /// and gradients), at most `MOSYN_MAX_STEP_BYTES` (default [`DEFAULT_MAX_STEP_BYTES`]).
    pub fn check_size<M: Registered>(&self, cfg: &M::Config, dims: usize, source: &str) -> Result<usize> {
        let limit = env_limit("MOSYN_MAX_PARAMS", DEFAULT_MAX_PARAMS)?;
        let size = ParamStore::size_within(limit, self.dtype(), &Device::Cpu, |vb| {
            M::new(cfg, &self.bands, dims, vb)
        })
        .with_context(|| {
            format!(
                "{source}: model_config of {} is too large (raise the limit with MOSYN_MAX_PARAMS=N)",
                self.model()
            )
        })?;
        let frames = self.train.batch_size.saturating_mul(self.dataset.window);
        let bytes = frames
            .saturating_mul(size.activations_per_frame)
            .saturating_mul(self.dtype().size_in_bytes())
            .saturating_mul(2);
        let max = env_limit("MOSYN_MAX_STEP_BYTES", DEFAULT_MAX_STEP_BYTES)?;
        if bytes > max {
            bail!(
                "{source}: one training step of model_config of {} would hold about {:.1} GiB ({frames} frames x {} \
                 values a frame), over the limit of {:.1} GiB (raise it with MOSYN_MAX_STEP_BYTES=N)",
                self.model(),
                bytes as f64 / GIB,
                size.activations_per_frame,
                max as f64 / GIB
            );
        }
        Ok(size.params)
    }

    /// The run's model with its best validation weights (`model.safetensors`), or with `last`, the last
    /// checkpoint's (`checkpoint/model.safetensors`).
    pub fn load_model<M: Registered>(
        &self,
        run_dir: &Path,
        dims: usize,
        last: bool,
    ) -> Result<(M, ParamStore)> {
        let file = run_dir.join("config.json").display().to_string();
        let cfg = self.model_config::<M>().context(file.clone())?;
        self.check_size::<M>(cfg, dims, &file)?;
        let mut store = ParamStore::new(self.train.seed);
        let model = M::new(cfg, &self.bands, dims, store.var_builder(self.dtype(), &Device::Cpu))?;
        let weights = if last {
            run_dir.join("checkpoint/model.safetensors")
        } else {
            run_dir.join("model.safetensors")
        };
        store.load(&weights).with_context(|| format!("{}: cannot load the weights", weights.display()))?;
        if let Some(name) = store.first_non_finite()? {
            bail!("{}: tensor {name} holds non-finite values (NaN or infinity)", weights.display());
        }
        Ok((model, store))
    }
}

/// Every window of a split's recorded takes (not the training takes' mirror images), owned.
pub fn windows(d: &Dataset, split: Split) -> Result<Vec<Array2<f64>>> {
    Ok(d.recorded_windows(split)
        .into_iter()
        .map(|w| d.window(split, w))
        .collect::<mosyn_data::Result<_>>()?)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Configurations written by earlier revisions (`fixtures/runs`) load as their model's typed configuration
    /// and are written back as they were, field for field; one written before a model's later fields (or the
    /// floor) reads them as off, as it was trained; an unknown model or field is refused by name.
    #[test]
    fn configs_written_before_keep_loading() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/runs");
        let cases = [
            ("latent-ode-d6ad511.json", ModelKind::LatentOde),
            ("latent-ode-e35c9eb.json", ModelKind::LatentOde),
            ("vrnn-37510af.json", ModelKind::Vrnn),
            ("storn-37510af.json", ModelKind::Storn),
            ("vrnn-bb1c9a6.json", ModelKind::Vrnn),
            ("vrnn-80526c1.json", ModelKind::Vrnn),
        ];
        for (file, kind) in cases {
            let text = std::fs::read_to_string(dir.join(file)).unwrap();
            let c: RunConfig = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{file}: {e}"));
            assert_eq!(c.model(), kind, "{file}");
            let written: serde_json::Value = serde_json::from_str(&text).unwrap();
            assert_eq!(serde_json::to_value(&c).unwrap(), written, "{file}");
        }
        // Runs from before the floor was levelled read as they were trained.
        let floor = |file: &str| {
            let text = std::fs::read_to_string(dir.join(file)).unwrap();
            serde_json::from_str::<RunConfig>(&text).unwrap().dataset.floor
        };
        assert_eq!(
            (floor("vrnn-37510af.json"), floor("vrnn-80526c1.json")),
            (mosyn_data::Floor::Stored, mosyn_data::Floor::Level)
        );
        // The latent ODE's posterior at the first frame before e35c9eb, at the last seen frame from it.
        let at_end = |file: &str| {
            let text = std::fs::read_to_string(dir.join(file)).unwrap();
            match serde_json::from_str::<RunConfig>(&text).unwrap().model_config {
                ModelConfig::LatentOde(c) => c.latent_at_end,
                other => panic!("{other:?}"),
            }
        };
        assert_eq!((at_end("latent-ode-d6ad511.json"), at_end("latent-ode-e35c9eb.json")), (false, true));
        let old = r#"{"model": "vrnn", "model_config": {"hidden": 8, "latent": 2}}"#;
        let c: RunConfig = serde_json::from_str(old).unwrap();
        match &c.model_config {
            ModelConfig::Vrnn(v) => assert!(v.hidden == 8 && !v.residual && !v.noisy_recurrence),
            other => panic!("{other:?}"),
        }
        let e = serde_json::from_str::<RunConfig>(r#"{"model": "gan"}"#).unwrap_err().to_string();
        assert!(e.contains("unknown variant `gan`"), "{e}");
        let e = serde_json::from_str::<RunConfig>(r#"{"model": "storn", "model_config": {"features": 3}}"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("model_config of storn") && e.contains("features"), "{e}");
    }
}
