//! `mosyn-ode`: differentiable ODE solvers on candle tensors.
//!
//! [`odeint`] solves `dy/dt = f(t, y)` for states of any shape (f32 or f64) with fixed-step Euler, midpoint and
//! classic RK4, or adaptive Dormand–Prince 5(4) that takes the same steps as torchdiffeq's `dopri5`. Gradients
//! flow through the solver (every state operation is a candle op) or, in O(1) memory in the number of steps,
//! through the adjoint method ([`odeint_adjoint`]).
//!
//! ```
//! use candle_core::{Device, Tensor};
//! use mosyn_ode::{SolveOptions, odeint};
//!
//! // y' = -y, y(0) = 1  =>  y(1) = e^-1
//! let y0 = Tensor::new(&[1.0f64], &Device::Cpu)?;
//! let f = |_t: f64, y: &Tensor| y.neg();
//! let sol = odeint(&f, &y0, &[0.0, 1.0], &SolveOptions::dopri5(1e-10, 1e-12))?;
//! let y1 = sol.ys.get(1)?.get(0)?.to_scalar::<f64>()?;
//! assert!((y1 - (-1.0f64).exp()).abs() < 1e-9);
//! # Ok::<(), candle_core::Error>(())
//! ```
//!
//! This crate knows tensors and autograd; it knows nothing of models or motion.

mod adjoint;
mod dopri5;
mod error;
mod fixed;
mod func;
mod lincomb;
mod norm;
mod odeint;
mod options;
pub mod problems;
mod system;
pub mod tableau;

pub use adjoint::{AdjointGrads, AdjointOptions, AdjointSolution, adjoint_backward, odeint_adjoint};
/// The candle this crate is built on, for its tensors and variables (`mosyn_ode::candle_core::Tensor`).
pub use candle_core;
pub use error::OdeError;
pub use func::{AdjointOdeFunc, OdeFunc};
pub use odeint::odeint;
pub use options::{Method, Solution, SolveOptions, SolveStats};
