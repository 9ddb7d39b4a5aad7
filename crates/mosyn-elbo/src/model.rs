//! The `BandElbo` trait that every generative variant implements, the context it runs in, and what generation
//! returns.

use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;
use mosyn_bands::BandSpec;

use crate::batch::BandBatch;
use crate::params::ParamStore;
use crate::rng::SeededRng;
use crate::terms::ElboTerms;

/// What a model call needs besides its inputs.
#[derive(Debug, Clone)]
pub struct ElboCtx {
    /// The sampling stream (reparameterisation noise, prior samples).
    pub rng: SeededRng,
    /// Weight of the KL term (KL warm-up); ELBO values are always reported with the full KL.
    pub kl_weight: f64,
    /// Latent samples per window in `elbo` / `sequence_elbo` (Monte-Carlo average).
    pub samples: usize,
    /// Training (true) or evaluation.
    pub train: bool,
    /// Generation only: the largest carry coefficient of a residual recurrent model's base band while it
    /// feeds back its own draws (`None`: as learned). Trained on short windows, that carry settles at 1 and
    /// integrates every small bias of the predicted change, so long samples drift out of the data's range;
    /// below 1 the base band's deviation from the training mean decays (0.985: it halves in 46 frames).
    pub carry_limit: Option<f64>,
    /// Generation only: a banded recurrent model feeds back (and gives as its draws) each texture band's mean
    /// instead of a draw from its Gaussian; the base band is drawn. Drawn independently frame by frame, a
    /// texture's white noise spreads over every frequency while the band holds only its own, and summed the
    /// bands no longer cancel as the data's do: the joints tremble (docs/training.md, "Texture means").
    pub texture_means: bool,
}

impl ElboCtx {
    /// Evaluation with one sample and the full KL.
    pub fn eval(seed: u64) -> Self {
        ElboCtx {
            rng: SeededRng::new(seed),
            kl_weight: 1.0,
            samples: 1,
            train: false,
            carry_limit: None,
            texture_means: false,
        }
    }
}

/// Per-band Gaussians over frames: `mean` and `var` are `(N, K, F, D)`.
#[derive(Debug, Clone)]
pub struct BandGaussians {
    /// Means.
    pub mean: Tensor,
    /// Variances (floored).
    pub var: Tensor,
    /// The draws an autoregressive model fed back while it generated these frames (`(N, K, F, D)`): its
    /// ancestral sample, of which `mean` is each frame's expectation given the draws before it. `None` for a
    /// model whose frames are independent given the latent (the latent ODE).
    pub draws: Option<Tensor>,
}

impl BandGaussians {
    /// These frames without the first `frames` (the burn-in of a draw from nothing): means, variances and draws
    /// from frame `frames` on.
    pub fn after(&self, frames: usize) -> Result<BandGaussians> {
        if frames == 0 {
            return Ok(self.clone());
        }
        let f = self.mean.dim(2)?;
        let keep = |t: &Tensor| t.narrow(2, frames.min(f), f - frames.min(f));
        Ok(BandGaussians {
            mean: keep(&self.mean)?,
            var: keep(&self.var)?,
            draws: self.draws.as_ref().map(keep).transpose()?,
        })
    }

    /// Eq. 4: the Gaussian of `x_t`: means add, variances add; `(N, F, D)` each.
    pub fn combined(&self) -> Result<(Tensor, Tensor)> {
        Ok((self.mean.sum(1)?, self.var.sum(1)?))
    }

    /// A draw of `x`, `(N, F, D)`: the model's own ancestral draws summed over bands where it has them, else a
    /// draw from the combined Gaussian of every frame.
    pub fn sample(&self, rng: &mut SeededRng) -> Result<Tensor> {
        if let Some(d) = &self.draws {
            return d.sum(1);
        }
        let (m, v) = self.combined()?;
        let eps = rng.normal_tensor(m.shape(), m.dtype(), m.device())?;
        m + (v.sqrt()? * eps)?
    }
}

