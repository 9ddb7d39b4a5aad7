//! Multilayer perceptrons: a plain one, and `K` independent ones evaluated together (block-diagonal).

use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;

use crate::activation::Activation;
use crate::fused_mlp::FusedBandMlp;
use crate::linear::{BandLinear, Linear};

/// `widths[0] -> ... -> widths[n]` with `act` between layers (none after the last).
#[derive(Debug, Clone)]
pub struct Mlp {
    /// The layers.
    pub layers: Vec<Linear>,
    /// The nonlinearity.
    pub act: Activation,
}

impl Mlp {
    /// Layers `l0, l1, ...` under `vb`.
    pub fn new(widths: &[usize], act: Activation, vb: VarBuilder<'_>) -> Result<Mlp> {
        let layers = widths
            .windows(2)
            .enumerate()
            .map(|(i, w)| Linear::new(w[0], w[1], vb.pp(format!("l{i}"))))
            .collect::<Result<_>>()?;
        Ok(Mlp { layers, act })
    }

    /// Applies the MLP over the last axis.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        chain(x, &self.layers, self.act, |l, h| l.forward(h))
    }
}

/// Applies `layers` in turn with `act` between them (not after the last).
fn chain<L>(
    x: &Tensor,
    layers: &[L],
    act: Activation,
    f: impl Fn(&L, &Tensor) -> Result<Tensor>,
) -> Result<Tensor> {
    let mut h = x.clone();
    for (i, l) in layers.iter().enumerate() {
        h = f(l, &h)?;
        if i + 1 < layers.len() {
            h = act.apply(&h)?;
        }
    }
    Ok(h)
}

/// `K` MLPs of the same widths on `(K, B, in)`: block-diagonal in the bands, one batched matmul per layer.
#[derive(Debug, Clone)]
pub struct BandMlp {
    /// The layers.
    pub layers: Vec<BandLinear>,
    /// The nonlinearity.
    pub act: Activation,
}

impl BandMlp {
    /// `k` MLPs, layers `l0, l1, ...` under `vb`.
    pub fn new(k: usize, widths: &[usize], act: Activation, vb: VarBuilder<'_>) -> Result<BandMlp> {
        let layers = widths
            .windows(2)
            .enumerate()
            .map(|(i, w)| BandLinear::new(k, w[0], w[1], vb.pp(format!("l{i}"))))
            .collect::<Result<_>>()?;
        Ok(BandMlp { layers, act })
    }

    /// `(K, B, in) -> (K, B, out)`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        chain(x, &self.layers, self.act, |l, h| l.forward(h))
    }

    /// The same map on `(K, ..., in)` (every row of every band) as one op with a hand-written backward
    /// ([`FusedBandMlp`]): for large inputs, where candle's separate matmul, bias and activation nodes (and
    /// their backward passes) cost more than the arithmetic.
    pub fn forward_fused(&self, x: &Tensor) -> Result<Tensor> {
        FusedBandMlp::new(self, None)?.forward(x)
    }
}

impl From<BandLinear> for BandMlp {
    /// One affine layer as a (one-layer) MLP.
    fn from(l: BandLinear) -> BandMlp {
        BandMlp { layers: vec![l], act: Activation::default() }
    }
}
