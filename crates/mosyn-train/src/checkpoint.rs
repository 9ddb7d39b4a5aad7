//! Checkpoints: the weights (safetensors), the optimiser state (safetensors + its step count), the trainer's
//! position and counters, and the run's configuration, written to a temporary folder that then replaces the old
//! checkpoint, so a crash never leaves a half-written one.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use candle_core::{Device, Tensor};
use mosyn_elbo::ParamStore;

use crate::error::{Error, Result};
use crate::optim::{Optimizer, OptimizerConfig};

/// Where the trainer stands: enough to continue exactly.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrainState {
    /// Current epoch (0-based).
    pub epoch: usize,
    /// Next batch of the current epoch.
    pub batch: usize,
    /// Steps taken.
    pub step: usize,
    /// Learning-rate factor from non-finite steps (1 when none).
    pub lr_scale: f64,
    /// Non-finite steps skipped in total.
    pub nonfinite_total: usize,
    /// Non-finite steps in a row.
    pub nonfinite_in_row: usize,
    /// Best validation sequence ELBO so far.
    pub best_valid: Option<f64>,
    /// Epochs since it improved.
    pub epochs_since_best: usize,
    /// Sum and count of this epoch's training losses so far.
    pub epoch_loss_sum: f64,
    /// See `epoch_loss_sum`.
    pub epoch_loss_count: usize,
    /// The optimiser's step count.
    pub optimizer_steps: u64,
    /// The checksum of the checkpoint's `model.safetensors` ([`mosyn_data::bytes_checksum`]), checked when it
    /// is loaded (absent in checkpoints written before it: not checked).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weights_checksum: Option<String>,
    /// The same of `optimizer.safetensors`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub optimizer_checksum: Option<String>,
}

impl Default for TrainState {
    fn default() -> Self {
        TrainState {
            epoch: 0,
            batch: 0,
            step: 0,
            lr_scale: 1.0,
            nonfinite_total: 0,
            nonfinite_in_row: 0,
            best_valid: None,
            epochs_since_best: 0,
            epoch_loss_sum: 0.0,
            epoch_loss_count: 0,
            optimizer_steps: 0,
            weights_checksum: None,
            optimizer_checksum: None,
        }
    }
}

/// Writes `text` to `path` atomically ([`mosyn_data::write_bytes_atomic`]: a synced temporary file beside it,
/// renamed over it; on failure the temporary file is removed and `path` is left as it was).
pub fn write_text_atomic(path: &Path, text: &str) -> Result<()> {
    Ok(mosyn_data::write_bytes_atomic(path, text.as_bytes())?)
}

/// Saves the parameters to `path` atomically ([`mosyn_data::replace_atomic`]); refuses non-finite weights.
pub fn save_weights_atomic(store: &ParamStore, path: &Path) -> Result<()> {
    if !store.all_finite()? {
        return Err(Error::NonFinite(format!("refusing to write non-finite weights to {}", path.display())));
    }
    Ok(mosyn_data::replace_atomic(path, |tmp| {
        store.save(tmp).map_err(|e| std::io::Error::other(e.to_string()))
    })?)
}

fn write_json(path: &Path, v: &impl serde::Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(v).map_err(|e| Error::file(path, e))?;
    write_text_atomic(path, &text)
}

/// Writes a checkpoint folder `dir` (replacing an older one).
pub fn save_checkpoint(
    dir: &Path,
    store: &ParamStore,
    opt: &Optimizer,
    state: &TrainState,
    config: &serde_json::Value,
) -> Result<()> {
    if !store.all_finite()? {
        return Err(Error::NonFinite("refusing to checkpoint non-finite weights".into()));
    }
    let pid = std::process::id();
    let tmp: PathBuf = dir.with_extension(format!("tmp-{pid}"));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(|e| Error::io(&tmp, e))?;
    // Every file is synced before the folder is renamed into place (a crash after the rename cannot leave it
    // half written).
    let weights = tmp.join("model.safetensors");
    save_weights_atomic(store, &weights)?;
    let opt_state: HashMap<String, Tensor> = opt.state.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
    let moments = tmp.join("optimizer.safetensors");
    mosyn_data::replace_atomic(&moments, |t| {
        candle_core::safetensors::save(&opt_state, t).map_err(|e| std::io::Error::other(e.to_string()))
    })?;
    let sum = |p: &Path| -> Result<String> {
        Ok(mosyn_data::bytes_checksum(&std::fs::read(p).map_err(|e| Error::io(p, e))?))
    };
    let state = TrainState {
        optimizer_steps: opt.steps,
        weights_checksum: Some(sum(&weights)?),
        optimizer_checksum: Some(sum(&moments)?),
        ..state.clone()
    };
    write_json(&tmp.join("state.json"), &state)?;
    write_json(&tmp.join("config.json"), config)?;
    let old = dir.with_extension(format!("old-{pid}"));
    if dir.exists() {
        std::fs::rename(dir, &old).map_err(|e| Error::io(dir, e))?;
    }
    std::fs::rename(&tmp, dir).map_err(|e| Error::io(dir, e))?;
    let _ = std::fs::remove_dir_all(&old);
    Ok(())
}

