//! `Trainer<M>`: trains any `BandElbo` on banded windows — shuffled batches from the run's seed, KL warm-up, LR
//! schedule, clipping, a guard against non-finite steps, validation every epoch, best and last checkpoints, and an
//! exact resume (the batch order of epoch `e` and the noise of step `s` are pure functions of the seed).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use candle_core::{DType, Device};
use mosyn_bands::BandSpec;
use mosyn_elbo::{
    BandBatch, BandElbo, BandedWindows, ElboCtx, FIT_AFTER_WINDOWS, FIT_WINDOWS, ModelConfig, ParamStore,
    SeededRng,
};
use ndarray::Array2;

use crate::baseline::gaussian_baseline;
use crate::checkpoint::{
    TrainState, load_checkpoint, save_checkpoint, save_weights_atomic, write_text_atomic,
};
use crate::config::TrainConfig;
use crate::error::{Error, Result};
use crate::evaluate::{EvalOptions, evaluate};
use crate::optim::{Optimizer, grad_norm, scale_grads};
use crate::records::{EpochRecord, EvalReport, Observer, StepRecord, TrainSummary};
use crate::schedule::kl_weight;

/// The windows a model trains on (model space: normalised, constant columns dropped).
#[derive(Debug, Clone)]
pub struct TrainData {
    /// Training windows, each frames x dims.
    pub train: Vec<Array2<f64>>,
    /// Validation windows (whole held-out takes).
    pub valid: Vec<Array2<f64>>,
    /// Frames per second.
    pub fps: f64,
    /// The decomposition.
    pub spec: BandSpec,
}

impl TrainData {
    /// The training and validation windows of a dataset (`mosyn_data::Dataset::build`), decomposed by `spec`;
    /// an error when it has no training window (takes shorter than its window).
    ///
    /// ```
    /// use mosyn_bands::BandSpec;
    /// use mosyn_data::{Dataset, DatasetConfig, load_collection};
    /// use mosyn_train::TrainData;
    ///
    /// let Some(root) = mosyn_data::paths::embedded_cmu() else { return Ok(()) }; // no fixtures: nothing to read
    /// let config = DatasetConfig { downsample: 2, window: 32, stride: 16, ..DatasetConfig::default() };
    /// let data = Dataset::build(load_collection(&root)?, config)?;
    /// let train = TrainData::from_dataset(&data, BandSpec::with_bands(3))?;
    /// assert_eq!((train.dims(), train.fps), (data.space.dims(), 30.0));
    /// assert!(!train.train.is_empty() && !train.valid.is_empty()); // windows of whole held-out takes
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn from_dataset(data: &mosyn_data::Dataset, spec: BandSpec) -> Result<Self> {
        use mosyn_data::Split;
        let windows = |split: Split| -> mosyn_data::Result<Vec<Array2<f64>>> {
            data.windows(split).into_iter().map(|w| data.window(split, w)).collect()
        };
        let train = windows(Split::Train)?;
        if train.is_empty() {
            return Err(Error::Run(format!(
                "no training windows of {} frames (takes are shorter?)",
                data.config.window
            )));
        }
        let fps = data.train.first().map_or(1.0, |t| t.fps);
        Ok(TrainData { train, valid: windows(Split::Valid)?, fps, spec })
    }

    /// Dimensions per frame.
    pub fn dims(&self) -> usize {
        self.train.first().map_or(0, |w| w.ncols())
    }
}

/// The most windows the summary's training evaluation uses (spread over the whole set).
const SUMMARY_TRAIN_WINDOWS: usize = 256;

/// A training run.
pub struct Trainer<M: BandElbo> {
    /// The model.
    pub model: M,
    /// Its parameters.
    pub store: ParamStore,
    optimizer: Optimizer,
    config: TrainConfig,
    data: TrainData,
    /// The training windows' bands, decomposed once (the windows and the bands never change during training).
    banded: BandedWindows,
    state: TrainState,
    run_dir: Option<PathBuf>,
    run_config: serde_json::Value,
    device: Device,
    /// The best validation weights, kept in memory when there is no run folder to keep them in.
    best_weights: Option<Vec<(String, candle_core::Tensor)>>,
}

