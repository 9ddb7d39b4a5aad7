//! One training step (band ELBO forward + backward) of the banded VRNN and STORN at DVAE-style sizes — GRU 64,
//! latent 16, features and MLPs 64 — on 32 real CMU windows of 64 frames (30 fps, D = 76), 3 bands.
//! The peer is `scripts/peer/recurrent_torch.py`, which reads the same batch from
//! `target/bench/recurrent_batch.npy` (written here) and builds the same models in PyTorch.
//! Run: `RAYON_NUM_THREADS=1 cargo bench -p mosyn-train --bench recurrent_step`.
#![allow(clippy::print_stderr)]

use candle_core::{DType, Device};
use mosyn_bands::BandSpec;
use mosyn_data::Split;
use mosyn_data::embedded::{embedded_windows, write_peer_batch};
use mosyn_elbo::{BandBatch, BandElbo, ElboCtx, ParamStore, SeededRng};
use mosyn_storn::{Storn, StornConfig};
use mosyn_vrnn::{Vrnn, VrnnConfig};

/// The allocator of the `mosyn` binary, so that a step costs here what it costs in training.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() {
    divan::main();
}

const BATCH: usize = 32;
const FRAMES: usize = 64;

/// `BATCH` windows spread over the training set, banded; also written for the peer.
fn batch() -> BandBatch {
    let w = embedded_windows(FRAMES, FRAMES, Split::Train).unwrap();
    let b =
        BandBatch::from_windows(&w.spread(BATCH), &BandSpec::with_bands(3), w.fps, DType::F32, &Device::Cpu)
            .unwrap();
    let v = b.bands.to_dtype(DType::F64).unwrap().flatten_all().unwrap().to_vec1::<f64>().unwrap();
    let (n, k, t, d) = b.bands.dims4().unwrap();
    let out = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/bench");
    write_peer_batch(&out, "recurrent_batch", v, [n, k, t, d], b.fps).unwrap();
    b
}

fn step<M: BandElbo>(cfg: &M::Config, bencher: divan::Bencher<'_, '_>) {
    let b = batch();
    let store = ParamStore::new(1);
    let model = M::new(cfg, &b.spec, b.dims(), store.var_builder(DType::F32, &Device::Cpu)).unwrap();
    let mut ctx = ElboCtx { rng: SeededRng::new(3), kl_weight: 1.0, samples: 1, train: true };
    let loss = model.elbo(&b, &mut ctx).unwrap().loss(1.0).unwrap();
    eprintln!("{}: {} parameters, loss {:.4}", M::NAME, store.count(), loss.to_scalar::<f32>().unwrap());
    bencher.bench_local(|| {
        let loss = model.elbo(&b, &mut ctx).unwrap().loss(1.0).unwrap();
        loss.backward().unwrap()
    });
}

#[divan::bench(sample_count = 20)]
fn vrnn_train_step(bencher: divan::Bencher<'_, '_>) {
    step::<Vrnn>(&VrnnConfig::dvae(), bencher);
}

#[divan::bench(sample_count = 20)]
fn storn_train_step(bencher: divan::Bencher<'_, '_>) {
    step::<Storn>(&StornConfig::dvae(), bencher);
}