/// Hyperparameters of a model: serialisable, with defaults, checked before use.
pub trait ModelConfig:
    Clone + std::fmt::Debug + Default + serde::Serialize + serde::de::DeserializeOwned
{
    /// Checks every value; the message names the field.
    fn validate(&self) -> std::result::Result<(), String>;
}

/// The shared part of a model configuration's `validate`: every size at least 1, every named value finite and
/// positive; the message names the model and the field.
pub fn check_config(
    model: &str,
    sizes: &[(&str, usize)],
    positive: &[(&str, f64)],
) -> std::result::Result<(), String> {
    if let Some((name, _)) = sizes.iter().find(|(_, v)| *v == 0) {
        return Err(format!("{model}: {name} must be at least 1"));
    }
    if let Some((name, v)) = positive.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
        return Err(format!("{model}: {name} must be positive, got {v}"));
    }
    Ok(())
}

/// Checks that each named hyperparameter is finite and not negative: `Err("model: name must be 0 or more, got v")`.
pub fn check_non_negative(model: &str, values: &[(&str, f64)]) -> std::result::Result<(), String> {
    match values.iter().find(|(_, v)| !(v.is_finite() && *v >= 0.0)) {
        Some((name, v)) => Err(format!("{model}: {name} must be 0 or more, got {v}")),
        None => Ok(()),
    }
}

/// The most training windows [`BandElbo::fit_to_windows`] is given (evenly spread over the training set).
pub const FIT_WINDOWS: usize = 2048;

/// The most training windows [`BandElbo::fit_after_training`] is given: a trained model's pass over them is
/// held in memory at once.
pub const FIT_AFTER_WINDOWS: usize = 512;

/// A latent-variable model of banded motion (the paper's objective, per band).
pub trait BandElbo: Sized {
    /// Its hyperparameters.
    type Config: ModelConfig;

    /// A short name (`latent-ode`, `vrnn`, `storn`).
    const NAME: &'static str;

