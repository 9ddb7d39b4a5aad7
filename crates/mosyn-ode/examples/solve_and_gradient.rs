//! An ODE solve and its gradient, two ways: a harmonic oscillator `x'' = -ω² x` with a trainable frequency ω,
//! solved with Dormand–Prince; the gradient of `x(T)` with respect to the start and to ω by backpropagation
//! through the solver and by the adjoint method, against the closed form.
//!
//! Run: `cargo run --release -p mosyn-ode --example solve_and_gradient`.
#![allow(clippy::print_stdout)] // an example reports what it did

use std::sync::Arc;

use mosyn_ode::candle_core::{self, Device, Result, Tensor, Var};
use mosyn_ode::{AdjointOdeFunc, AdjointOptions, OdeFunc, SolveOptions, odeint, odeint_adjoint};

/// `[x, v]' = [v, -ω² x]` with ω a parameter.
struct Oscillator {
    omega: Var,
}

impl OdeFunc for Oscillator {
    fn eval(&self, _t: f64, y: &Tensor) -> Result<Tensor> {
        let (x, v) = (y.narrow(0, 0, 1)?, y.narrow(0, 1, 1)?);
        let w2 = self.omega.as_tensor().sqr()?;
        Tensor::cat(&[v, x.mul(&w2)?.neg()?], 0)
    }
}

impl AdjointOdeFunc for Oscillator {
    fn params(&self) -> Vec<Tensor> {
        vec![self.omega.as_tensor().clone()]
    }
}

fn main() -> Result<()> {
    let dev = Device::Cpu;
    let (w, t_end) = (1.3f64, 2.0f64);
    let f = Arc::new(Oscillator { omega: Var::new(&[w], &dev)? });
    let y0 = Var::new(&[1.0f64, 0.0], &dev)?;
    let opts = SolveOptions::dopri5(1e-10, 1e-12);

    // x(T) = x0 cos(ωT) + v0 sin(ωT) / ω, so with x0 = 1, v0 = 0: dx/dx0 = cos(ωT), dx/dv0 = sin(ωT) / ω,
    // dx/dω = -T sin(ωT).
    let exact = [(w * t_end).cos(), (w * t_end).sin() / w, -t_end * (w * t_end).sin()];
    let sol = odeint(f.as_ref(), y0.as_tensor(), &[0.0, t_end], &opts)?;
    let x_end = sol.ys.get(1)?.get(0)?;
    println!(
        "x({t_end}) = {:.10} (closed form {:.10}), {} field evaluations",
        x_end.to_scalar::<f64>()?,
        (w * t_end).cos(),
        sol.stats.nfe
    );
    let report = |how: &str, g: &candle_core::backprop::GradStore| -> Result<()> {
        let dy0 = g.get(y0.as_tensor()).expect("a gradient for y0").to_vec1::<f64>()?;
        let dw = g.get(f.omega.as_tensor()).expect("a gradient for omega").to_vec1::<f64>()?[0];
        let got = [dy0[0], dy0[1], dw];
        let err = got.iter().zip(&exact).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        println!(
            "{how}: dx/dx0 {:.8}, dx/dv0 {:.8}, dx/dω {:.8}; largest error {err:.1e}",
            got[0], got[1], got[2]
        );
        Ok(())
    };
    report("through the solver", &x_end.backward()?)?;

    // The adjoint method: no graph is kept through the steps; backward() solves the adjoint system.
    let sol = odeint_adjoint(f.clone(), y0.as_tensor(), &[0.0, t_end], &opts, &AdjointOptions::default())?;
    let grads = sol.ys.get(1)?.get(0)?.backward()?;
    report("by the adjoint method", &grads)?;
    if let Some(back) = sol.backward_stats() {
        println!("  (forward {} and backward {} field evaluations)", sol.stats.nfe, back.nfe);
    }
    Ok(())
}
