//! A per-band diagonal Gaussian prior `p(z^j) = N(m_j, diag exp(s_j))` over `(K, N, L)` latents, fixed at
//! N(0, I) or learned; the learned one moves to the moments of each band's aggregate posterior, so prior draws
//! land where the encoder puts real windows.

use candle_core::{DType, Device, Result, Tensor};
use candle_nn::{Init, VarBuilder};

use mosyn_elbo::SeededRng;
use mosyn_elbo::gaussian::{LN_2PI, kl_diag, kl_std_normal};

/// The prior of `K` bands of `L` latents.
#[derive(Debug, Clone)]
pub struct BandPrior {
    k: usize,
    latent: usize,
    /// `(K, 1, L)` means and log-variances, or `None` for N(0, I).
    learned: Option<(Tensor, Tensor)>,
}

impl BandPrior {
    /// The fixed N(0, I) prior.
    pub fn standard(k: usize, latent: usize) -> BandPrior {
        BandPrior { k, latent, learned: None }
    }

    /// A learned prior with parameters `mean` and `logvar` under `vb`, starting at N(0, I).
    pub fn learned(k: usize, latent: usize, vb: VarBuilder<'_>) -> Result<BandPrior> {
        let mean = vb.get_with_hints((k, 1, latent), "mean", Init::Const(0.0))?;
        let logvar = vb.get_with_hints((k, 1, latent), "logvar", Init::Const(0.0))?;
        Ok(BandPrior { k, latent, learned: Some((mean, logvar)) })
    }

    /// Elementwise `KL(N(mu, exp(logvar)) || p)`: `(K, N, L)`.
    pub fn kl(&self, mu: &Tensor, logvar: &Tensor) -> Result<Tensor> {
        match &self.learned {
            None => kl_std_normal(mu, logvar),
            Some((m, s)) => kl_diag(mu, &logvar.exp()?, m, &s.exp()?),
        }
    }

    /// Elementwise `log p(z)`: `(K, N, L)`.
    pub fn log_density(&self, z: &Tensor) -> Result<Tensor> {
        match &self.learned {
            None => (z.sqr()? + LN_2PI)?.affine(-0.5, 0.0),
            Some((m, s)) => {
                let q = z.broadcast_sub(m)?.sqr()?.broadcast_mul(&s.neg()?.exp()?)?;
                (q.broadcast_add(s)? + LN_2PI)?.affine(-0.5, 0.0)
            }
        }
    }

    /// `n` draws per band: `(K, n, L)`.
    pub fn sample(&self, n: usize, rng: &mut SeededRng, dtype: DType, device: &Device) -> Result<Tensor> {
        let eps = rng.normal_tensor((self.k, n, self.latent), dtype, device)?;
        match &self.learned {
            None => Ok(eps),
            Some((m, s)) => eps.broadcast_mul(&s.affine(0.5, 0.0)?.exp()?)?.broadcast_add(m),
        }
    }

    /// Per band: the mean over latents of the prior variance (1 for the fixed prior), for reports.
    pub fn mean_variance(&self) -> Result<Vec<f64>> {
        match &self.learned {
            None => Ok(vec![1.0; self.k]),
            Some((_, s)) => s.exp()?.to_dtype(DType::F64)?.mean((1, 2))?.to_vec1(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mosyn_elbo::ParamStore;

    /// A learned prior with nonzero parameters agrees with the formulas in f64; the fixed one with N(0, I).
    #[test]
    fn learned_and_fixed_priors_match_closed_forms() -> Result<()> {
        let dev = Device::Cpu;
        let store = ParamStore::new(1);
        let p = BandPrior::learned(2, 3, store.var_builder(DType::F64, &dev).pp("prior"))?;
        let (m, s) = p.learned.clone().expect("learned");
        store
            .get("prior.mean")
            .expect("mean")
            .set(&Tensor::new(&[[[0.5f64, -1.0, 0.0]], [[2.0, 0.0, 1.0]]], &dev)?)?;
        store
            .get("prior.logvar")
            .expect("lv")
            .set(&Tensor::new(&[[[0.2f64, -0.3, 0.0]], [[1.0, 0.0, -2.0]]], &dev)?)?;
        let (m, s) = (m.flatten_all()?.to_vec1::<f64>()?, s.flatten_all()?.to_vec1::<f64>()?);
        let z = Tensor::new(&[[[0.1f64, 0.2, 0.3]], [[-1.0, 0.5, 2.0]]], &dev)?;
        let lp = p.log_density(&z)?.flatten_all()?.to_vec1::<f64>()?;
        let zv = z.flatten_all()?.to_vec1::<f64>()?;
        for i in 0..6 {
            let want = -0.5 * (LN_2PI + s[i] + (zv[i] - m[i]).powi(2) / s[i].exp());
            assert!((lp[i] - want).abs() < 1e-14);
        }
        // KL(q || p) = 0 at q = p, > 0 elsewhere.
        let mq = Tensor::new(&[[[0.5f64, -1.0, 0.0]], [[2.0, 0.0, 1.0]]], &dev)?;
        let lq = Tensor::new(&[[[0.2f64, -0.3, 0.0]], [[1.0, 0.0, -2.0]]], &dev)?;
        assert!(p.kl(&mq, &lq)?.abs()?.max_all()?.to_scalar::<f64>()? < 1e-14);
        assert!(p.kl(&z, &lq)?.min_all()?.to_scalar::<f64>()? >= 0.0);
        let fixed = BandPrior::standard(2, 3);
        let want = (z.sqr()? + LN_2PI)?.affine(-0.5, 0.0)?;
        assert!((fixed.log_density(&z)? - want)?.abs()?.max_all()?.to_scalar::<f64>()? == 0.0);
        // Draws have the prior's moments.
        let mut rng = SeededRng::new(5);
        let d = p.sample(20_000, &mut rng, DType::F64, &dev)?; // (2, n, 3)
        let mean = d.mean(1)?.flatten_all()?.to_vec1::<f64>()?;
        let var = d.broadcast_sub(&d.mean_keepdim(1)?)?.sqr()?.mean(1)?.flatten_all()?.to_vec1::<f64>()?;
        for i in 0..6 {
            assert!((mean[i] - m[i]).abs() < 0.05 * s[i].exp().sqrt().max(1.0), "mean {i}");
            assert!((var[i] / s[i].exp() - 1.0).abs() < 0.05, "var {i}");
        }
        assert_eq!(p.mean_variance()?.len(), 2);
        Ok(())
    }
}
