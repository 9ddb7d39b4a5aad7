//! A fitted correlation of the base band's per-frame noise across its channels, for a diagonal Gaussian head.
//!
//! A recurrent model's decoder gives each channel of a frame its own variance, so a draw's noise is independent
//! across the channels; what teacher forcing leaves of the data is not (a body's joints move together: the
//! quick experiment's banded VRNN leaves residuals whose five largest principal directions hold a quarter of
//! their variance, against 5/76 for independent ones). [`NoiseCorrelation`] is the correlation `R = L L^T` of
//! the standardised residuals `e = (x - mean) / sd` of the base band, fitted to the training windows after
//! training and not trained: the base band's frame is then `N(mean, S R S)` with `S` the head's standard
//! deviations, which its likelihood scores ([`NoiseCorrelation::log_density_change`],
//! [`NoiseCorrelation::combined_log_density`]) and its draws follow ([`NoiseCorrelation::correlate`]).

use candle_core::{DType, Result, Tensor};
use rayon::prelude::*;

/// Added to the fitted correlation's diagonal (then rescaled to a unit diagonal), so that channels that move
/// together exactly (a joint's angles locked together in the data) leave it positive definite.
const RIDGE: f64 = 1e-4;

/// The shrinkages towards the identity [`NoiseCorrelation::fit`] chooses from (1: independent noise).
pub const SHRINKAGE: [f64; 7] = [0.0, 0.01, 0.03, 0.1, 0.3, 0.6, 1.0];

/// A correlation matrix `R = L L^T` (`D x D`, unit diagonal) by its lower Cholesky factor `L`.
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseCorrelation {
    d: usize,
    /// `L`, row-major.
    l: Vec<f64>,
    /// `L^{-1}`, row-major.
    l_inv: Vec<f64>,
    /// `log det R = 2 sum_i log L_ii`.
    log_det: f64,
}

impl NoiseCorrelation {
    /// The correlation whose Cholesky factor is `l` (`(D, D)`, lower triangular, as [`Self::fit`] gives and a
    /// model stores); `None` for the identity and for zeros (a model whose correlation was never fitted).
    pub fn from_factor(l: &Tensor) -> Result<Option<NoiseCorrelation>> {
        let rows: Vec<Vec<f64>> = l.to_dtype(DType::F64)?.to_vec2()?;
        let d = rows.len();
        let flat: Vec<f64> = rows.into_iter().flatten().collect();
        let upper = (0..d * d).any(|k| k % d > k / d && flat[k] != 0.0);
        if flat.len() != d * d || upper || flat.iter().any(|v| !v.is_finite()) {
            candle_core::bail!("a noise correlation's factor must be a finite {d} x {d} lower triangle");
        }
        let identity = (0..d * d).all(|k| flat[k] == if k / d == k % d { 1.0 } else { 0.0 });
        if identity || flat.iter().all(|&v| v == 0.0) {
            return Ok(None);
        }
        if (0..d).any(|i| flat[i * d + i] <= 0.0) {
            candle_core::bail!("a noise correlation's factor must have a positive diagonal");
        }
        Ok(Some(NoiseCorrelation::from_lower(flat, d)))
    }

