//! The banded VRNN: for every band `j` a VRNN (Chung et al. 2015) with a GRU recurrence, run for all bands at
//! once on `(K, N, ·)` tensors (every per-band map is one batched matmul).
//!
//! Per band and frame, with `h_{t-1}` the state before frame `t`:
//! - prior `[μ, σ²] = φ^prior(h_{t-1})`; posterior `[μ_z, σ_z²] = φ^enc(φ^x(x_t), h_{t-1})`;
//! - `z_t = μ_z + σ_z ε`; decoder `[μ_x, σ_x²] = φ^dec(φ^z(z_t), h_{t-1})`;
//! - `h_t = GRU([φ^x(x_t), φ^z(z_t)], h_{t-1})`; every variance is a softplus plus a floor.
//!
//! Only what the recurrence needs runs inside the time loop (the encoder, the sample, `φ^z`, the GRU); the
//! prior and the decoder read the stacked states afterwards, as one batched map over all frames.

use candle_core::{DType, Device, Result, Tensor};
use candle_nn::VarBuilder;
use mosyn_bands::BandSpec;
use mosyn_elbo::gaussian::{LN_2PI, kl_diag, log_density};
use mosyn_elbo::{BandBatch, BandElbo, BandGaussians, ElboCtx, ElboTerms, ModelConfig, ParamStore};
use mosyn_nn::kernels::band_elbo_op;
use mosyn_nn::recurrent::{
    Ancestral, Carry, FrameGaussians, LevelForm, band_major, data_and_noisy_frames, elbo_terms,
    fit_carry_autoregression, fit_noise_correlation, fit_variance_cap, fitted_names, gaussian_head,
    init_decoder_variances, innovation_lags_for, log_weights, noise_correlation_factor, noisy_frames,
    variance_cap, variance_cap_tensor,
};
use mosyn_nn::{Activation, BandLinear, BandMlp, NoiseCorrelation, gru_update};

use crate::config::VrnnConfig;
use crate::fused::{FilterOp, Sizes};
use crate::fused_elbo::ElboKernel;

/// The projections `from_x(φ^x(·))` of the data `a` and of the fed frames `a_fed` (last axis `M + 3H`) as the
/// filter reads them ([`VrnnConfig::noisy_recurrence`]): the encoder's first `m` columns from the data, the
/// GRU's gates from the fed frames.
fn encoder_and_gru(a: &Tensor, a_fed: &Tensor, m: usize) -> Result<Tensor> {
    let axis = a.rank() - 1;
    let w = a.dim(axis)?;
    Tensor::cat(&[&a.narrow(axis, 0, m)?, &a_fed.narrow(axis, m, w - m)?], axis)
}

/// The model.
#[derive(Debug)]
pub struct Vrnn {
    cfg: VrnnConfig,
    k: usize,
    dims: usize,
    /// `φ^x`: `D -> F -> F` (activation after each layer).
    phi_x: BandMlp,
    /// `φ^z`: `Z -> F`.
    phi_z: BandMlp,
    /// `φ^x(x_t)` into the encoder's first layer and the GRU's input gates: `F -> M + 3H`.
    from_x: BandLinear,
    /// `h_{t-1}` into the encoder's first layer and the GRU's hidden gates: `H -> M + 3H`.
    from_h: BandLinear,
    /// `φ^z(z_t)` into the GRU's input gates: `F -> 3H`.
    from_z: BandLinear,
    /// The encoder's output layer: `M -> 2Z`.
    enc_out: BandLinear,
    /// `φ^prior`: `H -> M -> 2Z`.
    prior: BandMlp,
    /// `φ^dec`: `F + H -> M -> 2D`.
    decoder: BandMlp,
    /// The residual decoder's carry of the previous frame (`None`: not residual).
    carry: Option<Carry>,
    /// With `noise_correlation`: the base band's noise correlation factor (zeros until fitted after training).
    noise: Option<Tensor>,
    /// With `variance_cap`: each band's and dimension's largest variance of the draws (zeros until fitted after
    /// training).
    cap: Option<Tensor>,
}

