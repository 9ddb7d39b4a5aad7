//! The banded STORN: for every band `j` an inference GRU and a generative GRU, run for all bands at once on
//! `(K, ·)`-batched tensors.
//!
//! Conditioning, per band and frame `t`:
//! - inference: `s_t = GRU_q(x_t, s_{t-1})` reads the band forwards, `q(z_t | x_{<=t}) = N(μ(s_t), σ²(s_t))`;
//! - prior: `p(z_t) = N(0, I)`, the same at every frame;
//! - generative: `h_t = GRU_g([z_t, x_{t-1}], h_{t-1})` (`x_0 = 0`), `p(x_t | z_{<=t}, x_{<t}) = N(μ(h_t), σ²(h_t))`
//!   from an MLP (with `residual`, the default, the base band's `μ_t = x_{t-1} + μ(h_t)`: its head predicts the
//!   change, so the model starts out as good as repeating the last frame); every variance is a softplus plus a
//!   floor.
//!
//! Training needs no per-frame graph: both GRUs are whole-sequence ops with a hand-written backward
//! ([`band_gru_scan`]), and the maps around them are batched over all frames. Generation feeds each frame's
//! draw back as `x_{t-1}` (ancestral sampling); those draws come back with the means.

use candle_core::{DType, Device, Result, Tensor};
use candle_nn::VarBuilder;
use mosyn_bands::BandSpec;
use mosyn_elbo::gaussian::kl_std_normal;
use mosyn_elbo::{
    BandBatch, BandElbo, BandGaussians, ElboCtx, ElboTerms, ModelConfig, ParamStore, SeededRng,
};
use mosyn_nn::kernels::band_elbo_op;
use mosyn_nn::recurrent::{
    Ancestral, Carry, FrameGaussians, LevelForm, band_major, data_and_noisy_frames, elbo_terms,
    fit_carry_autoregression, fit_noise_correlation, fit_variance_cap, fitted_names, gaussian_head,
    init_decoder_variances, innovation_lags_for, log_weights, noise_correlation_factor, noisy_frames,
    previous_frames, variance_cap, variance_cap_tensor,
};
use mosyn_nn::{BandGruCell, BandLinear, BandMlp, NoiseCorrelation, band_gru_scan, band_gru_scan_gates};

use crate::config::StornConfig;
use crate::fused_elbo::{ElboKernel, Sizes};

/// The model.
#[derive(Debug)]
pub struct Storn {
    cfg: StornConfig,
    k: usize,
    dims: usize,
    /// `GRU_q`: `D -> H_q`.
    inference: BandGruCell,
    /// `s_t -> [μ, raw σ²]`: `H_q -> 2Z`.
    posterior: BandLinear,
    /// `GRU_g`: `Z + D -> H`.
    generative: BandGruCell,
    /// `h_t -> [μ_x, raw σ_x²]`: `H -> M -> 2D`.
    decoder: BandMlp,
    /// The residual decoder's carry of the previous frame (`None`: not residual).
    carry: Option<Carry>,
    /// With `noise_correlation`: the base band's noise correlation factor (zeros until fitted after training).
    noise: Option<Tensor>,
    /// With `variance_cap`: each band's and dimension's largest variance of the draws (zeros until fitted after
    /// training).
    cap: Option<Tensor>,
}

/// The posterior of a batch and its draw, band-major `(K, T, N, Z)`, and the noise that made the draw.
struct Posterior {
    mu: Tensor,
    var: Tensor,
    z: Tensor,
    eps: Tensor,
}

impl Storn {
    /// The configuration.
    pub fn config(&self) -> &StornConfig {
        &self.cfg
    }

    /// `q(z_t | x_{<=t})` for every frame of `xs` (`(K, T, N, D)`), and a draw.
    fn infer(&self, xs: &Tensor, rng: &mut SeededRng) -> Result<Posterior> {
        let s = band_gru_scan(&self.inference, xs, false)?;
        let post = BandMlp::from(self.posterior.clone());
        let (mu, var) = gaussian_head(&post.forward_fused(&s)?, self.cfg.var_floor)?;
        let eps = rng.normal_tensor(mu.shape(), mu.dtype(), mu.device())?;
        let z = (&mu + (var.sqrt()? * &eps)?)?;
        Ok(Posterior { mu, var, z, eps })
    }

