//! Shared test problems with known solutions; they drive the tests and the benchmarks (and are public so that
//! downstream crates can check their own solver use against them).
//!
//! - [`ExpDecay`]: `y' = -k y` elementwise, `y(t) = y0 e^{-k (t - t0)}`.
//! - [`DampedRotation`]: `y' = A y` on the last axis (size 2), `A = [[-a, -w], [w, -a]]`,
//!   `y(t) = e^{-a (t - t0)} R(w (t - t0)) y0` (the matrix exponential of `A`).
//! - [`CosScalar`]: the time-dependent `y' = cos(t) y`, `y(t) = y0 e^{sin t - sin t0}`.
//! - [`Mlp`]: a small multilayer perceptron with ELU activations and fixed weights, `y' = MLP(y)`, no closed
//!   form (references come from torchdiffeq and from very tight tolerances).

use candle_core::{DType, Device, Result, Tensor, Var};

use crate::func::{AdjointOdeFunc, OdeFunc};

/// `y' = -k y` with per-element rates `k` (broadcast over leading axes).
#[derive(Debug, Clone)]
pub struct ExpDecay {
    /// The rates, broadcastable to the state.
    pub rates: Tensor,
}

impl OdeFunc for ExpDecay {
    fn eval(&self, _t: f64, y: &Tensor) -> Result<Tensor> {
        y.broadcast_mul(&self.rates)?.neg()
    }
}

impl ExpDecay {
    /// `y(t)` from `y(t0) = y0`.
    pub fn exact(&self, y0: &Tensor, t0: f64, t: f64) -> Result<Tensor> {
        y0.broadcast_mul(&self.rates.affine(-(t - t0), 0.0)?.exp()?)
    }
}

/// `y' = A y` over the last axis (size 2), `A = [[-alpha, -omega], [omega, -alpha]]`.
#[derive(Debug, Clone, Copy)]
pub struct DampedRotation {
    /// Damping rate.
    pub alpha: f64,
    /// Angular velocity.
    pub omega: f64,
}

impl DampedRotation {
    fn apply(y: &Tensor, m: [[f64; 2]; 2]) -> Result<Tensor> {
        let dims = y.dims().to_vec();
        let n = y.elem_count() / 2;
        let a = Tensor::new(&[[m[0][0], m[1][0]], [m[0][1], m[1][1]]], y.device())?.to_dtype(y.dtype())?;
        y.reshape((n, 2))?.matmul(&a)?.reshape(dims)
    }

    /// `y(t)` from `y(t0) = y0`: `e^{-alpha s} R(omega s) y0`, `s = t - t0`.
    pub fn exact(&self, y0: &Tensor, t0: f64, t: f64) -> Result<Tensor> {
        let s = t - t0;
        let (sn, cs) = (self.omega * s).sin_cos();
        let d = (-self.alpha * s).exp();
        Self::apply(y0, [[d * cs, -d * sn], [d * sn, d * cs]])
    }
}

impl OdeFunc for DampedRotation {
    fn eval(&self, _t: f64, y: &Tensor) -> Result<Tensor> {
        Self::apply(y, [[-self.alpha, -self.omega], [self.omega, -self.alpha]])
    }
}

/// `y' = cos(t) y`.
#[derive(Debug, Clone, Copy, Default)]
pub struct CosScalar;

impl OdeFunc for CosScalar {
    fn eval(&self, t: f64, y: &Tensor) -> Result<Tensor> {
        y.affine(t.cos(), 0.0)
    }
}

impl CosScalar {
    /// `y(t) = y0 e^{sin t - sin t0}`.
    pub fn exact(&self, y0: &Tensor, t0: f64, t: f64) -> Result<Tensor> {
        y0.affine((t.sin() - t0.sin()).exp(), 0.0)
    }
}