/// What filtering a sequence through the posterior recurrence leaves, band-major `(K, T, N, ·)`.
struct Filtered {
    /// The state before each frame.
    h_prev: Tensor,
    /// `φ^z(z_t)`.
    fz: Tensor,
    /// Posterior means and variances, and the draws.
    mu: Tensor,
    var: Tensor,
    z: Tensor,
    /// The state after the last frame, `(K, N, H)` (from the stepped filter).
    h_last: Option<Tensor>,
    /// `[φ^z, h_{t-1}]`, the decoder's input, when the filter made it (the fused one).
    dec_in: Option<Tensor>,
}

impl Vrnn {
    /// The configuration.
    pub fn config(&self) -> &VrnnConfig {
        &self.cfg
    }

    fn features(&self, mlp: &BandMlp, x: &Tensor) -> Result<Tensor> {
        self.cfg.activation.apply(&mlp.forward(x)?)
    }

    /// One GRU step from the projections `a = from_x(φ^x(x_t))` and `hh = from_h(h)` and `φ^z(z_t)`.
    fn recur(&self, a: &Tensor, hh: &Tensor, fz: &Tensor, h: &Tensor) -> Result<Tensor> {
        let (m, g) = (self.cfg.mlp_hidden, 3 * self.cfg.hidden);
        let gi = (a.narrow(2, m, g)? + self.from_z.forward(fz)?)?;
        gru_update(&gi, &hh.narrow(2, m, g)?, h, self.cfg.hidden)
    }

    /// Runs the posterior recurrence over `xs` (`(K, T, N, D)`) from `h0` (`(K, N, H)`) with the noise `eps`
    /// (`(K, T, N, Z)`); with `fed` (`(K, T, N, D)`), the GRU reads those frames instead of `xs`
    /// ([`VrnnConfig::noisy_recurrence`]).
    fn filter(&self, xs: &Tensor, eps: &Tensor, h0: &Tensor, fed: Option<&Tensor>) -> Result<Filtered> {
        let t_len = xs.dims()[1];
        let m = self.cfg.mlp_hidden;
        let mut h = h0.clone();
        let mut cols: [Vec<Tensor>; 5] = Default::default();
        let project = |x: &Tensor, t: usize| -> Result<Tensor> {
            self.from_x.forward(&self.features(&self.phi_x, &x.narrow(1, t, 1)?.squeeze(1)?)?)
        };
        for t in 0..t_len {
            let a = match fed {
                Some(f) => encoder_and_gru(&project(xs, t)?, &project(f, t)?, m)?,
                None => project(xs, t)?,
            };
            let hh = self.from_h.forward(&h)?;
            let e = self.cfg.activation.apply(&(a.narrow(2, 0, m)? + hh.narrow(2, 0, m)?)?)?;
            let (mu, var) = gaussian_head(&self.enc_out.forward(&e)?, self.cfg.var_floor)?;
            let z = (&mu + (var.sqrt()? * eps.narrow(1, t, 1)?.squeeze(1)?)?)?;
            let fz = self.features(&self.phi_z, &z)?;
            let next = self.recur(&a, &hh, &fz, &h)?;
            for (col, v) in cols.iter_mut().zip([h, fz, mu, var, z]) {
                col.push(v);
            }
            h = next;
        }
        let [h_prev, fz, mu, var, z] = cols.map(|c| Tensor::stack(&c, 1));
        Ok(Filtered { h_prev: h_prev?, fz: fz?, mu: mu?, var: var?, z: z?, h_last: Some(h), dec_in: None })
    }