    /// Every generative state for latents `z` and frames `xs` (teacher forcing on `x_{t-1}`): `(K, T, N, H)`.
    fn states(&self, z: &Tensor, xs: &Tensor) -> Result<Tensor> {
        // The input gates [z_t, x_{t-1}] W + b as z W_z + b plus x_{t-1} W_x: no concatenation of a tracked
        // tensor (whose backward copies strided columns), and no gradient for the data part's input.
        let (w, zl) = (&self.generative.input, self.cfg.latent);
        let from_z = BandMlp::from(BandLinear { weight: w.weight.narrow(1, 0, zl)?, bias: w.bias.clone() });
        let wx = w.weight.narrow(1, zl, self.dims)?;
        let from_x = BandMlp::from(BandLinear { bias: w.bias.zeros_like()?, weight: wx });
        let gi = (from_z.forward_fused(z)? + from_x.forward_fused(&previous_frames(xs)?)?)?;
        band_gru_scan_gates(&self.generative.hidden, &gi, false)
    }

    /// Whether this step feeds the generative path noisy previous frames ([`noisy_frames`]): in training, with
    /// `input_noise`.
    fn noisy(&self, ctx: &ElboCtx) -> bool {
        ctx.train && self.cfg.noise_scales(self.k).iter().any(|&s| s > 0.0)
    }

    /// With [`Self::noisy`], the frames the generative path is fed in place of `xs` (`(K, T, N, D)`); `None`
    /// otherwise (the data itself).
    fn fed_frames(&self, xs: &Tensor, ctx: &mut ElboCtx) -> Result<Option<Tensor>> {
        if !self.noisy(ctx) {
            return Ok(None);
        }
        noisy_frames(xs, &self.cfg.noise_scales(self.k), &mut ctx.rng).map(Some)
    }

    fn forward(&self, batch: &BandBatch, s: usize, ctx: &mut ElboCtx) -> Result<(FrameGaussians, Posterior)> {
        let xs = band_major(batch, s)?;
        let q = self.infer(&xs, &mut ctx.rng)?;
        let fed = self.fed_frames(&xs, ctx)?;
        let raw = self.decoder.forward_fused(&self.states(&q.z, fed.as_ref().unwrap_or(&xs))?)?;
        let g = FrameGaussians::residual(raw, self.cfg.var_floor, self.carry.as_ref(), &xs, fed.as_ref())?
            .correlated(self.correlation()?);
        Ok((g, q))
    }

    /// The base band's fitted noise correlation; `None` without one or before it is fitted.
    fn correlation(&self) -> Result<Option<NoiseCorrelation>> {
        self.noise.as_ref().map_or(Ok(None), NoiseCorrelation::from_factor)
    }

    fn terms(&self, batch: &BandBatch, ctx: &mut ElboCtx, sequence: bool) -> Result<ElboTerms> {
        let fusable = self.carry.as_ref().is_none_or(Carry::fusable) && self.correlation()?.is_none();
        if sequence || !fusable {
            self.graph_terms(batch, ctx, sequence)
        } else {
            self.fused_terms(batch, ctx)
        }
    }

    /// The band ELBO's terms as one op ([`ElboKernel`]): the same values and gradients as [`Self::graph_terms`],
    /// and the same noise drawn from `ctx`.
    fn fused_terms(&self, batch: &BandBatch, ctx: &mut ElboCtx) -> Result<ElboTerms> {
        let xs = band_major(batch, ctx.samples.max(1))?;
        let (k, t, n, d) = xs.dims4()?;
        let c = &self.cfg;
        let eps = ctx.rng.normal_tensor((k, t, n, c.latent), xs.dtype(), xs.device())?;
        let fed = self.noisy(ctx);
        let sizes = Sizes { k, t, n, d, z: c.latent, hq: c.inference_hidden, h: c.hidden };
        let maps = [
            &self.inference.input,
            &self.inference.hidden,
            &self.posterior,
            &self.generative.input,
            &self.generative.hidden,
        ];
        let mut parts = Vec::new();
        for l in maps.into_iter().chain(&self.decoder.layers) {
            parts.push(l.weight.flatten_all()?);
            parts.push(l.bias.flatten_all()?);
        }
        if let Some(carry) = &self.carry {
            parts.push(carry.packed()?.flatten_all()?);
        }
        let packed = Tensor::cat(&parts, 0)?;
        let mut widths = vec![self.decoder.layers[0].weight.dim(1)?];
        for l in &self.decoder.layers {
            widths.push(l.weight.dim(2)?);
        }
        let mut op = ElboKernel::new(sizes, widths, self.decoder.act, c.var_floor, self.carry.is_some(), fed);
        op.velocity = self.carry.as_ref().is_some_and(Carry::has_velocity);
        // Per band, the data and then (noisy) the frames fed to the generative path.
        let data = if fed { data_and_noisy_frames(&xs, &c.noise_scales(k), &mut ctx.rng)? } else { xs };
        let out = band_elbo_op(op, &packed, &data, &eps)?.affine(1.0 / n as f64, 0.0)?;
        Ok(ElboTerms {
            recon: (0..k).map(|j| out.get(j)).collect::<Result<_>>()?,
            kl: (0..k).map(|j| out.get(k + j)).collect::<Result<_>>()?,
            frames: batch.frames(),
            dims: d,
        })
    }

