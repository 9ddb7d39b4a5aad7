//! The vector field `dy/dt = f(t, y)`.

use candle_core::{Result, Tensor, Var};

/// A vector field: `eval(t, y)` returns `dy/dt`, a tensor of `y`'s shape and dtype.
pub trait OdeFunc {
    /// `dy/dt` at time `t` and state `y`.
    fn eval(&self, t: f64, y: &Tensor) -> Result<Tensor>;
}

impl<F> OdeFunc for F
where
    F: Fn(f64, &Tensor) -> Result<Tensor>,
{
    fn eval(&self, t: f64, y: &Tensor) -> Result<Tensor> {
        self(t, y)
    }
}

/// A vector field that declares its trainable parameters, for the adjoint method
/// ([`crate::odeint_adjoint`]): their gradients are computed by solving the adjoint system backwards.
pub trait AdjointOdeFunc: OdeFunc {
    /// The `Var`s that `eval` uses.
    fn params(&self) -> Vec<Var>;
}
