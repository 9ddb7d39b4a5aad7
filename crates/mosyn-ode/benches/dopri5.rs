//! dopri5 on the shared MLP field (96 -> 128 -> 128 -> 96, ELU), batch 64, 512 output times t = i / 100,
//! rtol 1e-5, atol 1e-7: forward, forward + backward through the solver, and forward + backward by the adjoint.
//! The peer is `scripts/peer/ode_torchdiffeq.py` (same weights: both sides draw them from SplitMix64 seed 7).
//! Run: `RAYON_NUM_THREADS=1 cargo bench -p mosyn-ode`; it ends by printing the process's peak resident memory.
#![allow(clippy::print_stderr)]

use std::sync::Arc;

use candle_core::{DType, Device, Tensor, Var};
use mosyn_ode::problems::Mlp;
use mosyn_ode::{AdjointOptions, SolveOptions, odeint, odeint_adjoint};

fn main() {
    divan::main();
    // The process's peak resident memory: `cargo xtask bench` runs one bench a process (`--exact NAME`) and
    // reports each one's peak above that of a process that runs none.
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let kb = status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:")?.trim().strip_suffix("kB")?.trim().parse::<f64>().ok());
    if let Some(kb) = kb {
        eprintln!("peak RSS: {:.1} MiB", kb / 1024.0);
    }
}

struct Setup {
    f: Mlp,
    y0: Tensor,
    ts: Vec<f64>,
    opts: SolveOptions,
}

fn setup() -> Setup {
    let dev = Device::Cpu;
    let f = Mlp::seeded(&[96, 128, 128, 96], 7, DType::F32, &dev).unwrap();
    // y0[b, d] = sin(0.1 b + 0.37 d), the same formula in the peer.
    let y0 = Tensor::from_vec(
        (0..64 * 96).map(|i| ((i / 96) as f64 * 0.1 + (i % 96) as f64 * 0.37).sin()).collect::<Vec<f64>>(),
        (64, 96),
        &dev,
    )
    .unwrap()
    .to_dtype(DType::F32)
    .unwrap();
    let ts: Vec<f64> = (0..512).map(|i| i as f64 / 100.0).collect();
    Setup { f, y0, ts, opts: SolveOptions::dopri5(1e-5, 1e-7) }
}

fn loss_weights(shape: &[usize]) -> Tensor {
    let n: usize = shape.iter().product();
    Tensor::arange(0f32, n as f32, &Device::Cpu)
        .unwrap()
        .affine(1e-3, 0.0)
        .unwrap()
        .cos()
        .unwrap()
        .reshape(shape)
        .unwrap()
}

#[divan::bench(sample_count = 10)]
fn forward(bencher: divan::Bencher<'_, '_>) {
    let s = setup();
    let nfe = odeint(&s.f, &s.y0, &s.ts, &s.opts).unwrap().stats.nfe;
    eprintln!("dopri5 forward: nfe {nfe}");
    bencher.bench_local(|| odeint(&s.f, &s.y0, &s.ts, &s.opts).unwrap());
}

#[divan::bench(sample_count = 10)]
fn forward_backward(bencher: divan::Bencher<'_, '_>) {
    let s = setup();
    let y = Var::from_tensor(&s.y0).unwrap();
    let g = loss_weights(&[512, 64, 96]);
    bencher.bench_local(|| {
        let sol = odeint(&s.f, y.as_tensor(), &s.ts, &s.opts).unwrap();
        (sol.ys * &g).unwrap().sum_all().unwrap().backward().unwrap()
    });
}

#[divan::bench(sample_count = 10)]
fn adjoint_forward_backward(bencher: divan::Bencher<'_, '_>) {
    let s = setup();
    let y = Var::from_tensor(&s.y0).unwrap();
    let g = loss_weights(&[512, 64, 96]);
    let f = Arc::new(s.f.clone());
    {
        let sol =
            odeint_adjoint(f.clone(), y.as_tensor(), &s.ts, &s.opts, &AdjointOptions::default()).unwrap();
        (&sol.ys * &g).unwrap().sum_all().unwrap().backward().unwrap();
        let back = sol.backward_stats().unwrap();
        eprintln!("adjoint: forward nfe {}, backward nfe {}", sol.stats.nfe, back.nfe);
    }
    bencher.bench_local(|| {
        let sol =
            odeint_adjoint(f.clone(), y.as_tensor(), &s.ts, &s.opts, &AdjointOptions::default()).unwrap();
        (&sol.ys * &g).unwrap().sum_all().unwrap().backward().unwrap()
    });
}
