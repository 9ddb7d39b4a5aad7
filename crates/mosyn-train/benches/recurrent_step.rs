//! One training step (band ELBO forward + backward) of the banded VRNN and STORN at two sizes — `small` (the
//! default presets: GRU 64, latent 8, features and MLPs 32) and `dvae` (GRU 64, latent 16, features and MLPs 64)
//! — and 1 or 3 bands, on 32 real CMU windows of 64 frames (30 fps, D = 76), with the residual decoder's learned
//! carry (the fused op; the presets' fitted autoregression is scored by the graph of candle ops and has no peer).
//! The peer is `scripts/peer/recurrent_torch.py`, which reads the same batches from
//! `target/bench/recurrent_batch_k{1,3}.npy` (written here) and builds the same models in PyTorch.
//! Each case's FLOP count (products only: `2 in out` a row for every `(K, in, out)` weight, applied once a frame
//! in both models, and backward as twice forward) goes to `target/bench/recurrent_flops.json`.
//! Run: `RAYON_NUM_THREADS=1 cargo bench -p mosyn-train --bench recurrent_step`.
#![allow(clippy::print_stderr)]

use std::collections::BTreeMap;
use std::sync::Mutex;

use candle_core::{DType, Device};
use mosyn_elbo::{BandBatch, BandElbo, ElboCtx, ParamStore};
use mosyn_storn::{Storn, StornConfig};
use mosyn_vrnn::{Vrnn, VrnnConfig};

/// The allocator of the `mosyn` binary, so that a step costs here what it costs in training.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// FLOP a step by case (`vrnn dvae/3`), written when the process ends.
static FLOPS: Mutex<BTreeMap<String, f64>> = Mutex::new(BTreeMap::new());

fn main() {
    divan::main();
    let json: Vec<String> = FLOPS.lock().unwrap().iter().map(|(k, v)| format!("  \"{k}\": {v}")).collect();
    let text = format!("{{\n{}\n}}\n", json.join(",\n"));
    mosyn_data::write_bytes_atomic(
        &mosyn_bench_support::out_dir().join("recurrent_flops.json"),
        text.as_bytes(),
    )
    .unwrap();
}

const BATCH: usize = 32;
const FRAMES: usize = 64;
const CASES: [&str; 4] = ["small/1", "small/3", "dvae/1", "dvae/3"];

/// `BATCH` windows spread over the training set, in `k` bands; also written for the peer.
fn batch(k: usize) -> BandBatch {
    mosyn_bench_support::peer_batch(&format!("recurrent_batch_k{k}"), FRAMES, BATCH, k).unwrap()
}

/// `(preset, bands)` of a case `preset/bands`.
fn case(c: &str) -> (&str, usize) {
    let (p, k) = c.split_once('/').unwrap();
    (p, k.parse().unwrap())
}

fn step<M: BandElbo>(cfg: &M::Config, case: &str, bencher: divan::Bencher<'_, '_>) {
    let b = batch(self::case(case).1);
    let store = ParamStore::new(1);
    let model = M::new(cfg, &b.spec, b.dims(), store.var_builder(DType::F32, &Device::Cpu)).unwrap();
    let rows = (b.frames() * b.size()) as f64;
    let forward: f64 = store
        .vars()
        .iter()
        .filter_map(|(_, v)| match v.dims() {
            [k, i, o] if *i > 1 => Some(2.0 * (k * i * o) as f64 * rows),
            _ => None,
        })
        .sum();
    FLOPS.lock().unwrap().insert(format!("{} {case}", M::NAME), 3.0 * forward);
    let mut ctx = ElboCtx { train: true, ..ElboCtx::eval(3) };
    let loss = model.elbo(&b, &mut ctx).unwrap().loss(1.0).unwrap();
    eprintln!(
        "{} {case}: {} parameters, loss {:.4}, {:.2} GFLOP a step",
        M::NAME,
        store.count(),
        loss.to_scalar::<f32>().unwrap(),
        3.0 * forward / 1e9
    );
    bencher.bench_local(|| {
        let loss = model.elbo(&b, &mut ctx).unwrap().loss(1.0).unwrap();
        loss.backward().unwrap()
    });
}

#[divan::bench(args = CASES, sample_count = 20)]
fn vrnn(bencher: divan::Bencher<'_, '_>, case: &str) {
    let preset = VrnnConfig::preset(self::case(case).0).unwrap();
    step::<Vrnn>(&VrnnConfig { autoregression: 0, level_bound: 0.0, ..preset }, case, bencher);
}

#[divan::bench(args = CASES, sample_count = 20)]
fn storn(bencher: divan::Bencher<'_, '_>, case: &str) {
    let preset = StornConfig::preset(self::case(case).0).unwrap();
    step::<Storn>(&StornConfig { autoregression: 0, level_bound: 0.0, ..preset }, case, bencher);
}