    /// The Cholesky factor (`(D, D)`, `e`'s dtype and device) of the correlation of the rows of `e` (`(M, D)`,
    /// standardised residuals, about 0 by construction: their second moments are used as they are), shrunk
    /// towards the identity, `(1 - a) R + a I`, by the `a` of [`SHRINKAGE`] under which the rows of `held_out`
    /// (other data's standardised residuals) are likeliest; without them, not shrunk. Returns the factor and
    /// `a`. The held-out rows guard against a correlation sharper than other data bear, as far as they are like
    /// that data (docs/training.md, "Correlated noise").
    pub fn fit(e: &Tensor, held_out: Option<&Tensor>) -> Result<(Tensor, f64)> {
        let r = Self::correlation(e)?;
        let d = e.dim(1)?;
        let mut best = (f64::NEG_INFINITY, 0.0, Vec::new());
        for &a in if held_out.is_some() { &SHRINKAGE[..] } else { &SHRINKAGE[..1] } {
            let shrunk: Vec<f64> = r
                .iter()
                .enumerate()
                .map(|(k, v)| (1.0 - a) * v + if k / d == k % d { a } else { 0.0 })
                .collect();
            let Some(l) = cholesky(&shrunk, d) else { continue };
            let score = match held_out {
                Some(h) => {
                    let c = NoiseCorrelation::from_lower(l.clone(), d);
                    c.log_density_change(&h.to_dtype(DType::F64)?)?.mean_all()?.to_scalar::<f64>()?
                }
                None => 0.0,
            };
            if score > best.0 {
                best = (score, a, l);
            }
        }
        if best.2.is_empty() {
            candle_core::bail!("the residuals' correlation is not positive definite");
        }
        Ok((Tensor::from_vec(best.2, (d, d), e.device())?.to_dtype(e.dtype())?, best.1))
    }

    fn from_lower(l: Vec<f64>, d: usize) -> NoiseCorrelation {
        let l_inv = lower_inverse(&l, d);
        let log_det = 2.0 * (0..d).map(|i| l[i * d + i].ln()).sum::<f64>();
        NoiseCorrelation { d, l, l_inv, log_det }
    }

    /// The correlation matrix (row-major, with [`RIDGE`]) of the rows of `e`.
    fn correlation(e: &Tensor) -> Result<Vec<f64>> {
        let (m, d) = e.dims2()?;
        let e64 = e.to_dtype(DType::F64)?;
        let c: Vec<Vec<f64>> = (e64.t()?.matmul(&e64)? / m.max(1) as f64)?.to_vec2()?;
        let sd: Vec<f64> = (0..d).map(|i| (c[i][i] + RIDGE).sqrt()).collect();
        Ok((0..d * d)
            .map(|k| {
                let (i, j) = (k / d, k % d);
                (c[i][j] + if i == j { RIDGE } else { 0.0 }) / (sd[i] * sd[j])
            })
            .collect())
    }

    /// Independent standard normal noise `eps` (`(..., D)`) made correlated: `L eps` per row.
    pub fn correlate(&self, eps: &Tensor) -> Result<Tensor> {
        let lt =
            Tensor::from_vec(self.l.clone(), (self.d, self.d), eps.device())?.to_dtype(eps.dtype())?.t()?;
        eps.broadcast_matmul(&lt)
    }

    /// Per row of standardised residuals `e` (`(..., D)`), what the correlation adds to the log-density of the
    /// diagonal Gaussian: `log N(e; 0, R) - log N(e; 0, I) = (|e|^2 - |L^{-1} e|^2 - log det R) / 2`; `(...)`.
    pub fn log_density_change(&self, e: &Tensor) -> Result<Tensor> {
        let rank = e.rank();
        let inv_t =
            Tensor::from_vec(self.l_inv.clone(), (self.d, self.d), e.device())?.to_dtype(e.dtype())?.t()?;
        let w = e.broadcast_matmul(&inv_t)?;
        ((e.sqr()?.sum(rank - 1)? - w.sqr()?.sum(rank - 1)?)? - self.log_det)?.affine(0.5, 0.0)
    }

