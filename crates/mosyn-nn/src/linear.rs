//! Affine maps with weights stored `(in, out)` (no transpose per call), initialised as PyTorch's `nn.Linear`
//! (uniform in `±1/sqrt(fan_in)`), and a per-band version applied to `(K, B, in)` in one batched matmul.

use candle_core::{Result, Tensor};
use candle_nn::{Init, VarBuilder};

/// `y = x W + b` over the last axis; `x` of any rank >= 2.
#[derive(Debug, Clone)]
pub struct Linear {
    /// `(in, out)`.
    pub weight: Tensor,
    /// `(out)`.
    pub bias: Tensor,
}

fn uniform(fan_in: usize) -> Init {
    let b = 1.0 / (fan_in as f64).sqrt();
    Init::Uniform { lo: -b, up: b }
}

impl Linear {
    /// A `d_in -> d_out` map with parameters `weight` and `bias` under `vb`.
    pub fn new(d_in: usize, d_out: usize, vb: VarBuilder<'_>) -> Result<Linear> {
        Ok(Linear {
            weight: vb.get_with_hints((d_in, d_out), "weight", uniform(d_in))?,
            bias: vb.get_with_hints(d_out, "bias", uniform(d_in))?,
        })
    }

    /// Output width.
    pub fn out_dim(&self) -> usize {
        self.weight.dims()[1]
    }

    /// `(..., in) -> (..., out)`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let dims = x.dims();
        if dims.len() == 2 {
            return x.matmul(&self.weight)?.broadcast_add(&self.bias);
        }
        let d_in = dims[dims.len() - 1];
        let lead: usize = dims[..dims.len() - 1].iter().product();
        let mut out_dims = dims.to_vec();
        *out_dims.last_mut().expect("rank >= 1") = self.out_dim();
        x.reshape((lead, d_in))?.matmul(&self.weight)?.broadcast_add(&self.bias)?.reshape(out_dims)
    }
}

/// `K` independent affine maps: `(K, B, in) -> (K, B, out)`, weight `(K, in, out)`, bias `(K, 1, out)`.
#[derive(Debug, Clone)]
pub struct BandLinear {
    /// `(K, in, out)`.
    pub weight: Tensor,
    /// `(K, 1, out)`.
    pub bias: Tensor,
}

impl BandLinear {
    /// `k` maps `d_in -> d_out`.
    pub fn new(k: usize, d_in: usize, d_out: usize, vb: VarBuilder<'_>) -> Result<BandLinear> {
        Ok(BandLinear {
            weight: vb.get_with_hints((k, d_in, d_out), "weight", uniform(d_in))?,
            bias: vb.get_with_hints((k, 1, d_out), "bias", uniform(d_in))?,
        })
    }

    /// `(K, B, in) -> (K, B, out)`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let y = x.matmul(&self.weight)?;
        y.add(&dense_broadcast(&self.bias, y.dims())?)
    }
}

/// `t` broadcast to `dims` as a contiguous tensor. Candle adds or multiplies a `(K, 1, n)` tensor broadcast
/// along a middle axis element by element through strided indices; a contiguous pair goes in one vectorised
/// pass. The values, and the gradient (the broadcast's sum over the repeated axis), are the same as
/// `broadcast_add` / `broadcast_mul` give.
pub fn dense_broadcast(t: &Tensor, dims: &[usize]) -> Result<Tensor> {
    t.broadcast_as(dims)?.contiguous()
}