    /// [`Self::filter`] from a zero state as one op with a hand-written backward ([`FilterOp`]), for the tanh
    /// activation (the default); the same values.
    fn filter_fused(&self, xs: &Tensor, eps: &Tensor, fed: Option<&Tensor>) -> Result<Filtered> {
        let (k, t, n, _) = xs.dims4()?;
        let c = &self.cfg;
        let sizes = Sizes { k, t, n, h: c.hidden, m: c.mlp_hidden, z: c.latent, f: c.features };
        // a_t = from_x(φ^x(x_t)) for every frame at once: φ^x's layers and from_x as one MLP (tanh between).
        let proj = BandMlp {
            layers: self.phi_x.layers.iter().cloned().chain([self.from_x.clone()]).collect(),
            act: c.activation,
        };
        let a = match fed {
            Some(fed) => encoder_and_gru(&proj.forward_fused(xs)?, &proj.forward_fused(fed)?, c.mlp_hidden)?,
            None => proj.forward_fused(xs)?,
        };
        let lin = &self.phi_z.layers[0];
        let parts = [
            &self.from_h.weight,
            &self.from_h.bias,
            &self.enc_out.weight,
            &self.enc_out.bias,
            &lin.weight,
            &lin.bias,
            &self.from_z.weight,
            &self.from_z.bias,
        ];
        let packed = Tensor::cat(&parts.iter().map(|p| p.flatten_all()).collect::<Result<Vec<_>>>()?, 0)?;
        let eps = eps.to_dtype(packed.dtype())?.contiguous()?;
        let out = packed.apply_op3(&a.contiguous()?, &eps, FilterOp::new(sizes, c.var_floor))?;
        let (off, _) = sizes.segment_offsets();
        let widths = sizes.segments();
        let seg = |i: usize| out.narrow(0, off[i], k * t * n * widths[i])?.reshape((k, t, n, widths[i]));
        Ok(Filtered {
            dec_in: Some(seg(0)?),
            h_prev: seg(1)?,
            fz: seg(0)?.narrow(3, 0, c.features)?,
            mu: seg(2)?,
            var: seg(3)?,
            z: seg(4)?,
            h_last: None,
        })
    }

    /// The posterior recurrence over a batch repeated `s` times from a zero state (fused for tanh), its noise,
    /// and the frames fed to the carry in training ([`Self::fed_frames`], drawn after the noise), which the GRU
    /// reads too with [`VrnnConfig::noisy_recurrence`].
    fn posterior(
        &self,
        batch: &BandBatch,
        s: usize,
        ctx: &mut ElboCtx,
    ) -> Result<(Filtered, Tensor, Option<Tensor>)> {
        let xs = band_major(batch, s)?;
        let (k, t, n, _) = xs.dims4()?;
        let eps = ctx.rng.normal_tensor((k, t, n, self.cfg.latent), xs.dtype(), xs.device())?;
        let fed = self.fed_frames(&xs, ctx)?;
        let rec = fed.as_ref().filter(|_| self.cfg.noisy_recurrence);
        let f = if self.cfg.activation == Activation::Tanh {
            self.filter_fused(&xs, &eps, rec)?
        } else {
            let h0 = Tensor::zeros((k, n, self.cfg.hidden), xs.dtype(), xs.device())?;
            self.filter(&xs, &eps, &h0, rec)?
        };
        Ok((f, eps, fed))
    }

    fn forward(
        &self,
        batch: &BandBatch,
        s: usize,
        ctx: &mut ElboCtx,
    ) -> Result<(FrameGaussians, Filtered, (Tensor, Tensor), Tensor)> {
        let (f, eps, fed) = self.posterior(batch, s, ctx)?;
        let dec_in = match &f.dec_in {
            Some(d) => d.clone(),
            None => Tensor::cat(&[&f.fz, &f.h_prev], 3)?,
        };
        let raw = self.decoder.forward_fused(&dec_in)?;
        let prior = gaussian_head(&self.prior.forward_fused(&f.h_prev)?, self.cfg.var_floor)?;
        let xs = band_major(batch, s)?;
        let g = FrameGaussians::residual(raw, self.cfg.var_floor, self.carry.as_ref(), &xs, fed.as_ref())?
            .correlated(self.correlation()?);
        Ok((g, f, prior, eps))
    }

    /// Whether this step feeds the carry noisy previous frames ([`noisy_frames`]): in training, with
    /// `input_noise`.
    fn noisy(&self, ctx: &ElboCtx) -> bool {
        ctx.train && self.cfg.noise_scales(self.k).iter().any(|&s| s > 0.0) && self.carry.is_some()
    }

    /// With [`Self::noisy`], the frames the carry (and with `noisy_recurrence` the GRU) is fed in place of `xs`
    /// (`(K, T, N, D)`); `None` otherwise (the data itself).
    fn fed_frames(&self, xs: &Tensor, ctx: &mut ElboCtx) -> Result<Option<Tensor>> {
        if !self.noisy(ctx) {
            return Ok(None);
        }
        noisy_frames(xs, &self.cfg.noise_scales(self.k), &mut ctx.rng).map(Some)
    }

    /// The base band's fitted noise correlation; `None` without one or before it is fitted.
    fn correlation(&self) -> Result<Option<NoiseCorrelation>> {
        self.noise.as_ref().map_or(Ok(None), NoiseCorrelation::from_factor)
    }

