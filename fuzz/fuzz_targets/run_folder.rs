//! Fuzz the run-folder loaders: the run configuration's parts (training settings, decomposition, dataset and a
//! latent ODE's model configuration, each parsed and validated) and `load_checkpoint` over a checkpoint folder
//! made from the input, into a tiny latent ODE's parameters. Any input gives `Ok` or `Err`, never a panic; a
//! checkpoint that loads holds only finite values of the model's shapes.
//!
//! Input: four sections, each a little-endian u32 length then its bytes: `config.json`, `state.json`,
//! `model.safetensors`, then the rest is `optimizer.safetensors` (`tests/hostile_runs.rs` writes seeds so with
//! `MOSYN_HOSTILE_CORPUS`).
#![no_main]

use std::path::PathBuf;
use std::sync::OnceLock;

use candle_core::{DType, Device};
use libfuzzer_sys::fuzz_target;
use mosyn_bands::BandSpec;
use mosyn_data::DatasetConfig;
use mosyn_elbo::{BandElbo, ModelConfig, ParamStore};
use mosyn_latent_ode::{LatentOde, LatentOdeConfig};
use mosyn_train::{Optimizer, OptimizerConfig, TrainConfig, load_checkpoint};

fn sections(mut data: &[u8]) -> Vec<&[u8]> {
    let mut out = Vec::new();
    for _ in 0..3 {
        if data.len() < 4 {
            break;
        }
        let n = (u32::from_le_bytes(data[..4].try_into().unwrap()) as usize).min(data.len() - 4);
        out.push(&data[4..4 + n]);
        data = &data[4 + n..];
    }
    out.push(data);
    out
}

fn folder() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let d = std::env::temp_dir().join(format!("mosyn-fuzz-run-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    })
}

fuzz_target!(|data: &[u8]| {
    let parts = sections(data);
    let config = parts.first().copied().unwrap_or_default();
    if let Ok(v) = serde_json::from_slice::<serde_json::Value>(config) {
        if let Ok(t) = serde_json::from_value::<TrainConfig>(v["train"].clone()) {
            let _ = t.validate();
        }
        if let Ok(b) = serde_json::from_value::<BandSpec>(v["bands"].clone()) {
            let _ = b.validate();
        }
        let _ = serde_json::from_value::<DatasetConfig>(v["dataset"].clone());
        if let Ok(m) = serde_json::from_value::<LatentOdeConfig>(v["model_config"].clone()) {
            let _ = m.validate();
        }
    }
    let dir = folder();
    let names = ["config.json", "state.json", "model.safetensors", "optimizer.safetensors"];
    for (i, name) in names.iter().enumerate() {
        let _ = std::fs::remove_file(dir.join(name));
        if let Some(bytes) = parts.get(i) {
            std::fs::write(dir.join(name), bytes).unwrap();
        }
    }
    let cfg = LatentOdeConfig { latent: 4, encoder_hidden: 8, ode_hidden: 8, decoder_hidden: 8, ..Default::default() };
    let mut store = ParamStore::new(1);
    let spec = BandSpec::with_bands(1);
    let _model = LatentOde::new(&cfg, &spec, 76, store.var_builder(DType::F32, &Device::Cpu)).unwrap();
    let mut opt = Optimizer::new(OptimizerConfig::default());
    if load_checkpoint(dir, &mut store, &mut opt, &Device::Cpu).is_ok() {
        assert!(store.all_finite().unwrap());
        for (key, t) in &opt.state {
            let name = key.split_once('.').unwrap().1;
            assert_eq!(t.dims(), store.get(name).unwrap().as_tensor().dims());
        }
    }
});
