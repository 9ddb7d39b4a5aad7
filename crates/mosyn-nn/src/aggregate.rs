//! A full-covariance Gaussian per band fitted to an encoder's aggregate posterior (ex-post density
//! estimation): latents drawn from it land where the encoder puts real windows, which N(0, I) need not.

use candle_core::{DType, Device, Result, Tensor};

use mosyn_elbo::SeededRng;

/// Per band, the moments of the mixture `(1/B) sum_b N(mu_b, diag exp(logvar_b))` over `B` encoded windows:
/// mean `E[mu]`, covariance `Cov(mu) + E[diag exp(logvar)]`, kept as its Cholesky factor.
#[derive(Debug, Clone)]
pub struct AggregateGaussian {
    k: usize,
    latent: usize,
    /// `(K, L)` means.
    mean: Vec<Vec<f64>>,
    /// `(K, L, L)` lower-triangular factors, row-major.
    chol: Vec<Vec<f64>>,
}

impl AggregateGaussian {
    /// Fits every band's moments to posteriors `mu` and `logvar`, each `(K, B, L)` with `B >= 1`.
    pub fn fit(mu: &Tensor, logvar: &Tensor) -> Result<AggregateGaussian> {
        let (k, b, l) = mu.dims3()?;
        if b == 0 {
            candle_core::bail!("an aggregate posterior needs at least one window");
        }
        let mu = mu.to_dtype(DType::F64)?.to_vec3::<f64>()?;
        let var = logvar.to_dtype(DType::F64)?.exp()?.to_vec3::<f64>()?;
        let (mut mean, mut chol) = (Vec::with_capacity(k), Vec::with_capacity(k));
        for j in 0..k {
            let m: Vec<f64> = (0..l).map(|i| mu[j].iter().map(|w| w[i]).sum::<f64>() / b as f64).collect();
            let mut cov = vec![0.0; l * l];
            for (w, v) in mu[j].iter().zip(&var[j]) {
                for r in 0..l {
                    let dr = w[r] - m[r];
                    cov[r * l + r] += v[r];
                    for c in 0..=r {
                        cov[r * l + c] += dr * (w[c] - m[c]);
                    }
                }
            }
            for r in 0..l {
                for c in 0..=r {
                    cov[r * l + c] /= b as f64;
                    cov[c * l + r] = cov[r * l + c];
                }
            }
            chol.push(cholesky(&cov, l)?);
            mean.push(m);
        }
        Ok(AggregateGaussian { k, latent: l, mean, chol })
    }

    /// `n` draws per band: `(K, n, L)`.
    pub fn sample(&self, n: usize, rng: &mut SeededRng, dtype: DType, device: &Device) -> Result<Tensor> {
        let (k, l) = (self.k, self.latent);
        let eps = rng.normal_tensor((k, n, l), DType::F64, device)?.to_vec3::<f64>()?;
        let mut out = Vec::with_capacity(k * n * l);
        for ((band, m), c) in eps.iter().zip(&self.mean).zip(&self.chol) {
            for e in band {
                for r in 0..l {
                    let lr = &c[r * l..r * l + r + 1];
                    out.push(m[r] + lr.iter().zip(e).map(|(a, x)| a * x).sum::<f64>());
                }
            }
        }
        Tensor::from_vec(out, (k, n, l), device)?.to_dtype(dtype)
    }

    /// Per band, the mean over latents of the fitted variance (the prior's is 1), for reports.
    pub fn mean_variance(&self) -> Vec<f64> {
        let l = self.latent;
        self.chol
            .iter()
            .map(|c| {
                (0..l).map(|r| c[r * l..(r + 1) * l].iter().map(|x| x * x).sum::<f64>()).sum::<f64>()
                    / l as f64
            })
            .collect()
    }
}

/// The lower Cholesky factor of a symmetric `n x n` matrix (row-major); a matrix that is not positive
/// definite is an error.
fn cholesky(a: &[f64], n: usize) -> Result<Vec<f64>> {
    let mut l = vec![0.0; n * n];
    for r in 0..n {
        for c in 0..=r {
            let s: f64 = (0..c).map(|i| l[r * n + i] * l[c * n + i]).sum();
            if r == c {
                let d = a[r * n + r] - s;
                if d.is_nan() || d <= 0.0 {
                    candle_core::bail!("the aggregate posterior's covariance is not positive definite");
                }
                l[r * n + r] = d.sqrt();
            } else {
                l[r * n + c] = (a[r * n + c] - s) / l[c * n + c];
            }
        }
    }
    Ok(l)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Draws from a fit to correlated, offset posteriors have the mixture's mean and covariance.
    #[test]
    fn draws_have_the_aggregate_posteriors_moments() -> Result<()> {
        let dev = Device::Cpu;
        let mut rng = SeededRng::new(3);
        // Band 0: mu on a line (perfectly correlated) plus posterior variance 0.25; band 1: collapsed, N(0, 1).
        let b = 4000;
        let t = rng.normal_tensor((1, b, 1), DType::F64, &dev)?;
        let band0 = Tensor::cat(&[(t.affine(2.0, 1.0))?, (t.affine(-1.0, 0.5))?], 2)?;
        let band1 = Tensor::zeros((1, b, 2), DType::F64, &dev)?;
        let mu = Tensor::cat(&[band0, band1], 0)?;
        let logvar = Tensor::cat(
            &[Tensor::full(0.25f64.ln(), (1, b, 2), &dev)?, Tensor::zeros((1, b, 2), DType::F64, &dev)?],
            0,
        )?;
        let g = AggregateGaussian::fit(&mu, &logvar)?;
        let d = g.sample(20_000, &mut rng, DType::F64, &dev)?.to_vec3::<f64>()?;
        let moments = |band: &[Vec<f64>]| {
            let n = band.len() as f64;
            let m0 = band.iter().map(|z| z[0]).sum::<f64>() / n;
            let m1 = band.iter().map(|z| z[1]).sum::<f64>() / n;
            let c = |i: usize, j: usize, mi: f64, mj: f64| {
                band.iter().map(|z| (z[i] - mi) * (z[j] - mj)).sum::<f64>() / n
            };
            (m0, m1, c(0, 0, m0, m0), c(1, 1, m1, m1), c(0, 1, m0, m1))
        };
        let (m0, m1, v0, v1, c01) = moments(&d[0]);
        // mean (1, 0.5); Cov(mu) = [[4, -2], [-2, 1]] plus 0.25 I.
        assert!((m0 - 1.0).abs() < 0.08 && (m1 - 0.5).abs() < 0.05, "{m0} {m1}");
        assert!((v0 / 4.25 - 1.0).abs() < 0.05 && (v1 / 1.25 - 1.0).abs() < 0.05, "{v0} {v1}");
        assert!((c01 / -2.0 - 1.0).abs() < 0.06, "{c01}");
        let (m0, m1, v0, v1, c01) = moments(&d[1]);
        assert!(m0.abs() < 0.03 && m1.abs() < 0.03 && c01.abs() < 0.03);
        assert!((v0 - 1.0).abs() < 0.05 && (v1 - 1.0).abs() < 0.05);
        let mv = g.mean_variance();
        assert!((mv[0] - 2.75).abs() < 0.15 && (mv[1] - 1.0).abs() < 1e-12, "{mv:?}");
        Ok(())
    }

    /// A covariance that is not positive definite is refused, not factored into NaNs.
    #[test]
    fn a_singular_covariance_is_refused() {
        assert!(cholesky(&[1.0, 1.0, 1.0, 1.0], 2).is_err());
        assert!(cholesky(&[4.0, 2.0, 2.0, 2.0], 2).is_ok());
    }
}