impl<M: BandElbo> Trainer<M> {
    /// A fresh run. With `run_dir`, metrics, checkpoints and the best model are written there; `run_config`
    /// (the whole run's configuration, anything serde serialises; `()` when there is none) is stored with every
    /// checkpoint.
    pub fn new(
        model_config: &M::Config,
        data: TrainData,
        config: TrainConfig,
        run_dir: Option<&Path>,
        run_config: impl serde::Serialize,
    ) -> Result<Self> {
        let run_config =
            serde_json::to_value(run_config).map_err(|e| Error::Config(format!("run configuration: {e}")))?;
        config.validate().map_err(Error::Config)?;
        model_config.validate().map_err(Error::Config)?;
        if data.train.is_empty() {
            return Err(Error::Run("no training windows".into()));
        }
        let device = Device::Cpu;
        let store = ParamStore::new(config.seed);
        let dtype = if config.f64 { DType::F64 } else { DType::F32 };
        let model = M::new(model_config, &data.spec, data.dims(), store.var_builder(dtype, &device))?;
        let views: Vec<_> = data.train.iter().map(|w| w.view()).collect();
        let banded = BandedWindows::new(&views, &data.spec, data.fps, dtype, &device)?;
        if let Some(dir) = run_dir {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        }
        Ok(Trainer {
            model,
            store,
            optimizer: Optimizer::new(config.optimizer.clone()),
            config,
            data,
            banded,
            state: TrainState::default(),
            run_dir: run_dir.map(Path::to_path_buf),
            run_config,
            device,
            best_weights: None,
        })
    }

    /// Continues the run in `run_dir` from its `checkpoint/`; `config` may raise `epochs` / `steps` (the new
    /// total). Metric lines after the checkpoint are dropped, so the log reads as one uninterrupted run.
    pub fn resume(
        model_config: &M::Config,
        data: TrainData,
        config: TrainConfig,
        run_dir: &Path,
        run_config: impl serde::Serialize,
    ) -> Result<Self> {
        let mut t = Trainer::<M>::new(model_config, data, config, Some(run_dir), run_config)?;
        let (state, _) = load_checkpoint(
            &run_dir.join("checkpoint"),
            &mut t.store,
            &mut t.optimizer,
            &t.model.fitted(),
            &t.device,
        )?;
        // The counters must describe a run of this data and batch size: every batch is one step, every step not
        // skipped one optimiser step.
        let nb = t.batches_per_epoch();
        let consistent = state.batch <= nb
            && state.epoch.checked_mul(nb).and_then(|e| e.checked_add(state.batch)) == Some(state.step)
            && state.nonfinite_total <= state.step
            && state.optimizer_steps == (state.step - state.nonfinite_total) as u64
            && state.nonfinite_in_row <= state.nonfinite_total
            && state.lr_scale > 0.0
            && state.lr_scale <= 1.0;
        if !consistent {
            return Err(Error::checkpoint(
                &run_dir.join("checkpoint/state.json"),
                format!(
                    "step {}, epoch {}, batch {}, {} optimiser steps and {} skipped steps do not describe a run of \
                     {nb} batches an epoch",
                    state.step, state.epoch, state.batch, state.optimizer_steps, state.nonfinite_total
                ),
            ));
        }
        t.state = state;
        let metrics = run_dir.join("metrics.jsonl");
        if let Ok(text) = std::fs::read_to_string(&metrics) {
            // Keep what an uninterrupted run would have logged: records up to the checkpoint, less the step record
            // written only because that run ended there.
            let every = t.config.log_every;
            let keep: String = text
                .lines()
                .filter(|l| {
                    let Ok(v) = serde_json::from_str::<serde_json::Value>(l) else { return false };
                    let Some(s) = v["step"].as_u64().map(|s| s as usize) else { return false };
                    let regular = v["kind"] != "step" || s % every == 0 || v["skipped"] == true;
                    s <= t.state.step && regular
                })
                .map(|l| format!("{l}\n"))
                .collect();
            write_text_atomic(&metrics, &keep)?;
        }
        Ok(t)
    }

