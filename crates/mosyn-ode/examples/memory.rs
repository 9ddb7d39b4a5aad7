//! Peak memory of one training step through the solver vs by the adjoint, on the benchmark's MLP field.
//! Run under `/usr/bin/time -v`: `cargo run --release -p mosyn-ode --example memory -- direct|adjoint [T_END]`.
#![allow(clippy::print_stdout)]

use std::sync::Arc;

use candle_core::{DType, Device, Tensor, Var};
use mosyn_ode::problems::Mlp;
use mosyn_ode::{AdjointOptions, SolveOptions, odeint, odeint_adjoint};

fn main() -> candle_core::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let mode = args.get(1).map_or("direct", String::as_str);
    let t_end: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(5.11);
    let dev = Device::Cpu;
    let f = Mlp::seeded(&[96, 128, 128, 96], 7, DType::F32, &dev)?;
    let y0 = Tensor::from_vec(
        (0..64 * 96).map(|i| ((i / 96) as f32 * 0.1 + (i % 96) as f32 * 0.37).sin()).collect::<Vec<f32>>(),
        (64, 96),
        &dev,
    )?;
    let y = Var::from_tensor(&y0)?;
    // Few outputs, a long horizon: memory is then about steps, not outputs.
    let ts = [0.0, t_end / 2.0, t_end];
    let opts = SolveOptions::dopri5(1e-5, 1e-7);
    let (nfe, gnorm) = if mode == "adjoint" {
        let sol = odeint_adjoint(Arc::new(f.clone()), y.as_tensor(), &ts, &opts, &AdjointOptions::default())?;
        let grads = sol.ys.sqr()?.sum_all()?.backward()?;
        let back = sol.backward_stats().expect("the backward pass ran the adjoint solve");
        (sol.stats.nfe + back.nfe, grads.get(y.as_tensor()).unwrap().sqr()?.sum_all()?.to_scalar::<f32>()?)
    } else {
        let sol = odeint(&f, y.as_tensor(), &ts, &opts)?;
        let grads = sol.ys.sqr()?.sum_all()?.backward()?;
        (sol.stats.nfe, grads.get(y.as_tensor()).unwrap().sqr()?.sum_all()?.to_scalar::<f32>()?)
    };
    println!("{mode} t_end {t_end}: nfe {nfe}, |dL/dy0|^2 {gnorm:.6e}");
    Ok(())
}
