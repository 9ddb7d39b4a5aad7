//! Activations, with `tanh` as `2 sigmoid(2x) - 1` (candle's CPU `tanh` is several times slower than its
//! sigmoid).

use candle_core::{Result, Tensor};

/// `tanh(x)` computed as `2 sigmoid(2x) - 1`.
pub fn fast_tanh(x: &Tensor) -> Result<Tensor> {
    candle_nn::ops::sigmoid(&x.affine(2.0, 0.0)?)?.affine(2.0, -1.0)
}

/// A hidden-layer nonlinearity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Activation {
    /// `tanh` (fast form).
    #[default]
    Tanh,
    /// `elu(x)`, alpha 1.
    Elu,
    /// `max(x, 0)`.
    Relu,
}

impl Activation {
    /// Applies the activation.
    pub fn apply(self, x: &Tensor) -> Result<Tensor> {
        match self {
            Activation::Tanh => fast_tanh(x),
            Activation::Elu => x.elu(1.0),
            Activation::Relu => x.relu(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_tanh_is_tanh() {
        let x = Tensor::new(&[-20.0f64, -1.3, 0.0, 0.4, 8.0], &candle_core::Device::Cpu).unwrap();
        let a: Vec<f64> = fast_tanh(&x).unwrap().to_vec1().unwrap();
        let b: Vec<f64> = x.tanh().unwrap().to_vec1().unwrap();
        assert!(a.iter().zip(&b).all(|(p, q)| (p - q).abs() < 1e-15));
    }
}