    /// The terms from the graph of candle ops (the GRU scans, then the maps, the draw and the KL).
    fn graph_terms(&self, batch: &BandBatch, ctx: &mut ElboCtx, sequence: bool) -> Result<ElboTerms> {
        let s = ctx.samples.max(1);
        let (g, q) = self.forward(batch, s, ctx)?;
        elbo_terms(batch, s, &g, &kl_std_normal(&q.mu, &q.var.log()?)?, sequence)
    }

    /// Ancestral sampling of `frames` frames from state `h` (`(K, N, H)`) after frame `x_prev` (`(K, N, D)`), the
    /// last of the `observed` frames (`(K, T, N, D)`) when it continues them.
    /// `ctx` gives the draws' stream, the carry limit and whether the texture bands feed back their means
    /// ([`ElboCtx::texture_means`]).
    fn run_prior(
        &self,
        mut h: Tensor,
        mut x_prev: Tensor,
        frames: usize,
        observed: Option<&Tensor>,
        ctx: &mut ElboCtx,
    ) -> Result<BandGaussians> {
        let (limit, texture_means, rng) = (ctx.carry_limit, ctx.texture_means, &mut ctx.rng);
        let mut record = Ancestral::new(frames, self.cfg.var_floor, self.carry.as_ref(), limit)?
            .texture_means(texture_means)
            .correlated(self.correlation()?)
            .capped(self.cap.as_ref().map_or(Ok(None), variance_cap)?)
            .observed(observed)?;
        let (k, n, _) = h.dims3()?;
        for _ in 0..frames {
            let z = rng.normal_tensor((k, n, self.cfg.latent), h.dtype(), h.device())?;
            h = self.generative.step(&Tensor::cat(&[&z, &x_prev], 2)?, &h)?.detach();
            let raw = self.decoder.forward(&h)?.detach();
            x_prev = record.push(raw, &x_prev, rng)?;
        }
        record.finish()
    }
}

impl BandElbo for Storn {
    type Config = StornConfig;
    const NAME: &'static str = "storn";

    fn new(cfg: &StornConfig, spec: &BandSpec, dims: usize, vb: VarBuilder<'_>) -> Result<Self> {
        cfg.validate()
            .map_err(|reason| mosyn_elbo::ElboError::Config { model: Self::NAME, reason }.into_candle())?;
        let k = spec.bands;
        let (level, form) = match cfg.level_bound > 0.0 {
            true => (cfg.level_bound, LevelForm::Share),
            false => (cfg.level, LevelForm::Ratio),
        };
        Ok(Storn {
            cfg: cfg.clone(),
            k,
            dims,
            inference: BandGruCell::new(k, dims, cfg.inference_hidden, vb.pp("inference"))?,
            posterior: BandLinear::new(k, cfg.inference_hidden, 2 * cfg.latent, vb.pp("posterior"))?,
            generative: BandGruCell::new(k, cfg.latent + dims, cfg.hidden, vb.pp("generative"))?,
            decoder: BandMlp::new(
                k,
                &[cfg.hidden, cfg.mlp_hidden, 2 * dims],
                cfg.activation,
                vb.pp("decoder"),
            )?,
            carry: cfg
                .residual
                .then(|| {
                    Carry::new(k, dims, cfg.carry, cfg.velocity, cfg.autoregression, vb.pp("decoder"))?
                        .with_innovations(innovation_lags_for(k, cfg.innovation_lags), vb.pp("decoder"))?
                        .with_level(level, form, vb.pp("decoder"))
                })
                .transpose()?,
            noise: cfg.noise_correlation.then(|| noise_correlation_factor(dims, vb.clone())).transpose()?,
            cap: cfg.variance_cap.then(|| variance_cap_tensor(k, dims, vb.clone())).transpose()?,
        })
    }

    fn elbo(&self, batch: &BandBatch, ctx: &mut ElboCtx) -> Result<ElboTerms> {
        self.terms(batch, ctx, false)
    }

    fn sequence_elbo(&self, batch: &BandBatch, ctx: &mut ElboCtx) -> Result<ElboTerms> {
        self.terms(batch, ctx, true)
    }

    fn log_weights(&self, batch: &BandBatch, samples: usize, ctx: &mut ElboCtx) -> Result<Tensor> {
        let (g, q) = self.forward(batch, samples, ctx)?;
        // log N(z; 0, I) - log q(z | x) = (eps^2 + ln var - z^2) / 2 (q's standardised residual is eps).
        let log_pq = ((q.eps.sqr()? + q.var.log()?)? - q.z.sqr()?)?.affine(0.5, 0.0)?;
        log_weights(batch, samples, &g, &log_pq)
    }

