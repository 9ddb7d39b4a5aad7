//! A GRU cell with PyTorch's equations, fused: one matmul for the three input gates and one for the three hidden
//! gates per step, `tanh` as `2 sigmoid(2x) - 1`.
//!
//! `r = σ(x W_ir + b_ir + h W_hr + b_hr)`, `z = σ(x W_iz + b_iz + h W_hz + b_hz)`,
//! `n = tanh(x W_in + b_in + r ⊙ (h W_hn + b_hn))`, `h' = (1 - z) ⊙ n + z ⊙ h`.

use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;

use crate::activation::fast_tanh;
use crate::linear::{BandLinear, Linear};

/// The GRU update from input gates `gi` and hidden gates `gh` (both `(..., 3H)`, gates r, z, n on the last axis,
/// biases included) and state `h` (`(..., H)`): the next state, `(..., H)`.
pub fn gru_update(gi: &Tensor, gh: &Tensor, h: &Tensor, hs: usize) -> Result<Tensor> {
    let axis = gi.rank() - 1;
    let rz = candle_nn::ops::sigmoid(&(gi.narrow(axis, 0, 2 * hs)? + gh.narrow(axis, 0, 2 * hs)?)?)?;
    let r = rz.narrow(axis, 0, hs)?;
    let z = rz.narrow(axis, hs, hs)?;
    let n = fast_tanh(&(gi.narrow(axis, 2 * hs, hs)? + (r * gh.narrow(axis, 2 * hs, hs)?)?)?)?;
    // (1 - z) n + z h = n + z (h - n)
    &n + (z * (h - &n)?)?
}

/// One GRU cell, `input -> hidden`.
#[derive(Debug, Clone)]
pub struct GruCell {
    /// `input -> 3 hidden` (gates r, z, n).
    pub input: Linear,
    /// `hidden -> 3 hidden`.
    pub hidden: Linear,
    /// Hidden width.
    pub size: usize,
}

impl GruCell {
    /// Parameters `input.*` and `hidden.*` under `vb`.
    pub fn new(d_in: usize, hidden: usize, vb: VarBuilder<'_>) -> Result<GruCell> {
        // PyTorch initialises every GRU weight uniform in ±1/sqrt(hidden).
        let bound = 1.0 / (hidden as f64).sqrt();
        let init = candle_nn::Init::Uniform { lo: -bound, up: bound };
        let lin = |d: usize, vb: VarBuilder<'_>| -> Result<Linear> {
            Ok(Linear {
                weight: vb.get_with_hints((d, 3 * hidden), "weight", init)?,
                bias: vb.get_with_hints(3 * hidden, "bias", init)?,
            })
        };
        Ok(GruCell { input: lin(d_in, vb.pp("input"))?, hidden: lin(hidden, vb.pp("hidden"))?, size: hidden })
    }

    /// The input-gate preactivations `x W_i + b_i` for inputs that do not depend on the recurrence (compute them
    /// once per step from untracked data, or for all steps at once).
    pub fn input_gates(&self, x: &Tensor) -> Result<Tensor> {
        self.input.forward(x)
    }

    /// One step from precomputed input gates `gi` (`(B, 3H)`) and state `h` (`(B, H)`).
    pub fn step_gates(&self, gi: &Tensor, h: &Tensor) -> Result<Tensor> {
        gru_update(gi, &self.hidden.forward(h)?, h, self.size)
    }

    /// One step: `(B, in)`, `(B, H)` -> `(B, H)`.
    pub fn step(&self, x: &Tensor, h: &Tensor) -> Result<Tensor> {
        self.step_gates(&self.input_gates(x)?, h)
    }
}

/// `K` independent GRU cells stepped together on `(K, B, ·)` (one per band): batched matmuls for all bands.
#[derive(Debug, Clone)]
pub struct BandGruCell {
    /// `input -> 3 hidden` per band.
    pub input: BandLinear,
    /// `hidden -> 3 hidden` per band.
    pub hidden: BandLinear,
    /// Hidden width.
    pub size: usize,
}

impl BandGruCell {
    /// `k` cells, parameters `input.*` and `hidden.*` under `vb`.
    pub fn new(k: usize, d_in: usize, hidden: usize, vb: VarBuilder<'_>) -> Result<BandGruCell> {
        let bound = 1.0 / (hidden as f64).sqrt();
        let init = candle_nn::Init::Uniform { lo: -bound, up: bound };
        let lin = |d: usize, vb: VarBuilder<'_>| -> Result<BandLinear> {
            Ok(BandLinear {
                weight: vb.get_with_hints((k, d, 3 * hidden), "weight", init)?,
                bias: vb.get_with_hints((k, 1, 3 * hidden), "bias", init)?,
            })
        };
        Ok(BandGruCell {
            input: lin(d_in, vb.pp("input"))?,
            hidden: lin(hidden, vb.pp("hidden"))?,
            size: hidden,
        })
    }

    /// One step: `(K, B, in)`, `(K, B, H)` -> `(K, B, H)`.
    pub fn step(&self, x: &Tensor, h: &Tensor) -> Result<Tensor> {
        gru_update(&self.input.forward(x)?, &self.hidden.forward(h)?, h, self.size)
    }
}
