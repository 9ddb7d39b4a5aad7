//! `mosyn-train`: one trainer for every [`mosyn_elbo::BandElbo`].
//!
//! AdamW (default) or SGD with (Nesterov) momentum; constant, step-decay (the paper's x0.5 every 50 epochs) or
//! cosine learning rates; gradient-norm clipping; KL warm-up; validation every epoch on held-out takes, early
//! stopping, best (`model.safetensors`) and last (`checkpoint/`) weights; `metrics.jsonl`; a guard that skips
//! non-finite steps, lowers the rate and aborts after too many in a row; and a resume that continues exactly.
//!
//! It knows models only through the trait, and it never prints: progress goes to an [`Observer`], logs to
//! `tracing`.
//!
//! Twenty steps of a small banded VRNN on sine windows, in memory (with a run folder it would also write metrics,
//! checkpoints and the best weights):
//!
//! ```
//! use mosyn_bands::BandSpec;
//! use mosyn_train::{Quiet, TrainConfig, TrainData, Trainer};
//! use mosyn_vrnn::{Vrnn, VrnnConfig};
//!
//! let window = |i: usize| ndarray::Array2::from_shape_fn((16, 3), |(t, d)| (0.3 * (t + i) as f64 + d as f64).sin());
//! let data = TrainData {
//!     train: (0..24).map(window).collect(),
//!     valid: (24..28).map(window).collect(),
//!     fps: 30.0,
//!     spec: BandSpec::with_bands(3),
//! };
//! let config = TrainConfig { steps: Some(20), batch_size: 8, ..TrainConfig::default() };
//! let mut trainer = Trainer::<Vrnn>::new(&VrnnConfig::default(), data, config, None, ())?;
//! let summary = trainer.run(&mut Quiet)?;
//! assert_eq!(summary.steps, 20);
//! assert!(summary.valid.expect("validation windows").sequence_elbo.is_finite());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod baseline;
mod checkpoint;
mod config;
mod error;
mod evaluate;
mod motion;
mod optim;
mod records;
mod schedule;
mod trainer;

pub use baseline::gaussian_baseline;
pub use checkpoint::{TrainState, load_checkpoint, save_checkpoint, save_weights_atomic, write_text_atomic};
pub use config::TrainConfig;
pub use error::{Error, Result};
pub use evaluate::{EvalOptions, evaluate};
pub use motion::{MotionStats, motion_stats};
pub use optim::{Optimizer, OptimizerConfig, grad_norm, scale_grads};
pub use records::{EpochRecord, EvalReport, MetricsLine, Observer, Quiet, StepRecord, TrainSummary};
pub use schedule::{LrSchedule, kl_weight};
pub use trainer::{TrainData, Trainer};