    fn generate(&self, n: usize, frames: usize, _fps: f64, ctx: &mut ElboCtx) -> Result<BandGaussians> {
        let w = &self.generative.hidden.weight;
        let (dtype, device): (DType, Device) = (w.dtype(), w.device().clone());
        let h = Tensor::zeros((self.k, n, self.cfg.hidden), dtype, &device)?;
        let x = Tensor::zeros((self.k, n, self.dims), dtype, &device)?;
        self.run_prior(h, x, frames, None, ctx)
    }

    /// An autoregressive carry is fitted to the training windows.
    fn fit_to_windows(&self, windows: &BandBatch, store: &ParamStore) -> Result<()> {
        fit_carry_autoregression(self.carry.as_ref(), windows, store, "decoder.autoregression")
    }

    /// With `variance_cap`, the draws' variance cap is fitted to the training windows ([`fit_variance_cap`]); with
    /// `noise_correlation`, the base band's noise correlation to what the trained model leaves of them
    /// ([`fit_noise_correlation`]).
    fn fit_after_training(
        &self,
        windows: &BandBatch,
        held_out: Option<&BandBatch>,
        store: &ParamStore,
    ) -> Result<Option<f64>> {
        let gaussians = |b: &BandBatch| Ok(self.forward(b, 1, &mut ElboCtx::eval(0))?.0);
        fit_variance_cap(gaussians, windows, self.carry.as_ref(), store)?;
        fit_noise_correlation(gaussians, (windows, held_out), self.carry.as_ref(), store)
    }

    fn fitted(&self) -> Vec<&'static str> {
        let autoregression = self.carry.as_ref().and_then(Carry::autoregression).is_some();
        fitted_names(autoregression, self.noise.is_some(), self.cap.is_some())
    }

    /// With `level_bound`, the heads' variances start at what each band leaves to them in the first batch
    /// ([`mosyn_nn::recurrent::init_head_variances`]): the textures all of theirs, the base band what the
    /// fitted autoregression leaves.
    fn init_from_data(&self, batch: &BandBatch, store: &ParamStore) -> Result<()> {
        if self.cfg.level_bound <= 0.0 {
            return Ok(());
        }
        let gaussians = || self.forward(batch, 1, &mut ElboCtx::eval(0))?.0.mean_var();
        let decoder = ("decoder", &self.decoder);
        init_decoder_variances(store, decoder, self.carry.as_ref(), batch, gaussians, (self.cfg.var_floor, 0))
    }

    /// `E_q[z_t]` of every window and frame.
    fn posterior_means(&self, batch: &BandBatch) -> Result<Option<Tensor>> {
        let q = self.infer(&band_major(batch, 1)?, &mut SeededRng::new(0))?;
        let (k, t, n, z) = q.mu.dims4()?;
        Ok(Some(q.mu.detach().reshape((k, t * n, z))?))
    }

    fn predict(
        &self,
        context: &BandBatch,
        horizon: usize,
        samples: usize,
        ctx: &mut ElboCtx,
    ) -> Result<BandGaussians> {
        let xs = band_major(context, samples)?;
        let c = xs.dims()[1];
        let q = self.infer(&xs, &mut ctx.rng)?;
        let h = self.states(&q.z, &xs)?.narrow(1, c - 1, 1)?.squeeze(1)?.detach();
        let x = xs.narrow(1, c - 1, 1)?.squeeze(1)?;
        self.run_prior(h, x, horizon, Some(&xs), ctx)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mosyn_elbo::ParamStore;

    /// The one-op training ELBO against the graph (f64): every band's terms and every parameter's gradient, for
    /// the residual decoder with a learned carry, with a fixed one, and for the plain decoder; with 2 samples;
    /// teacher-forced on the data, and fed noisy previous frames.
    #[test]
    fn the_fused_elbo_matches_the_graph() -> Result<()> {
        mosyn_elbo::conformance::check_fused_against_graph(
            |form: mosyn_elbo::conformance::DecoderForm, input_noise, store: &ParamStore, spec, d| {
                let cfg = StornConfig {
                    hidden: 4,
                    inference_hidden: 5,
                    latent: 3,
                    mlp_hidden: 6,
                    residual: form.residual,
                    carry: form.carry,
                    velocity: form.velocity,
                    input_noise,
                    autoregression: 0,
                    level_bound: 0.0,
                    ..StornConfig::default()
                };
                Storn::new(&cfg, spec, d, store.var_builder(DType::F64, &Device::Cpu))
            },
            |m, b, ctx| m.fused_terms(b, ctx),
            |m, b, ctx| m.graph_terms(b, ctx, false),
        )
    }
}
