//! Optimisers with saveable state: AdamW (decoupled weight decay) and SGD with (Nesterov) momentum. They work
//! on detached tensors, so an update never extends the autograd graph.

use std::collections::BTreeMap;

use candle_core::backprop::GradStore;
use candle_core::{Result, Tensor, Var};

/// Which optimiser, with its hyperparameters.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum OptimizerConfig {
    /// AdamW (Loshchilov & Hutter).
    Adamw {
        /// First-moment decay.
        beta1: f64,
        /// Second-moment decay.
        beta2: f64,
        /// Denominator epsilon.
        eps: f64,
        /// Decoupled weight decay.
        weight_decay: f64,
    },
    /// SGD with momentum (the paper's: 0.9), optionally Nesterov.
    Sgd {
        /// Momentum factor.
        momentum: f64,
        /// Nesterov momentum.
        nesterov: bool,
        /// L2 weight decay added to the gradient.
        weight_decay: f64,
    },
}

impl Default for OptimizerConfig {
    fn default() -> Self {
        OptimizerConfig::Adamw { beta1: 0.9, beta2: 0.999, eps: 1e-8, weight_decay: 1e-4 }
    }
}

impl OptimizerConfig {
    /// SGD with the paper's momentum 0.9.
    pub fn sgd() -> Self {
        OptimizerConfig::Sgd { momentum: 0.9, nesterov: false, weight_decay: 0.0 }
    }

    /// Checks the hyperparameters.
    pub fn validate(&self) -> std::result::Result<(), String> {
        let ok = match *self {
            OptimizerConfig::Adamw { beta1, beta2, eps, weight_decay } => {
                (0.0..1.0).contains(&beta1) && (0.0..1.0).contains(&beta2) && eps > 0.0 && weight_decay >= 0.0
            }
            OptimizerConfig::Sgd { momentum, weight_decay, .. } => {
                (0.0..1.0).contains(&momentum) && weight_decay >= 0.0
            }
        };
        if ok { Ok(()) } else { Err(format!("optimizer: invalid hyperparameters {self:?}")) }
    }
}

/// An optimiser over named parameters; `state` holds its per-parameter tensors by name.
#[derive(Debug, Clone)]
pub struct Optimizer {
    /// The hyperparameters.
    pub config: OptimizerConfig,
    /// Steps taken.
    pub steps: u64,
    /// Per-parameter state (`m.<name>`, `v.<name>` for AdamW; `buf.<name>` for SGD).
    pub state: BTreeMap<String, Tensor>,
}

impl Optimizer {
    /// A fresh optimiser.
    pub fn new(config: OptimizerConfig) -> Self {
        Optimizer { config, steps: 0, state: BTreeMap::new() }
    }

    /// One update of every parameter that has a gradient, with learning rate `lr`.
    pub fn step(&mut self, params: &[(String, Var)], grads: &GradStore, lr: f64) -> Result<()> {
        self.steps += 1;
        let t = self.steps as f64;
        for (name, var) in params {
            let Some(g) = grads.get(var.as_tensor()) else { continue };
            let g = g.detach();
            let theta = var.as_tensor().detach();
            let updated = match self.config {
                OptimizerConfig::Adamw { beta1, beta2, eps, weight_decay } => {
                    let m = match self.state.get(&format!("m.{name}")) {
                        Some(m) => (m.affine(beta1, 0.0)? + g.affine(1.0 - beta1, 0.0)?)?,
                        None => g.affine(1.0 - beta1, 0.0)?,
                    };
                    let v = match self.state.get(&format!("v.{name}")) {
                        Some(v) => (v.affine(beta2, 0.0)? + g.sqr()?.affine(1.0 - beta2, 0.0)?)?,
                        None => g.sqr()?.affine(1.0 - beta2, 0.0)?,
                    };
                    let mhat = m.affine(1.0 / (1.0 - beta1.powf(t)), 0.0)?;
                    let vhat = v.affine(1.0 / (1.0 - beta2.powf(t)), 0.0)?;
                    let step = (mhat / (vhat.sqrt()? + eps)?)?;
                    self.state.insert(format!("m.{name}"), m);
                    self.state.insert(format!("v.{name}"), v);
                    (theta.affine(1.0 - lr * weight_decay, 0.0)? - step.affine(lr, 0.0)?)?
                }
                OptimizerConfig::Sgd { momentum, nesterov, weight_decay } => {
                    let g = if weight_decay > 0.0 { (g + theta.affine(weight_decay, 0.0)?)? } else { g };
                    let buf = match self.state.get(&format!("buf.{name}")) {
                        Some(b) if momentum > 0.0 => (b.affine(momentum, 0.0)? + &g)?,
                        _ => g.clone(),
                    };
                    let d = if nesterov { (g + buf.affine(momentum, 0.0)?)? } else { buf.clone() };
                    if momentum > 0.0 {
                        self.state.insert(format!("buf.{name}"), buf);
                    }
                    (theta - d.affine(lr, 0.0)?)?
                }
            };
            var.set(&updated)?;
        }
        Ok(())
    }
}

/// The global L2 norm of the gradients of `params`.
pub fn grad_norm(params: &[(String, Var)], grads: &GradStore) -> Result<f64> {
    let mut sq = 0.0;
    for (_, v) in params {
        if let Some(g) = grads.get(v.as_tensor()) {
            sq += g.sqr()?.sum_all()?.to_dtype(candle_core::DType::F64)?.to_scalar::<f64>()?;
        }
    }
    Ok(sq.sqrt())
}

/// Scales every gradient by `factor` (gradient-norm clipping).
pub fn scale_grads(params: &[(String, Var)], grads: &mut GradStore, factor: f64) -> Result<()> {
    for (_, v) in params {
        if let Some(g) = grads.remove(v.as_tensor()) {
            grads.insert(v.as_tensor(), g.detach().affine(factor, 0.0)?);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    /// Minimises (x - 3)^2 with both optimisers.
    #[test]
    fn both_optimisers_minimise_a_quadratic() {
        for (cfg, lr) in [
            (OptimizerConfig::default(), 0.1),
            (OptimizerConfig::sgd(), 0.02),
            (OptimizerConfig::Sgd { momentum: 0.9, nesterov: true, weight_decay: 0.0 }, 0.02),
        ] {
            let x = Var::new(&[0.0f64], &Device::Cpu).unwrap();
            let params = vec![("x".to_string(), x.clone())];
            let mut opt = Optimizer::new(cfg.clone());
            for _ in 0..500 {
                let loss = (x.as_tensor() - 3.0).unwrap().sqr().unwrap().sum_all().unwrap();
                let grads = loss.backward().unwrap();
                opt.step(&params, &grads, lr).unwrap();
            }
            let v = x.as_tensor().to_vec1::<f64>().unwrap()[0];
            assert!((v - 3.0).abs() < 0.02, "{cfg:?}: {v}");
        }
    }
}
