//! `ElboTerms`: per-band reconstruction log-likelihood and KL (summed over time and dimensions, averaged over the
//! batch), their totals, and the same as plain numbers in nats per frame-dimension.

use crate::ElboError;
use candle_core::{Result, Tensor};

/// The terms of an ELBO; each tensor is a scalar.
#[derive(Debug, Clone)]
pub struct ElboTerms {
    /// Per band (or one entry for a sequence ELBO): `E_q log p(x | z)`, summed over frames and dims, batch mean.
    pub recon: Vec<Tensor>,
    /// Per band: the KL term, batch mean.
    pub kl: Vec<Tensor>,
    /// Frames per window.
    pub frames: usize,
    /// Dimensions per frame.
    pub dims: usize,
}

/// The terms as numbers.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ElboValues {
    /// Per-band reconstruction log-likelihood (nats per window).
    pub recon: Vec<f64>,
    /// Per-band KL (nats per window).
    pub kl: Vec<f64>,
    /// `sum(recon) - sum(kl)` (nats per window).
    pub elbo: f64,
    /// `elbo / (frames dims)`: nats per frame-dimension, comparable across window lengths.
    pub elbo_per_frame_dim: f64,
    /// `sum(recon) / (frames dims)`.
    pub recon_per_frame_dim: f64,
    /// `sum(kl) / (frames dims)`.
    pub kl_per_frame_dim: f64,
}

fn sum(ts: &[Tensor]) -> Result<Tensor> {
    let mut it = ts.iter();
    let first =
        it.next().ok_or_else(|| ElboError::Batch("no ELBO terms to add".into()).into_candle())?.clone();
    it.try_fold(first, |a, b| a + b)
}

impl ElboTerms {
    /// Total reconstruction term.
    pub fn recon_total(&self) -> Result<Tensor> {
        sum(&self.recon)
    }

    /// Total KL.
    pub fn kl_total(&self) -> Result<Tensor> {
        sum(&self.kl)
    }

    /// `recon - kl_weight kl` (nats per window).
    pub fn elbo(&self, kl_weight: f64) -> Result<Tensor> {
        self.recon_total()? - self.kl_total()?.affine(kl_weight, 0.0)?
    }

    /// The training loss: `-(recon - kl_weight kl) / (frames dims)`.
    pub fn loss(&self, kl_weight: f64) -> Result<Tensor> {
        self.elbo(kl_weight)?.affine(-1.0 / (self.frames * self.dims) as f64, 0.0)
    }

    /// Everything as f64 (with the full KL, whatever the training weight).
    pub fn values(&self) -> Result<ElboValues> {
        let scalar = |t: &Tensor| -> Result<f64> { t.to_dtype(candle_core::DType::F64)?.to_scalar::<f64>() };
        let recon: Vec<f64> = self.recon.iter().map(scalar).collect::<Result<_>>()?;
        let kl: Vec<f64> = self.kl.iter().map(scalar).collect::<Result<_>>()?;
        let (r, k): (f64, f64) = (recon.iter().sum(), kl.iter().sum());
        let n = (self.frames * self.dims) as f64;
        Ok(ElboValues {
            elbo: r - k,
            elbo_per_frame_dim: (r - k) / n,
            recon_per_frame_dim: r / n,
            kl_per_frame_dim: k / n,
            recon,
            kl,
        })
    }
}
