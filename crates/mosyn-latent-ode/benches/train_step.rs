//! One training step (band ELBO forward + backward) of the banded latent ODE at two presets and 1 or 3 bands —
//! `paper` (latent 96 per band, GRU 128, ODE MLP 96 -> 128 -> 96, decoder 96 -> 128 -> D) and `small` (the
//! default: latent 16, GRU 64, ODE MLP 16 -> 64 -> 64 -> 16, decoder 16 -> 64 -> D), both with the
//! norm-preserving free field and fixed oscillators (the peer's model; the presets' default is now a Hamiltonian
//! field with one hidden layer, which the peer does not implement) — on 32 real CMU windows of 64 frames (30 fps, D = 76 model
//! dimensions, unwrapped Euler angles): RK4 with one step per frame (252 function evaluations on both sides) and
//! dopri5 at rtol 1e-3, atol 1e-4.
//! The peer is `scripts/peer/latent_ode_torch.py`, which reads the same batch from
//! `target/bench/latent_ode_batch_k{1,3}.npy` (written here) and builds the same model in PyTorch + torchdiffeq.
//! Run: `RAYON_NUM_THREADS=1 cargo bench -p mosyn-latent-ode`.
#![allow(clippy::print_stderr)]

use candle_core::{DType, Device};
use mosyn_elbo::{BandBatch, BandElbo, ElboCtx, ParamStore};
use mosyn_latent_ode::{LatentOde, LatentOdeConfig, OdeMethod};

/// The allocator of the `mosyn` binary, so that a step costs here what it costs in training.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() {
    divan::main();
}

const BATCH: usize = 32;
const FRAMES: usize = 64;

/// `BATCH` windows in `k` bands; also written for the peer.
fn batch(k: usize) -> BandBatch {
    mosyn_bench_support::peer_batch(&format!("latent_ode_batch_k{k}"), FRAMES, BATCH, k).unwrap()
}

/// The cases: preset / bands.
const CASES: [&str; 4] = ["paper/1", "paper/3", "small/1", "small/3"];

fn step(method: OdeMethod, case: &str, bencher: divan::Bencher<'_, '_>) {
    let (preset, bands) = case.split_once('/').expect("preset/bands");
    let bands: usize = bands.parse().expect("bands");
    let b = batch(bands);
    let base = LatentOdeConfig::preset(preset).expect("preset");
    let layers = if preset == "small" { 2 } else { base.ode_layers };
    let cfg = LatentOdeConfig {
        method,
        step: 1.0 / b.fps,
        rtol: 1e-3,
        atol: 1e-4,
        hamiltonian: false,
        norm_preserving: true,
        ode_layers: layers,
        // The oscillators the peer integrates: every band's over the same range, stepped by the solver.
        texture_oscillator_hz: None,
        exact_oscillators: false,
        ..base
    };
    let store = ParamStore::new(1);
    let model = LatentOde::new(&cfg, &b.spec, b.dims(), store.var_builder(DType::F32, &Device::Cpu)).unwrap();
    model.init_from_data(&b, &store).unwrap();
    let mut ctx = ElboCtx { train: true, ..ElboCtx::eval(3) };
    let loss = model.elbo(&b, &mut ctx).unwrap().loss(1.0).unwrap();
    eprintln!(
        "latent ODE {method:?} {case}: {} parameters, loss {:.4}, nfe {}",
        store.count(),
        loss.to_scalar::<f32>().unwrap(),
        model.last_nfe()
    );
    bencher.bench_local(|| {
        let loss = model.elbo(&b, &mut ctx).unwrap().loss(1.0).unwrap();
        loss.backward().unwrap()
    });
}

#[divan::bench(args = CASES, sample_count = 10)]
fn train_step_rk4(bencher: divan::Bencher<'_, '_>, case: &str) {
    step(OdeMethod::Rk4, case, bencher);
}

#[divan::bench(args = CASES, sample_count = 10)]
fn train_step_dopri5(bencher: divan::Bencher<'_, '_>, case: &str) {
    step(OdeMethod::Dopri5, case, bencher);
}