    fn terms(&self, batch: &BandBatch, ctx: &mut ElboCtx, sequence: bool) -> Result<ElboTerms> {
        let fusable = self.carry.as_ref().is_none_or(Carry::fusable) && self.correlation()?.is_none();
        if !sequence && self.cfg.activation == Activation::Tanh && fusable {
            return self.fused_terms(batch, ctx);
        }
        self.graph_terms(batch, ctx, sequence)
    }

    /// The terms from the graph of candle ops (the stepped or fused filter, then the decoder, prior and KL).
    fn graph_terms(&self, batch: &BandBatch, ctx: &mut ElboCtx, sequence: bool) -> Result<ElboTerms> {
        let s = ctx.samples.max(1);
        let (g, f, (pm, pv), _) = self.forward(batch, s, ctx)?;
        elbo_terms(batch, s, &g, &kl_diag(&f.mu, &f.var, &pm, &pv)?, sequence)
    }

    /// The band ELBO's terms as one op ([`ElboKernel`], tanh activations): the same values and gradients as
    /// [`Self::graph_terms`], and the same noise drawn from `ctx`.
    fn fused_terms(&self, batch: &BandBatch, ctx: &mut ElboCtx) -> Result<ElboTerms> {
        let xs = band_major(batch, ctx.samples.max(1))?;
        let (k, t, n, _) = xs.dims4()?;
        let c = &self.cfg;
        let eps = ctx.rng.normal_tensor((k, t, n, c.latent), xs.dtype(), xs.device())?;
        let sizes = Sizes { k, t, n, h: c.hidden, m: c.mlp_hidden, z: c.latent, f: c.features };
        let proj: Vec<&BandLinear> = self.phi_x.layers.iter().chain([&self.from_x]).collect();
        let dec: Vec<&BandLinear> = self.decoder.layers.iter().collect();
        let prior: Vec<&BandLinear> = self.prior.layers.iter().collect();
        // The recurrence's parameters in [`FilterOp`]'s order, then the three MLPs', then the carry.
        let recurrence = [&self.from_h, &self.enc_out, &self.phi_z.layers[0], &self.from_z];
        let mut parts = Vec::new();
        for l in recurrence.iter().chain(&proj).chain(&dec).chain(&prior) {
            parts.push(l.weight.flatten_all()?);
            parts.push(l.bias.flatten_all()?);
        }
        if let Some(carry) = &self.carry {
            parts.push(carry.packed()?.flatten_all()?);
        }
        let packed = Tensor::cat(&parts, 0)?;
        let widths = |layers: &[&BandLinear]| -> Result<Vec<usize>> {
            let mut w = vec![layers[0].weight.dim(1)?];
            for l in layers {
                w.push(l.weight.dim(2)?);
            }
            Ok(w)
        };
        let mut op = ElboKernel::new(
            sizes,
            self.dims,
            widths(&proj)?,
            widths(&dec)?,
            widths(&prior)?,
            c.var_floor,
            self.carry.is_some(),
        );
        // Per band, the data and then (with fed frames) what the carry starts from.
        op.velocity = self.carry.as_ref().is_some_and(Carry::has_velocity);
        op.fed = self.noisy(ctx);
        op.fed_recurrence = op.fed && c.noisy_recurrence;
        let data = if op.fed { data_and_noisy_frames(&xs, &c.noise_scales(k), &mut ctx.rng)? } else { xs };
        let out = band_elbo_op(op, &packed, &data, &eps)?.affine(1.0 / n as f64, 0.0)?;
        Ok(ElboTerms {
            recon: (0..k).map(|j| out.get(j)).collect::<Result<_>>()?,
            kl: (0..k).map(|j| out.get(k + j)).collect::<Result<_>>()?,
            frames: batch.frames(),
            dims: batch.dims(),
        })
    }

