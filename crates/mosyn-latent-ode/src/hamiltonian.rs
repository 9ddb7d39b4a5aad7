//! A Hamiltonian latent field, `f(z) = J ∇H(z)`: the flow keeps the learned energy `H` and the volume of every
//! set of latents, so it has no attractors and long paths cannot settle into a still pose.

use candle_core::{Result, Tensor};
use candle_nn::{Init, VarBuilder};
use mosyn_nn::{BandLinear, dense_broadcast, fast_tanh};

/// Per band, the energy `H(z) = sum_u a_u log cosh(v_u)` of an MLP's last pre-activations `v`, inner layers
/// `tanh`; its field is `J ∇H` with `J` the canonical rotation on the latent's pairs `(z_2p, z_2p+1)`
/// (`f_2p = -∂H/∂z_2p+1`, `f_2p+1 = ∂H/∂z_2p`; an odd last latent has no partner and stays put).
#[derive(Debug, Clone)]
pub struct Hamiltonian {
    /// The energy MLP's layers, `(K, in, out)` each; every output goes through `log cosh` into `H`.
    pub layers: Vec<BandLinear>,
    /// `(K, 1, h)`: the weights `a` of the last layer's units in `H`.
    pub energy: Tensor,
    /// `(K, L, L)`: `J^T`, for `∇H J^T` on rows.
    symplectic: Tensor,
}

impl Hamiltonian {
    /// `k` bands of latent size `l`, energy MLP of `layers` hidden layers of width `hidden` (layers `l0, l1,
    /// ...` and `energy` under `vb`).
    pub fn new(k: usize, l: usize, hidden: usize, layers: usize, vb: VarBuilder<'_>) -> Result<Hamiltonian> {
        let mut widths = vec![l];
        widths.extend(std::iter::repeat_n(hidden, layers.max(1)));
        let layers = widths
            .windows(2)
            .enumerate()
            .map(|(i, w)| BandLinear::new(k, w[0], w[1], vb.pp(format!("l{i}"))))
            .collect::<Result<Vec<_>>>()?;
        let bound = 1.0 / (hidden as f64).sqrt();
        let energy = vb.get_with_hints((k, 1, hidden), "energy", Init::Uniform { lo: -bound, up: bound })?;
        let mut j = vec![0.0f64; l * l];
        for p in 0..l / 2 {
            let (a, b) = (2 * p, 2 * p + 1);
            j[a * l + b] = 1.0;
            j[b * l + a] = -1.0;
        }
        let one = Tensor::from_vec(j, (1, l, l), vb.device())?.to_dtype(vb.dtype())?;
        Ok(Hamiltonian { layers, energy, symplectic: one.broadcast_as((k, l, l))?.contiguous()? })
    }

    /// The parameters (for the adjoint method).
    pub fn params(&self) -> Vec<Tensor> {
        let mut p: Vec<Tensor> =
            self.layers.iter().flat_map(|l| [l.weight.clone(), l.bias.clone()]).collect();
        p.push(self.energy.clone());
        p
    }

    /// `∇H(z)` on `(K, N, L)`, by the chain rule written out (so that autograd differentiates it in the
    /// parameters like any other expression).
    pub fn gradient(&self, z: &Tensor) -> Result<Tensor> {
        let mut acts = Vec::with_capacity(self.layers.len());
        let mut h = z.clone();
        for layer in &self.layers {
            h = fast_tanh(&layer.forward(&h)?)?;
            acts.push(h.clone());
        }
        // d H / d v_last = a tanh(v_last); back through the inner tanh layers.
        let n = self.layers.len();
        let last = &acts[n - 1];
        let mut d = last.mul(&dense_broadcast(&self.energy, last.dims())?)?;
        for i in (1..n).rev() {
            let back = d.matmul(&self.layers[i].weight.transpose(1, 2)?)?;
            d = (back * (1.0 - acts[i - 1].sqr()?)?)?;
        }
        d.matmul(&self.layers[0].weight.transpose(1, 2)?)
    }

    /// The field `J ∇H(z)`: `(K, N, L)`.
    pub fn field(&self, z: &Tensor) -> Result<Tensor> {
        self.gradient(z)?.matmul(&self.symplectic)
    }

    /// `H(z)` per band and row, `(K, N)` (for tests and diagnostics).
    pub fn energy(&self, z: &Tensor) -> Result<Tensor> {
        let mut h = z.clone();
        let mut v = z.clone();
        for layer in &self.layers {
            v = layer.forward(&h)?;
            h = fast_tanh(&v)?;
        }
        // log cosh v = |v| + ln(1 + exp(-2|v|)) - ln 2
        let a = v.abs()?;
        let lc = ((&a + (a.affine(-2.0, 0.0)?.exp()? + 1.0)?.log()?)? - std::f64::consts::LN_2)?;
        lc.broadcast_mul(&self.energy)?.sum(2)
    }

    /// The energy whose field is `z R^T` for a fixed rotation `R^T` made of the same pairs (the oscillators):
    /// `½ z · (z R^T J)`, `(K, N)`.
    pub fn quadratic_energy(&self, z: &Tensor, rotation: &Tensor) -> Result<Tensor> {
        let grad = z.matmul(rotation)?.matmul(&self.symplectic.transpose(1, 2)?)?;
        (z * grad)?.sum(2)? * 0.5
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};
    use mosyn_elbo::{ElboCtx, ParamStore};

    /// `gradient` is the gradient of `energy` (central differences in f64), for one and two hidden layers.
    #[test]
    fn the_gradient_is_the_energy_gradient() -> Result<()> {
        let dev = Device::Cpu;
        for layers in [1, 2] {
            let store = ParamStore::new(7);
            let h = Hamiltonian::new(2, 6, 9, layers, store.var_builder(DType::F64, &dev))?;
            let z = ElboCtx::eval(5).rng.normal_tensor((2, 3, 6), DType::F64, &dev)?;
            let g: Vec<Vec<Vec<f64>>> = h.gradient(&z)?.to_vec3()?;
            let eps = 1e-6;
            for i in 0..6 {
                let mut e = vec![0.0f64; 6];
                e[i] = eps;
                let e = Tensor::from_vec(e, (1, 1, 6), &dev)?;
                let up = h.energy(&z.broadcast_add(&e)?)?;
                let down = h.energy(&z.broadcast_sub(&e)?)?;
                let fd: Vec<Vec<f64>> = ((up - down)? / (2.0 * eps))?.to_vec2()?;
                for (k, row) in fd.iter().enumerate() {
                    for (n, v) in row.iter().enumerate() {
                        assert!((v - g[k][n][i]).abs() < 1e-7, "layers {layers}: {v} vs {}", g[k][n][i]);
                    }
                }
            }
        }
        Ok(())
    }

    /// The field is orthogonal to the gradient (`dH/dt = 0`), and an odd last latent does not move.
    #[test]
    fn the_field_keeps_the_energy() -> Result<()> {
        let dev = Device::Cpu;
        let h = Hamiltonian::new(1, 5, 8, 2, ParamStore::new(3).var_builder(DType::F64, &dev))?;
        let z = ElboCtx::eval(2).rng.normal_tensor((1, 4, 5), DType::F64, &dev)?;
        let dot = (h.field(&z)? * h.gradient(&z)?)?.sum(2)?.abs()?.max_all()?.to_scalar::<f64>()?;
        assert!(dot < 1e-12, "{dot}");
        let last = h.field(&z)?.narrow(2, 4, 1)?.abs()?.max_all()?.to_scalar::<f64>()?;
        assert_eq!(last, 0.0);
        Ok(())
    }
}