    /// Builds the model for `spec.bands` bands of `dims`-dimensional frames; parameters come from `vb`.
    fn new(cfg: &Self::Config, spec: &BandSpec, dims: usize, vb: VarBuilder<'_>) -> Result<Self>;

    /// The band ELBO of the paper: per band, `E_q log p(x^j | z^j) - KL(q(z^j | x^j) || p(z^j))`.
    fn elbo(&self, batch: &BandBatch, ctx: &mut ElboCtx) -> Result<ElboTerms>;

    /// The ELBO of the original `x` under Eq. 4 (`x_t ~ N(sum_j mu_j, sum_j sigma_j^2)`): one reconstruction term
    /// and the per-band KLs. Comparable across band counts and across models.
    fn sequence_elbo(&self, batch: &BandBatch, ctx: &mut ElboCtx) -> Result<ElboTerms>;

    /// `log p(x, z_s) - log q(z_s | x)` under Eq. 4 for `samples` draws per window: `(samples, B)`, for the
    /// importance-weighted bound.
    fn log_weights(&self, batch: &BandBatch, samples: usize, ctx: &mut ElboCtx) -> Result<Tensor>;

    /// `n` unconditional samples of `frames` frames at `fps` (ancestral sampling from the prior).
    fn generate(&self, n: usize, frames: usize, fps: f64, ctx: &mut ElboCtx) -> Result<BandGaussians>;

    /// `n` unconditional samples whose latents are drawn from a Gaussian fitted to the aggregate posterior of
    /// `windows` (the encodings of real windows) instead of the prior: ex-post density estimation (Ghosh et
    /// al. 2020). `None` where the model has no latent drawn once per sequence (the VRNN's and STORN's latents
    /// are drawn frame by frame from their own conditional priors). The default returns `None`.
    fn generate_aggregate(
        &self,
        _n: usize,
        _frames: usize,
        _windows: &BandBatch,
        _ctx: &mut ElboCtx,
    ) -> Result<Option<BandGaussians>> {
        Ok(None)
    }

    /// `samples` continuations of `horizon` frames after each context window (bands of the context only):
    /// `N = B samples` rows, window-major.
    fn predict(
        &self,
        context: &BandBatch,
        horizon: usize,
        samples: usize,
        ctx: &mut ElboCtx,
    ) -> Result<BandGaussians>;

    /// Data-dependent initialisation before training, from the first training batch (e.g. output variances at the
    /// data's scale); parameters are reached by name through `store`. The default does nothing.
    fn init_from_data(&self, _batch: &BandBatch, _store: &ParamStore) -> Result<()> {
        Ok(())
    }

    /// Parts of the model fitted to the data once before training and not trained (a linear autoregression),
    /// from `windows`: at most [`FIT_WINDOWS`] training windows spread evenly over the training set. Runs before
    /// [`BandElbo::init_from_data`]; what it sets is kept in the checkpoint. The default does nothing.
    fn fit_to_windows(&self, _windows: &BandBatch, _store: &ParamStore) -> Result<()> {
        Ok(())
    }

    /// Parts of the model fitted to the data once after training, with the trained weights (the correlation of
    /// what they leave of the data, the draws' variance cap), from `windows`: at most [`FIT_AFTER_WINDOWS`]
    /// training windows spread evenly over the training set, and as many validation windows, `held_out` (`None`
    /// without a validation split), for what a fit must choose on data it was not fitted to. Runs on the best
    /// validation weights, which are then the model (the trainer saves them again after it); named in
    /// [`BandElbo::fitted`]. Returns the shrinkage a fit chose, `None` where none chose one. The default does
    /// nothing.
    fn fit_after_training(
        &self,
        _windows: &BandBatch,
        _held_out: Option<&BandBatch>,
        _store: &ParamStore,
    ) -> Result<Option<f64>> {
        Ok(None)
    }

    /// The names of the tensors in the store that are fitted ([`BandElbo::fit_to_windows`]) or fixed, not
    /// trained: no gradient reaches them. A model that names none is given no windows to fit. The default: none.
    fn fitted(&self) -> Vec<&'static str> {
        Vec::new()
    }

    /// The posterior means of every latent for `batch`, per band: `(K, M, L)`, where `M` counts the latent vectors
    /// (one per window, or one per window and frame); for counting active units. `None`: not reported.
    fn posterior_means(&self, _batch: &BandBatch) -> Result<Option<Tensor>> {
        Ok(None)
    }

    /// Work of the last call that is worth logging (ODE function evaluations); 0 when not applicable.
    fn last_nfe(&self) -> usize {
        0
    }
}

/// Per band, the latent units whose posterior mean varies across the data (variance over `means`'s rows above
/// `threshold`, Burda et al.'s 0.01): a collapsed band has none. `means` is `(K, M, L)`.
pub fn active_units(means: &Tensor, threshold: f64) -> Result<Vec<usize>> {
    let m = means.to_dtype(candle_core::DType::F64)?;
    let var = m.broadcast_sub(&m.mean_keepdim(1)?)?.sqr()?.mean(1)?.to_vec2::<f64>()?; // (K, L)
    Ok(var.iter().map(|band| band.iter().filter(|v| **v > threshold).count()).collect())
}

/// The importance-weighted bound `log (1/S) sum_s w_s` (Burda et al.), batch mean, in nats per window.
pub fn iwae_bound<M: BandElbo>(
    model: &M,
    batch: &BandBatch,
    samples: usize,
    ctx: &mut ElboCtx,
) -> Result<f64> {
    let lw = model.log_weights(batch, samples, ctx)?.to_dtype(candle_core::DType::F64)?;
    let bound = (lw.log_sum_exp(0)? - (samples as f64).ln())?;
    bound.mean_all()?.to_scalar::<f64>()
}