    /// Ancestral sampling of `frames` frames from the state `h` (`(K, N, H)`) after frame `x_prev` (`(K, N, D)`):
    /// band-major Gaussians.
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
            let (pm, pv) = gaussian_head(&self.prior.forward(&h)?, self.cfg.var_floor)?;
            let eps = rng.normal_tensor((k, n, self.cfg.latent), h.dtype(), h.device())?;
            let z = (pm + (pv.sqrt()? * eps)?)?;
            let fz = self.features(&self.phi_z, &z)?;
            let raw = self.decoder.forward(&Tensor::cat(&[&fz, &h], 2)?)?.detach();
            // The next state reads a draw of the generated frame (ancestral sampling).
            let x = record.push(raw, &x_prev, rng)?;
            let a = self.from_x.forward(&self.features(&self.phi_x, &x)?)?;
            h = self.recur(&a, &self.from_h.forward(&h)?, &fz, &h)?.detach();
            x_prev = x;
        }
        record.finish()
    }
}

impl BandElbo for Vrnn {
    type Config = VrnnConfig;
    const NAME: &'static str = "vrnn";

    fn new(cfg: &VrnnConfig, spec: &BandSpec, dims: usize, vb: VarBuilder<'_>) -> Result<Self> {
        cfg.validate()
            .map_err(|reason| mosyn_elbo::ElboError::Config { model: Self::NAME, reason }.into_candle())?;
        let k = spec.bands;
        let (h, z, f, m, act) = (cfg.hidden, cfg.latent, cfg.features, cfg.mlp_hidden, cfg.activation);
        let (level, form) = match cfg.level_bound > 0.0 {
            true => (cfg.level_bound, LevelForm::Share),
            false => (cfg.level, LevelForm::Ratio),
        };
        Ok(Vrnn {
            cfg: cfg.clone(),
            k,
            dims,
            phi_x: BandMlp::new(k, &[dims, f, f], act, vb.pp("phi_x"))?,
            phi_z: BandMlp::new(k, &[z, f], act, vb.pp("phi_z"))?,
            from_x: BandLinear::new(k, f, m + 3 * h, vb.pp("from_x"))?,
            from_h: BandLinear::new(k, h, m + 3 * h, vb.pp("from_h"))?,
            from_z: BandLinear::new(k, f, 3 * h, vb.pp("from_z"))?,
            enc_out: BandLinear::new(k, m, 2 * z, vb.pp("enc_out"))?,
            prior: BandMlp::new(k, &[h, m, 2 * z], act, vb.pp("prior"))?,
            decoder: BandMlp::new(k, &[f + h, m, 2 * dims], act, vb.pp("decoder"))?,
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
        let (g, f, (pm, pv), eps) = self.forward(batch, samples, ctx)?;
        let log_q = ((eps.sqr()? + f.var.log()?)? + LN_2PI)?.affine(-0.5, 0.0)?;
        let log_p = log_density(&f.z, &pm, &pv)?;
        log_weights(batch, samples, &g, &(log_p - log_q)?)
    }

    fn generate(&self, n: usize, frames: usize, _fps: f64, ctx: &mut ElboCtx) -> Result<BandGaussians> {
        let w = &self.from_h.weight;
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

    /// With `level_bound`, the texture heads' variances start at what each texture holds in the first batch
    /// ([`mosyn_nn::recurrent::init_head_variances`]). Not the base band's: started at what the fitted
    /// autoregression leaves, the VRNN's base latent closes (its KL 3.6 -> 0.4 nats per window, one band) and
    /// its likelihood falls (docs/notes/2026-12-24-level-bound.md).
    fn init_from_data(&self, batch: &BandBatch, store: &ParamStore) -> Result<()> {
        if self.cfg.level_bound <= 0.0 {
            return Ok(());
        }
        let gaussians = || self.forward(batch, 1, &mut ElboCtx::eval(0))?.0.mean_var();
        let decoder = ("decoder", &self.decoder);
        init_decoder_variances(store, decoder, self.carry.as_ref(), batch, gaussians, (self.cfg.var_floor, 1))
    }

    /// `E_q[z_t]` of every window and frame (the history `h_{t-1}` from one posterior draw).
    fn posterior_means(&self, batch: &BandBatch) -> Result<Option<Tensor>> {
        let (f, _, _) = self.posterior(batch, 1, &mut ElboCtx::eval(0))?;
        let (k, t, n, z) = f.mu.dims4()?;
        Ok(Some(f.mu.detach().reshape((k, t * n, z))?))
    }

    fn predict(
        &self,
        context: &BandBatch,
        horizon: usize,
        samples: usize,
        ctx: &mut ElboCtx,
    ) -> Result<BandGaussians> {
        let xs = band_major(context, samples)?;
        let (k, t, n, _) = xs.dims4()?;
        let eps = ctx.rng.normal_tensor((k, t, n, self.cfg.latent), xs.dtype(), xs.device())?;
        let h0 = Tensor::zeros((k, n, self.cfg.hidden), xs.dtype(), xs.device())?;
        let h = self.filter(&xs, &eps, &h0, None)?.h_last.expect("the stepped filter keeps it").detach();
        let x = xs.narrow(1, t - 1, 1)?.squeeze(1)?;
        self.run_prior(h, x, horizon, Some(&xs), ctx)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mosyn_elbo::ParamStore;

    /// The one-op training ELBO against the graph (f64): every band's terms and every parameter's gradient, for
    /// the residual decoder with a learned carry, with a fixed one, and for the plain decoder; with 2 samples;
    /// without and with input noise.
    #[test]
    fn the_fused_elbo_matches_the_graph() -> Result<()> {
        mosyn_elbo::conformance::check_fused_against_graph(
            |form: mosyn_elbo::conformance::DecoderForm, input_noise, store: &ParamStore, spec, d| {
                let cfg = VrnnConfig {
                    hidden: 4,
                    latent: 3,
                    features: 5,
                    mlp_hidden: 6,
                    residual: form.residual,
                    carry: form.carry,
                    velocity: form.velocity,
                    input_noise,
                    texture_input_noise: None,
                    autoregression: 0,
                    level_bound: 0.0,
                    ..VrnnConfig::default()
                };
                Vrnn::new(&cfg, spec, d, store.var_builder(DType::F64, &Device::Cpu))
            },
            |m, b, ctx| m.fused_terms(b, ctx),
            |m, b, ctx| m.graph_terms(b, ctx, false),
        )
    }

    /// The fused filter against the stepped candle graph (f64): every output and every parameter gradient, with
    /// the GRU reading other frames than the encoder.
    #[test]
    fn the_fused_filter_matches_the_stepped_one() -> Result<()> {
        let dev = Device::Cpu;
        let (k, t, n, d) = (2, 6, 3, 5);
        let cfg = VrnnConfig { hidden: 4, latent: 3, features: 5, mlp_hidden: 6, ..VrnnConfig::default() };
        let store = ParamStore::new(7);
        let model = Vrnn::new(&cfg, &BandSpec::with_bands(k), d, store.var_builder(DType::F64, &dev))?;
        let xs = Tensor::arange(0.0f64, (k * t * n * d) as f64, &dev)?
            .affine(0.31, 0.2)?
            .sin()?
            .reshape((k, t, n, d))?;
        let eps = ElboCtx::eval(2).rng.normal_tensor((k, t, n, cfg.latent), DType::F64, &dev)?;
        let h0 = Tensor::zeros((k, n, cfg.hidden), DType::F64, &dev)?;
        let fed = xs.affine(0.9, 0.05)?;
        let a = model.filter(&xs, &eps, &h0, Some(&fed))?;
        let b = model.filter_fused(&xs, &eps, Some(&fed))?;
        let mut la = Tensor::zeros((), DType::F64, &dev)?;
        let mut lb = la.clone();
        for (i, (x, y)) in
            [(&a.h_prev, &b.h_prev), (&a.fz, &b.fz), (&a.mu, &b.mu), (&a.var, &b.var), (&a.z, &b.z)]
                .into_iter()
                .enumerate()
        {
            let diff = (x - y)?.abs()?.max_all()?.to_scalar::<f64>()?;
            assert!(diff < 1e-12, "output {i} differs by {diff}");
            let w = x.ones_like()?.affine(0.3 * (i as f64 + 1.0), 0.1)?;
            la = (la + (x.sin()? * &w)?.sum_all()?)?;
            lb = (lb + (y.sin()? * &w)?.sum_all()?)?;
        }
        let (ga, gb) = (la.backward()?, lb.backward()?);
        for (name, v) in store.vars() {
            let (x, y) = (ga.get(v.as_tensor()), gb.get(v.as_tensor()));
            match (x, y) {
                (Some(x), Some(y)) => {
                    let diff = (x - y)?.abs()?.max_all()?.to_scalar::<f64>()?;
                    assert!(diff < 1e-10, "{name}: gradients differ by {diff}");
                }
                (None, None) => {}
                _ => panic!("{name}: a gradient on one side only"),
            }
        }
        Ok(())
    }
}
