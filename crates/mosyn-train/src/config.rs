//! Training hyperparameters, checked before use.

use crate::optim::OptimizerConfig;
use crate::schedule::LrSchedule;

/// How to train.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// The run's seed: weight init, batch order and sampling noise all derive from it.
    pub seed: u64,
    /// Windows per step.
    pub batch_size: usize,
    /// Epochs (passes over the training windows).
    pub epochs: usize,
    /// A total step limit; when set it ends training (possibly mid-epoch) instead of `epochs`.
    pub steps: Option<usize>,
    /// Base learning rate.
    pub lr: f64,
    /// The optimiser.
    pub optimizer: OptimizerConfig,
    /// The learning-rate schedule.
    pub schedule: LrSchedule,
    /// Clip the global gradient norm to this (`None`: no clipping).
    pub clip_grad_norm: Option<f64>,
    /// Steps of linear KL warm-up (0: full KL from the start).
    pub kl_warmup_steps: usize,
    /// KL weight at step 0 of the warm-up.
    pub kl_start: f64,
    /// Latent samples per window per step.
    pub samples: usize,
    /// Stop after this many epochs without a better validation sequence ELBO (`None`: never).
    pub patience: Option<usize>,
    /// Write a step record to `metrics.jsonl` every this many steps.
    pub log_every: usize,
    /// Abort after this many non-finite steps in a row.
    pub max_nonfinite: usize,
    /// Learning-rate factor applied after each non-finite step.
    pub nonfinite_lr_factor: f64,
    /// Compute in f64 instead of f32.
    pub f64: bool,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            seed: 1,
            batch_size: 32,
            epochs: 10,
            steps: None,
            lr: 1e-3,
            optimizer: OptimizerConfig::default(),
            schedule: LrSchedule::Constant,
            clip_grad_norm: Some(5.0),
            kl_warmup_steps: 200,
            kl_start: 0.0,
            samples: 1,
            patience: None,
            log_every: 10,
            max_nonfinite: 5,
            nonfinite_lr_factor: 0.5,
            f64: false,
        }
    }
}

impl TrainConfig {
    /// Checks every value; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        if self.batch_size == 0 || self.samples == 0 || self.log_every == 0 || self.max_nonfinite == 0 {
            return Err("train: batch_size, samples, log_every and max_nonfinite must be at least 1".into());
        }
        if self.steps.is_none() && self.epochs == 0 {
            return Err("train: need epochs >= 1 or a step limit".into());
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return Err(format!("train: lr must be positive, got {}", self.lr));
        }
        if let Some(c) = self.clip_grad_norm
            && !(c.is_finite() && c > 0.0)
        {
            return Err(format!("train: clip_grad_norm must be positive, got {c}"));
        }
        let factor_ok = self.nonfinite_lr_factor > 0.0 && self.nonfinite_lr_factor <= 1.0;
        if !(0.0..=1.0).contains(&self.kl_start) || !factor_ok {
            return Err("train: kl_start in [0, 1] and nonfinite_lr_factor in (0, 1] please".into());
        }
        self.optimizer.validate()?;
        self.schedule.validate()
    }
}