    /// The trainer's position.
    pub fn state(&self) -> &TrainState {
        &self.state
    }

    fn dtype(&self) -> DType {
        if self.config.f64 { DType::F64 } else { DType::F32 }
    }

    fn batches_per_epoch(&self) -> usize {
        self.data.train.len().div_ceil(self.config.batch_size)
    }

    fn total_steps(&self) -> usize {
        self.config.steps.unwrap_or(self.config.epochs * self.batches_per_epoch())
    }

    fn log(&self, line: &impl serde::Serialize) -> Result<()> {
        let Some(dir) = &self.run_dir else { return Ok(()) };
        let path = dir.join("metrics.jsonl");
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(|e| Error::io(&path, e))?;
        let text = serde_json::to_string(line).map_err(|e| Error::file(&path, e))?;
        writeln!(f, "{text}").map_err(|e| Error::io(&path, e))
    }

    /// One training step on the training windows `idx`; returns the record (skipped when non-finite).
    fn step(&mut self, idx: &[usize], started: &Instant) -> Result<StepRecord> {
        let cfg = &self.config;
        let batch = self.banded.batch(idx)?;
        let klw = kl_weight(self.state.step, cfg.kl_warmup_steps, cfg.kl_start);
        let lr = cfg.schedule.rate(cfg.lr, self.state.step, self.state.epoch) * self.state.lr_scale;
        let mut ctx = ElboCtx {
            rng: SeededRng::derive(cfg.seed, &format!("sample/{}", self.state.step)),
            kl_weight: klw,
            samples: cfg.samples,
            train: true,
            carry_limit: None,
            texture_means: false,
        };
        let terms = self.model.elbo(&batch, &mut ctx)?;
        let loss = terms.loss(klw)?;
        let loss_v = loss.to_dtype(DType::F64)?.to_scalar::<f64>()?;
        let values = terms.values()?;
        let nfe = self.model.last_nfe();
        let params = self.store.vars();
        let (mut gn, mut skipped) = (f64::NAN, !loss_v.is_finite());
        if !skipped {
            let mut grads = loss.backward()?;
            gn = grad_norm(&params, &grads)?;
            skipped = !gn.is_finite();
            if !skipped {
                if let Some(c) = cfg.clip_grad_norm
                    && gn > c
                {
                    scale_grads(&params, &mut grads, c / gn)?;
                }
                self.optimizer.step(&params, &grads, lr)?;
            }
        }
        self.state.step += 1;
        if skipped {
            self.state.nonfinite_total += 1;
            self.state.nonfinite_in_row += 1;
            self.state.lr_scale *= self.config.nonfinite_lr_factor;
            tracing::warn!(
                step = self.state.step,
                loss = loss_v,
                grad_norm = gn,
                "non-finite step skipped; learning rate lowered"
            );
            if self.state.nonfinite_in_row >= self.config.max_nonfinite {
                // Skipped steps never touch the weights, so these are the last good step's: keep them.
                self.checkpoint()?;
                return Err(Error::NonFinite(format!(
                    "training stopped: {} non-finite steps in a row (last at step {}); the weights of the last good step are in the last checkpoint",
                    self.state.nonfinite_in_row, self.state.step
                )));
            }
        } else {
            self.state.nonfinite_in_row = 0;
            self.state.epoch_loss_sum += loss_v;
            self.state.epoch_loss_count += 1;
        }
        Ok(StepRecord {
            kind: "step".into(),
            step: self.state.step,
            epoch: self.state.epoch,
            loss: loss_v,
            recon: values.recon_per_frame_dim,
            kl: values.kl,
            kl_weight: klw,
            lr,
            grad_norm: gn,
            nfe,
            seconds: started.elapsed().as_secs_f64(),
            skipped,
        })
    }

