//! The vector field `dy/dt = f(t, y)`.

use candle_core::{Result, Tensor};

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
    /// The parameter tensors that `eval` uses: `Var`s (or the tensors a `VarBuilder` hands out, which are
    /// `Var`s' tensors); gradients are reported against these tensors.
    fn params(&self) -> Vec<Tensor>;
}