/// `y' = W_n elu(... elu(W_1 y + b_1) ...) + b_n` on the last axis; weights are `Var`s (inputs x outputs).
#[derive(Debug, Clone)]
pub struct Mlp {
    /// `(weight (in, out), bias (out))` per layer.
    pub layers: Vec<(Var, Var)>,
}

/// SplitMix64: a reproducible stream for weights (candle's CPU RNG cannot be seeded).
fn splitmix(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

impl Mlp {
    /// An MLP with layer widths `sizes` (e.g. `[96, 128, 128, 96]`), weights and biases uniform in
    /// `±1/sqrt(fan_in)` (PyTorch's `nn.Linear` default range) from a SplitMix64 stream seeded with `seed`.
    pub fn seeded(sizes: &[usize], seed: u64, dtype: DType, device: &Device) -> Result<Mlp> {
        let mut state = seed;
        let mut layers = Vec::new();
        for w in sizes.windows(2) {
            let (fan_in, fan_out) = (w[0], w[1]);
            let bound = 1.0 / (fan_in as f64).sqrt();
            let mut draw = |n: usize| -> Vec<f64> {
                (0..n).map(|_| (2.0 * splitmix(&mut state) - 1.0) * bound).collect()
            };
            let weight =
                Tensor::from_vec(draw(fan_in * fan_out), (fan_in, fan_out), device)?.to_dtype(dtype)?;
            let bias = Tensor::from_vec(draw(fan_out), fan_out, device)?.to_dtype(dtype)?;
            layers.push((Var::from_tensor(&weight)?, Var::from_tensor(&bias)?));
        }
        Ok(Mlp { layers })
    }

    /// The weights as named tensors (`w0, b0, w1, ...`), e.g. for `Tensor::write_npz`, so that another
    /// implementation can read the same field.
    pub fn named_tensors(&self) -> Vec<(String, Tensor)> {
        self.layers
            .iter()
            .enumerate()
            .flat_map(|(i, (w, b))| {
                [(format!("w{i}"), w.as_tensor().clone()), (format!("b{i}"), b.as_tensor().clone())]
            })
            .collect()
    }

    /// An MLP from named tensors `w0, b0, w1, b1, ...` (weights `(in, out)`), converted to `dtype`.
    pub fn from_named(tensors: &[(String, Tensor)], dtype: DType) -> Result<Mlp> {
        let get = |name: String| -> Result<Tensor> {
            tensors
                .iter()
                .find(|(n, _)| *n == name)
                .map(|(_, t)| t.clone())
                .ok_or_else(|| candle_core::Error::Msg(format!("MLP weights: no tensor named {name}")))
        };
        let n = tensors.iter().filter(|(n, _)| n.starts_with('w')).count();
        let layers = (0..n)
            .map(|i| {
                let w = Var::from_tensor(&get(format!("w{i}"))?.to_dtype(dtype)?)?;
                let b = Var::from_tensor(&get(format!("b{i}"))?.to_dtype(dtype)?)?;
                Ok((w, b))
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Mlp { layers })
    }
}

impl OdeFunc for Mlp {
    fn eval(&self, _t: f64, y: &Tensor) -> Result<Tensor> {
        let dims = y.dims().to_vec();
        let width = *dims.last().unwrap_or(&1);
        let mut h = y.reshape((y.elem_count() / width.max(1), width))?;
        for (i, (w, b)) in self.layers.iter().enumerate() {
            h = h.matmul(w.as_tensor())?.broadcast_add(b.as_tensor())?;
            if i + 1 < self.layers.len() {
                h = h.elu(1.0)?;
            }
        }
        let mut out_dims = dims;
        if let Some(last) = out_dims.last_mut() {
            *last = h.dim(1)?;
        }
        h.reshape(out_dims)
    }
}

impl AdjointOdeFunc for Mlp {
    fn params(&self) -> Vec<Tensor> {
        self.layers.iter().flat_map(|(w, b)| [w.as_tensor().clone(), b.as_tensor().clone()]).collect()
    }
}