    fn checkpoint(&self) -> Result<()> {
        match &self.run_dir {
            Some(dir) => save_checkpoint(
                &dir.join("checkpoint"),
                &self.store,
                &self.optimizer,
                &self.state,
                &self.run_config,
            ),
            None => Ok(()),
        }
    }

    /// Band and sequence ELBO of `windows` with the current weights (fixed noise from the run's seed).
    fn evaluate(&self, windows: &[Array2<f64>]) -> Result<EvalReport> {
        let opts = EvalOptions {
            batch: self.config.batch_size,
            iwae_samples: 0,
            seed: self.config.seed,
            dtype: self.dtype(),
            device: self.device.clone(),
        };
        evaluate(&self.model, windows, &self.data.spec, self.data.fps, &opts)
    }

    fn end_epoch(&mut self, started: &Instant, observer: &mut dyn Observer) -> Result<bool> {
        let valid = if self.data.valid.is_empty() { None } else { Some(self.evaluate(&self.data.valid)?) };
        let mut best = false;
        if let Some(v) = &valid {
            if self.state.best_valid.is_none_or(|b| v.sequence_elbo > b) && v.sequence_elbo.is_finite() {
                self.state.best_valid = Some(v.sequence_elbo);
                self.state.epochs_since_best = 0;
                best = true;
                match &self.run_dir {
                    Some(dir) => save_weights_atomic(&self.store, &dir.join("model.safetensors"))?,
                    None => self.best_weights = Some(self.store.snapshot()?),
                }
            } else {
                self.state.epochs_since_best += 1;
            }
        }
        let rec = EpochRecord {
            kind: "epoch".into(),
            epoch: self.state.epoch,
            step: self.state.step,
            train_loss: self.state.epoch_loss_sum / self.state.epoch_loss_count.max(1) as f64,
            valid,
            best,
            seconds: started.elapsed().as_secs_f64(),
        };
        self.log(&rec)?;
        observer.on_epoch(&rec);
        tracing::info!(epoch = rec.epoch, step = rec.step, train_loss = rec.train_loss, best, "epoch done");
        self.state.epoch += 1;
        self.state.batch = 0;
        self.state.epoch_loss_sum = 0.0;
        self.state.epoch_loss_count = 0;
        self.checkpoint()?;
        Ok(self.config.patience.is_some_and(|p| self.state.epochs_since_best >= p))
    }

    /// Trains until the step limit, the epoch count or early stopping; writes the summary.
    pub fn run(&mut self, observer: &mut dyn Observer) -> Result<TrainSummary> {
        let started = Instant::now();
        if self.state.step == 0 {
            // What the model fits once, from windows spread over the training set; then data-dependent
            // initialisation from the first batch of epoch 0 (the same batch a resume would see).
            let n = self.data.train.len();
            if !self.model.fitted().is_empty() {
                self.model.fit_to_windows(&self.banded.batch(&spread(n, FIT_WINDOWS))?, &self.store)?;
            }
            let mut order: Vec<usize> = (0..n).collect();
            SeededRng::derive(self.config.seed, "batches/0").shuffle(&mut order);
            let first: Vec<usize> = order.into_iter().take(self.config.batch_size).collect();
            self.model.init_from_data(&self.banded.batch(&first)?, &self.store)?;
        }
        let total = self.total_steps();
        observer.on_start(self.state.step, total);
        let n = self.data.train.len();
        let bs = self.config.batch_size;
        let stopped = loop {
            if self.config.steps.is_some_and(|s| self.state.step >= s) {
                break "step limit";
            }
            if self.config.steps.is_none() && self.state.epoch >= self.config.epochs {
                break "epochs done";
            }
            let mut order: Vec<usize> = (0..n).collect();
            SeededRng::derive(self.config.seed, &format!("batches/{}", self.state.epoch)).shuffle(&mut order);
            let nb = self.batches_per_epoch();
            let mut limit_hit = false;
            while self.state.batch < nb {
                if self.config.steps.is_some_and(|s| self.state.step >= s) {
                    limit_hit = true;
                    break;
                }
                let idx: Vec<usize> =
                    order[self.state.batch * bs..((self.state.batch + 1) * bs).min(n)].to_vec();
                let rec = self.step(&idx, &started)?;
                self.state.batch += 1;
                if rec.skipped || rec.step % self.config.log_every == 0 || rec.step == total {
                    self.log(&rec)?;
                }
                observer.on_step(&rec);
            }
            if limit_hit {
                self.checkpoint()?;
                break "step limit";
            }
            if self.end_epoch(&started, observer)? {
                break "early stopping";
            }
        };
        self.finish(stopped, &started)
    }