    /// Per row, `log N(x; mean, S R S + diag(rest))` (`S = diag(sqrt(base))`): the Gaussian of a frame whose base
    /// band has variances `base` and this correlation and whose other bands add independent variances `rest`
    /// (Eq. 4 with a correlated base band). Every argument is `(M, D)`; the result `(M)`, f64 arithmetic, no
    /// gradient.
    pub fn combined_log_density(
        &self,
        x: &Tensor,
        mean: &Tensor,
        base: &Tensor,
        rest: &Tensor,
    ) -> Result<Tensor> {
        let rows = |t: &Tensor| -> Result<Vec<f64>> { t.to_dtype(DType::F64)?.flatten_all()?.to_vec1() };
        let (m, d) = x.dims2()?;
        let (x64, mu, vb, vr) = (rows(x)?, rows(mean)?, rows(base)?, rows(rest)?);
        let r: Vec<f64> = (0..d * d).map(|k| dot_row(&self.l, k / d, k % d, d)).collect();
        let out: Vec<f64> = (0..m)
            .into_par_iter()
            .map(|row| {
                let at = row * d;
                let s: Vec<f64> = vb[at..at + d].iter().map(|v| v.sqrt()).collect();
                let cov: Vec<f64> = (0..d * d)
                    .map(|k| {
                        let (i, j) = (k / d, k % d);
                        s[i] * r[k] * s[j] + if i == j { vr[at + i] } else { 0.0 }
                    })
                    .collect();
                let Some(c) = cholesky(&cov, d) else { return f64::NEG_INFINITY };
                let mut y: Vec<f64> = (0..d).map(|i| x64[at + i] - mu[at + i]).collect();
                for i in 0..d {
                    let partial: f64 = (0..i).map(|j| c[i * d + j] * y[j]).sum();
                    y[i] = (y[i] - partial) / c[i * d + i];
                }
                let log_det: f64 = 2.0 * (0..d).map(|i| c[i * d + i].ln()).sum::<f64>();
                -0.5 * (y.iter().map(|v| v * v).sum::<f64>()
                    + log_det
                    + d as f64 * (2.0 * std::f64::consts::PI).ln())
            })
            .collect();
        Tensor::from_vec(out, m, x.device())?.to_dtype(x.dtype())
    }
}

/// `(L L^T)_{ij}` of a row-major lower triangle.
fn dot_row(l: &[f64], i: usize, j: usize, d: usize) -> f64 {
    (0..=i.min(j)).map(|k| l[i * d + k] * l[j * d + k]).sum()
}

/// The lower Cholesky factor of a row-major symmetric matrix, or `None` where it is not positive definite.
fn cholesky(a: &[f64], d: usize) -> Option<Vec<f64>> {
    let mut l = vec![0.0; d * d];
    for i in 0..d {
        for j in 0..=i {
            let s: f64 = a[i * d + j] - (0..j).map(|k| l[i * d + k] * l[j * d + k]).sum::<f64>();
            if i == j {
                if s <= 0.0 || !s.is_finite() {
                    return None;
                }
                l[i * d + i] = s.sqrt();
            } else {
                l[i * d + j] = s / l[j * d + j];
            }
        }
    }
    Some(l)
}

