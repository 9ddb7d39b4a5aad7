//! A band GRU reading real motion: the embedded CMU set's training windows in three bands, each band read by its
//! own GRU backwards in time (as the latent ODE's encoders read them), once as the fused whole-sequence scan
//! ([`band_gru_scan`], one op with a hand-written backward) and once as a loop of cells built from candle ops.
//! The two agree in their states and in the gradient of a loss on the final states; the example prints both
//! gaps and how long each took.
//!
//! Run: `RAYON_NUM_THREADS=1 cargo run --release -p mosyn-nn --example encode_bands`.
#![allow(clippy::print_stdout)] // an example reports what it did

use std::time::Instant;

use mosyn_bands::BandSpec;
use mosyn_data::Split;
use mosyn_elbo::candle_core::{DType, Device, Tensor};
use mosyn_elbo::{BandBatch, ParamStore};
use mosyn_nn::{BandGruCell, band_gru_scan};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let data = mosyn_data::embedded::embedded_dataset(32, 16)?;
    let fps = data.train.first().ok_or("no training takes")?.fps;
    let owned = data
        .windows(Split::Train)
        .into_iter()
        .map(|w| data.window(Split::Train, w))
        .collect::<Result<Vec<_>, _>>()?;
    let views: Vec<_> = owned.iter().take(64).map(|w| w.view()).collect();
    let batch = BandBatch::from_windows(&views, &BandSpec::with_bands(3), fps, DType::F64, &Device::Cpu)?;
    // (B, K, T, D) -> (K, T, B, D): each band its own GRU, time as the scan's axis.
    let xs = batch.bands.permute((1, 2, 0, 3))?.contiguous()?;
    let (k, t, b, d) = xs.dims4()?;
    let hidden = 32;
    println!(
        "{b} windows of {t} frames x {d} dims in {k} bands, each read backwards by a GRU of {hidden} units"
    );

    let store = ParamStore::new(3);
    let cell = BandGruCell::new(k, d, hidden, store.var_builder(DType::F64, &Device::Cpu).pp("gru"))?;
    // The loss: the final states (after reading frame 0) squared, summed.
    let loss = |states: &Tensor| states.sqr()?.sum_all();

    let started = Instant::now();
    let fused = band_gru_scan(&cell, &xs, true)?.narrow(1, 0, 1)?.squeeze(1)?; // (K, B, H)
    let grads_fused = loss(&fused)?.backward()?;
    let fused_time = started.elapsed();

    let started = Instant::now();
    let mut h = Tensor::zeros((k, b, hidden), DType::F64, &Device::Cpu)?;
    for s in (0..t).rev() {
        h = cell.step(&xs.narrow(1, s, 1)?.squeeze(1)?, &h)?;
    }
    let grads_graph = loss(&h)?.backward()?;
    let graph_time = started.elapsed();

    let state_gap = (&fused - &h)?.abs()?.max_all()?.to_scalar::<f64>()?;
    let mut grad_gap: f64 = 0.0;
    for (name, var) in store.vars() {
        let (Some(a), Some(g)) = (grads_fused.get(var.as_tensor()), grads_graph.get(var.as_tensor())) else {
            return Err(format!("{name}: no gradient").into());
        };
        let scale = g.abs()?.max_all()?.to_scalar::<f64>()?.max(1e-12);
        grad_gap = grad_gap.max((a - g)?.abs()?.max_all()?.to_scalar::<f64>()? / scale);
    }
    println!(
        "final states: largest gap {state_gap:.1e}; parameter gradients: largest relative gap {grad_gap:.1e}"
    );
    println!(
        "forward and backward: fused scan {:.1} ms, loop of cells {:.1} ms",
        fused_time.as_secs_f64() * 1e3,
        graph_time.as_secs_f64() * 1e3
    );
    if state_gap > 1e-10 || grad_gap > 1e-8 {
        return Err("the fused scan and the loop of cells disagree".into());
    }
    Ok(())
}