    fn finish(&mut self, stopped: &str, started: &Instant) -> Result<TrainSummary> {
        // The best validation weights are the model; without validation, the last ones.
        if let Some(dir) = &self.run_dir {
            let best = dir.join("model.safetensors");
            if self.state.best_valid.is_some() && best.exists() {
                self.store.load(&best)?;
            } else {
                save_weights_atomic(&self.store, &best)?;
            }
        } else if let Some(w) = &self.best_weights {
            self.store.restore(w)?;
        }
        // What the model fits with its trained weights, kept with them.
        let mut noise_shrinkage = None;
        if !self.model.fitted().is_empty() {
            let batch = self.banded.batch(&spread(self.data.train.len(), FIT_AFTER_WINDOWS))?;
            let valid = &self.data.valid;
            let views: Vec<_> =
                spread(valid.len(), FIT_AFTER_WINDOWS).into_iter().map(|i| valid[i].view()).collect();
            let (spec, fps) = (&self.data.spec, self.data.fps);
            let held_out = (!views.is_empty())
                .then(|| BandBatch::from_windows(&views, spec, fps, self.dtype(), &self.device))
                .transpose()?;
            noise_shrinkage = self.model.fit_after_training(&batch, held_out.as_ref(), &self.store)?;
            if let Some(dir) = &self.run_dir {
                save_weights_atomic(&self.store, &dir.join("model.safetensors"))?;
            }
        }
        let step = (self.data.train.len() / SUMMARY_TRAIN_WINDOWS).max(1);
        let train_windows: Vec<Array2<f64>> =
            self.data.train.iter().step_by(step).take(SUMMARY_TRAIN_WINDOWS).cloned().collect();
        let summary = TrainSummary {
            steps: self.state.step,
            epochs: self.state.epoch,
            stopped: stopped.to_string(),
            train: self.evaluate(&train_windows)?,
            valid: if self.data.valid.is_empty() { None } else { Some(self.evaluate(&self.data.valid)?) },
            valid_baseline: gaussian_baseline(&self.data.train, &self.data.valid, 1e-6),
            nonfinite_steps: self.state.nonfinite_total,
            seconds: started.elapsed().as_secs_f64(),
            parameters: self.store.count(),
            noise_shrinkage,
        };
        if let Some(dir) = &self.run_dir {
            let path = dir.join("summary.json");
            write_text_atomic(
                &path,
                &serde_json::to_string_pretty(&summary).map_err(|e| Error::file(&path, e))?,
            )?;
        }
        Ok(summary)
    }
}

/// At most `most` of `n` windows' indices, evenly spread over them.
fn spread(n: usize, most: usize) -> Vec<usize> {
    (0..n).step_by(n.div_ceil(most).max(1)).collect()
}