/// Reads a checkpoint folder into `store` and `opt`; returns the trainer state and the stored configuration.
///
/// Nothing is trusted: `state.json` must parse and name the checksums of the two weight files beside it (when
/// it has them: a checkpoint from another run, or half of one, is refused); the weights must be the model's
/// names and shapes and finite; every optimiser tensor must be the state of one of the model's parameters
/// (`m.`, `v.` or `buf.` and its name), of its shape and dtype, and finite, and after a step every parameter
/// but the `fitted` ones (fitted before training, never updated: [`mosyn_elbo::BandElbo::fitted`]) must have
/// the state its optimiser keeps. Each failure names the file.
pub fn load_checkpoint(
    dir: &Path,
    store: &mut ParamStore,
    opt: &mut Optimizer,
    fitted: &[&str],
    device: &Device,
) -> Result<(TrainState, serde_json::Value)> {
    let read = |name: &str| -> Result<String> {
        let path = dir.join(name);
        std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))
    };
    let state_path = dir.join("state.json");
    let state: TrainState =
        serde_json::from_str(&read("state.json")?).map_err(|e| Error::file(&state_path, e))?;
    let config =
        serde_json::from_str(&read("config.json")?).map_err(|e| Error::file(&dir.join("config.json"), e))?;
    let check = |path: &Path, want: &Option<String>| -> Result<()> {
        let Some(want) = want else { return Ok(()) };
        let got = mosyn_data::bytes_checksum(&std::fs::read(path).map_err(|e| Error::io(path, e))?);
        if &got != want {
            return Err(Error::checkpoint(
                path,
                format!(
                    "its checksum {got} is not the {want} that {} recorded (a file from another checkpoint?)",
                    state_path.display()
                ),
            ));
        }
        Ok(())
    };
    let weights = dir.join("model.safetensors");
    let moments = dir.join("optimizer.safetensors");
    check(&weights, &state.weights_checksum)?;
    check(&moments, &state.optimizer_checksum)?;
    store.load(&weights).map_err(|e| Error::checkpoint(&weights, e))?;
    if let Some(name) = store.first_non_finite()? {
        return Err(Error::NonFinite(format!(
            "{}: tensor {name} holds non-finite values",
            weights.display()
        )));
    }
    let tensors = candle_core::safetensors::load(&moments, device).map_err(|e| Error::file(&moments, e))?;
    for (key, t) in &tensors {
        let param = ["m.", "v.", "buf."].iter().find_map(|p| key.strip_prefix(p));
        let Some(var) = param.and_then(|n| store.get(n)) else {
            return Err(Error::checkpoint(
                &moments,
                format!("tensor {key} is not the state of a parameter of the model"),
            ));
        };
        let p = var.as_tensor();
        if t.dims() != p.dims() || t.dtype() != p.dtype() {
            return Err(Error::checkpoint(
                &moments,
                format!(
                    "tensor {key} is {:?} {:?}, its parameter {:?} {:?}",
                    t.dtype(),
                    t.dims(),
                    p.dtype(),
                    p.dims()
                ),
            ));
        }
        let finite = t
            .to_dtype(candle_core::DType::F64)?
            .flatten_all()?
            .to_vec1::<f64>()?
            .iter()
            .all(|v| v.is_finite());
        if !finite {
            return Err(Error::NonFinite(format!(
                "{}: tensor {key} holds non-finite values",
                moments.display()
            )));
        }
    }
    // After a step, every parameter has its state: AdamW's two moments, SGD's momentum buffer.
    let kinds: &[&str] = match opt.config {
        OptimizerConfig::Adamw { .. } => &["m.", "v."],
        OptimizerConfig::Sgd { momentum, .. } if momentum > 0.0 => &["buf."],
        OptimizerConfig::Sgd { .. } => &[],
    };
    if state.optimizer_steps > 0 {
        for name in store.names().into_iter().filter(|n| !fitted.contains(&n.as_str())) {
            if let Some(kind) = kinds.iter().find(|k| !tensors.contains_key(&format!("{k}{name}"))) {
                return Err(Error::checkpoint(
                    &moments,
                    format!("no {kind}{name}: the optimiser state of parameter {name} is missing"),
                ));
            }
        }
    }
    opt.state = tensors.into_iter().collect();
    opt.steps = state.optimizer_steps;
    Ok((state, config))
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};

    /// Writes that cannot land (the target is a folder) fail naming it, keep it, and leave no temporary file
    /// behind; a write that can replaces the old text.
    #[test]
    fn failed_writes_leave_the_folder_as_it_was() -> Result<()> {
        let dir = std::env::temp_dir().join(format!("mosyn-checkpoint-atomic-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("taken")).map_err(|e| Error::io(&dir, e))?;
        let err = write_text_atomic(&dir.join("taken"), "text").unwrap_err();
        assert!(matches!(&err, Error::Io { path, .. } if path.ends_with("taken")), "{err:?}");
        assert_eq!(err.to_string().matches("taken").count(), 1, "the file is named once: {err}");
        let store = ParamStore::new(0);
        store.var_builder(DType::F32, &Device::Cpu).get_with_hints(2, "w", candle_nn::Init::Const(1.0))?;
        assert!(save_weights_atomic(&store, &dir.join("taken")).is_err());
        let names = |d: &Path| -> Vec<String> {
            let mut v: Vec<String> = std::fs::read_dir(d)
                .unwrap()
                .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect();
            v.sort();
            v
        };
        assert_eq!(names(&dir), ["taken"]);
        assert!(dir.join("taken").is_dir());
        let file = dir.join("a.json");
        write_text_atomic(&file, "old")?;
        write_text_atomic(&file, "new")?;
        assert_eq!(std::fs::read_to_string(&file).map_err(|e| Error::io(&file, e))?, "new");
        assert_eq!(names(&dir), ["a.json", "taken"]);
        let _ = std::fs::remove_dir_all(&dir);
        Ok(())
    }

    /// A checkpoint whose weights are not the ones its state recorded is a `Checkpoint` error naming that file;
    /// non-finite weights are refused as `NonFinite`, on the way out and on the way in.
    #[test]
    fn a_mismatched_or_non_finite_checkpoint_is_its_own_error() -> Result<()> {
        let dir = std::env::temp_dir().join(format!("mosyn-checkpoint-kinds-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let store = ParamStore::new(0);
        store.var_builder(DType::F32, &Device::Cpu).get_with_hints(3, "w", candle_nn::Init::Const(1.0))?;
        let opt = Optimizer::new(OptimizerConfig::default());
        let ck = dir.join("checkpoint");
        save_checkpoint(&ck, &store, &opt, &TrainState::default(), &serde_json::json!({}))?;
        let (mut store2, mut opt2) = (store.clone(), Optimizer::new(OptimizerConfig::default()));
        load_checkpoint(&ck, &mut store2, &mut opt2, &[], &Device::Cpu)?;
        // Other weights in place of the recorded ones.
        let other = ParamStore::new(0);
        other.var_builder(DType::F32, &Device::Cpu).get_with_hints(3, "w", candle_nn::Init::Const(2.0))?;
        other.save(&ck.join("model.safetensors"))?;
        let err = load_checkpoint(&ck, &mut store2, &mut opt2, &[], &Device::Cpu).unwrap_err();
        assert!(
            matches!(&err, Error::Checkpoint { path, .. } if path.ends_with("model.safetensors")),
            "{err:?}"
        );
        // Non-finite weights: not written.
        store.get("w").unwrap().set(&Tensor::new(&[f32::NAN, 0.0, 0.0], &Device::Cpu)?)?;
        let err =
            save_checkpoint(&ck, &store, &opt, &TrainState::default(), &serde_json::json!({})).unwrap_err();
        assert!(matches!(err, Error::NonFinite(_)), "{err:?}");
        let _ = std::fs::remove_dir_all(&dir);
        Ok(())
    }
}