/// The inverse of a row-major lower triangle with a positive diagonal (lower triangular too).
fn lower_inverse(l: &[f64], d: usize) -> Vec<f64> {
    let mut inv = vec![0.0; d * d];
    for col in 0..d {
        for i in col..d {
            let rhs = if i == col { 1.0 } else { 0.0 };
            let partial: f64 = (col..i).map(|k| l[i * d + k] * inv[k * d + col]).sum();
            inv[i * d + col] = (rhs - partial) / l[i * d + i];
        }
    }
    inv
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    /// A 3-channel correlation fitted to correlated rows comes back, its log-density change matches the full
    /// Gaussian's, and the combined density with no other bands is that Gaussian.
    #[test]
    fn a_fitted_correlation_scores_and_draws_as_a_full_gaussian() {
        let dev = Device::Cpu;
        let truth = [1.0, 0.0, 0.0, 0.6, 0.8, 0.0, -0.3, 0.2, 0.932_737_905_308_881_5];
        let lt = Tensor::from_vec(truth.to_vec(), (3, 3), &dev).unwrap();
        let eps = Tensor::randn(0.0f64, 1.0, (200_000, 3), &dev).unwrap();
        let e = eps.matmul(&lt.t().unwrap()).unwrap();
        let (l, a) = NoiseCorrelation::fit(&e, None).unwrap();
        assert_eq!(a, 0.0);
        let got: Vec<f64> = l.flatten_all().unwrap().to_vec1().unwrap();
        for (g, w) in got.iter().zip(truth) {
            assert!((g - w).abs() < 0.01, "{got:?} against {truth:?}");
        }
        let c = NoiseCorrelation::from_factor(&lt).unwrap().expect("not the identity");
        assert!(NoiseCorrelation::from_factor(&Tensor::eye(3, DType::F64, &dev).unwrap()).unwrap().is_none());
        // A factor that is not a lower triangle, or not finite, is refused in one line.
        let upper = Tensor::new(&[[1.0f64, 0.5], [0.0, 1.0]], &dev).unwrap();
        assert!(NoiseCorrelation::from_factor(&upper).unwrap_err().to_string().contains("lower triangle"));
        let nan = Tensor::new(&[[1.0f64, 0.0], [f64::NAN, 1.0]], &dev).unwrap();
        assert!(NoiseCorrelation::from_factor(&nan).is_err());
        // Correlated draws have the correlation.
        let drawn = c.correlate(&eps).unwrap();
        let (refit, a) = NoiseCorrelation::fit(&drawn, Some(&e)).unwrap();
        let refit: Vec<f64> = refit.flatten_all().unwrap().to_vec1().unwrap();
        assert!(refit.iter().zip(truth).all(|(g, w)| (g - w).abs() < 0.01), "{refit:?}");
        // Held-out rows from the same correlation keep it; independent ones shrink it to the identity.
        assert!(a <= 0.01, "shrunk by {a} towards rows of the same correlation");
        let (_, a) = NoiseCorrelation::fit(&drawn, Some(&eps)).unwrap();
        assert_eq!(a, 1.0, "independent held-out rows");
        // The change of log-density against the full Gaussian's, for a few rows; and the combined form.
        let r: Vec<f64> = (0..9).map(|k| dot_row(&truth, k / 3, k % 3, 3)).collect();
        let x = Tensor::new(&[[0.3, -1.2, 0.5], [2.0, 1.0, -0.7]], &dev).unwrap();
        let change: Vec<f64> = c.log_density_change(&x).unwrap().to_vec1().unwrap();
        let ones = Tensor::ones((2, 3), DType::F64, &dev).unwrap();
        let zeros = Tensor::zeros((2, 3), DType::F64, &dev).unwrap();
        let full: Vec<f64> = c.combined_log_density(&x, &zeros, &ones, &zeros).unwrap().to_vec1().unwrap();
        let rows: Vec<Vec<f64>> = x.to_vec2().unwrap();
        for (i, v) in rows.iter().enumerate() {
            // The full Gaussian's log-density directly, from the Cholesky factor of R.
            let l = cholesky(&r, 3).unwrap();
            let mut y = v.clone();
            for a in 0..3 {
                let p: f64 = (0..a).map(|b| l[a * 3 + b] * y[b]).sum();
                y[a] = (y[a] - p) / l[a * 3 + a];
            }
            let log_det = 2.0 * (0..3).map(|a| l[a * 3 + a].ln()).sum::<f64>();
            let quad: f64 = y.iter().map(|q| q * q).sum();
            let ln2pi = (2.0 * std::f64::consts::PI).ln();
            let want_full = -0.5 * (quad + log_det + 3.0 * ln2pi);
            let diag = -0.5 * (v.iter().map(|q| q * q).sum::<f64>() + 3.0 * ln2pi);
            assert!((full[i] - want_full).abs() < 1e-12, "{} against {want_full}", full[i]);
            assert!(
                (change[i] - (want_full - diag)).abs() < 1e-12,
                "{} against {}",
                change[i],
                want_full - diag
            );
        }
    }
}
