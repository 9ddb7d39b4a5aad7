//! The banded latent ODE (Sec. 4.2): for each band j a GRU run backwards over the band gives `q(z0^j)`; the
//! sampled `z0 = ||_j z0^j` goes through one ODE solve whose dynamics are block-diagonal (`f(z) = ||_j f_j(z^j)`,
//! so the bands' latents stay independent); per-band decoders give a mean and a floored variance per dimension.
//!
//! Latents are kept as `(K, N, L)` throughout, so every per-band map is one batched matmul over the bands.

use std::cell::Cell;
use std::sync::Arc;

use candle_core::{DType, Device, Result, Tensor};
use candle_nn::VarBuilder;
use mosyn_bands::BandSpec;
use mosyn_elbo::gaussian::{LN_2PI, floored_variance, log_density};
use mosyn_elbo::{BandBatch, BandElbo, BandGaussians, ElboCtx, ElboTerms, ModelConfig, ParamStore};
use mosyn_nn::{AggregateGaussian, BandGruCell, BandLinear, BandMlp, BandPrior, FusedBandMlp, band_gru_scan};
use mosyn_ode::{AdjointOdeFunc, AdjointOptions, OdeFunc, SolveOptions, odeint, odeint_adjoint};

use crate::config::{LatentOdeConfig, OdeMethod};
use crate::hamiltonian::Hamiltonian;
use crate::oscillators::Oscillators;

/// The block-diagonal dynamics on `(K, N, L)`: per band `f_j(z) = z R_j^T + g_j(z)`, `R_j` fixed oscillators and
/// `g_j` a free MLP or the field of a learned energy.
#[derive(Debug, Clone)]
pub struct Dynamics {
    learned: Learned,
    /// The `R_j`, or `None` without oscillators.
    rotation: Option<Oscillators>,
}

/// The learned part of the field.
#[derive(Debug, Clone)]
enum Learned {
    /// An MLP; with `norm_preserving`, the sum's component along `z` is removed.
    Free { mlp: BandMlp, norm_preserving: bool },
    /// `J ∇H` (the oscillators are Hamiltonian too, so the whole flow keeps an energy).
    Hamiltonian(Hamiltonian),
}

impl OdeFunc for Dynamics {
    fn eval(&self, _t: f64, z: &Tensor) -> Result<Tensor> {
        let g = self.learned_field(z)?;
        match &self.rotation {
            Some(r) => z.matmul(r.generator())? + g,
            None => Ok(g),
        }
    }
}

impl Dynamics {
    /// `g_j(z)`, the field less the oscillators (with `norm_preserving`, its tangent part: the rotations are
    /// tangent already).
    fn learned_field(&self, z: &Tensor) -> Result<Tensor> {
        match &self.learned {
            Learned::Free { mlp, norm_preserving: true } => tangent(&mlp.forward(z)?, z),
            Learned::Free { mlp, .. } => mlp.forward(z),
            Learned::Hamiltonian(h) => h.field(z),
        }
    }
}

/// [`Dynamics`] in the frame that turns with its oscillators from time `t0` (Lawson's integrating factor):
/// `u(t) = z(t) exp(-(t - t0) R^T)` solves `du/dt = g(u E) E^T` with `E = exp((t - t0) R^T)`, so a solver
/// integrates only the learned part and the rotations are exact at any step; `z = u E` at the output times. A
/// free field's MLP is evaluated by the fused op (`fused`, built without the rotation) except under the adjoint.
struct Turning {
    dynamics: Arc<Dynamics>,
    t0: f64,
    fused: Option<FusedDynamics>,
}

impl Turning {
    fn oscillators(&self) -> &Oscillators {
        self.dynamics.rotation.as_ref().expect("a turning frame has oscillators")
    }
}

impl OdeFunc for Turning {
    fn eval(&self, t: f64, u: &Tensor) -> Result<Tensor> {
        let e = self.oscillators().flow(&[t - self.t0])?.squeeze(0)?;
        let z = u.matmul(&e)?;
        let g = match &self.fused {
            Some(f) => f.eval(t, &z)?,
            None => self.dynamics.learned_field(&z)?,
        };
        g.matmul(&e.transpose(1, 2)?)
    }
}

impl AdjointOdeFunc for Turning {
    fn params(&self) -> Vec<Tensor> {
        self.dynamics.params()
    }
}

impl Dynamics {
    /// The flow's conserved energy per band and row, `(K, N)`, for a Hamiltonian field; `None` otherwise.
    pub fn energy(&self, z: &Tensor) -> Result<Option<Tensor>> {
        let Learned::Hamiltonian(h) = &self.learned else { return Ok(None) };
        let e = h.energy(z)?;
        Ok(Some(match &self.rotation {
            Some(r) => (e + h.quadratic_energy(z, r.generator())?)?,
            None => e,
        }))
    }
}

/// [`Dynamics`] evaluated by the fused op (same values; one graph node per evaluation).
struct FusedDynamics(FusedBandMlp, bool);

impl OdeFunc for FusedDynamics {
    fn eval(&self, _t: f64, z: &Tensor) -> Result<Tensor> {
        let f = self.0.forward(z)?;
        if self.1 { tangent(&f, z) } else { Ok(f) }
    }
}

/// `f` less its component along `z` (per band and row of `(K, N, L)`): `d|z|^2/dt = 0`.
fn tangent(f: &Tensor, z: &Tensor) -> Result<Tensor> {
    let zz = (z.sqr()?.sum_keepdim(2)? + 1e-6)?;
    let fz = (f * z)?.sum_keepdim(2)?;
    f - z.broadcast_mul(&(fz / zz)?)?
}

impl AdjointOdeFunc for Dynamics {
    fn params(&self) -> Vec<Tensor> {
        match &self.learned {
            Learned::Free { mlp, .. } => {
                mlp.layers.iter().flat_map(|l| [l.weight.clone(), l.bias.clone()]).collect()
            }
            Learned::Hamiltonian(h) => h.params(),
        }
    }
}

/// The model.
#[derive(Debug)]
pub struct LatentOde {
    cfg: LatentOdeConfig,
    k: usize,
    dims: usize,
    encoder: BandGruCell,
    posterior: BandLinear,
    prior: BandPrior,
    dynamics: Arc<Dynamics>,
    decoder: BandMlp,
    /// `(K, 1, D)` raw variances when they do not depend on the state.
    raw_var: Option<Tensor>,
    nfe: Cell<usize>,
}

/// Repeats dimension `dim` of `x` `s` times in place (`a, a, b, b` for `s = 2`): windows stay contiguous.
fn repeat_each(x: &Tensor, dim: usize, s: usize) -> Result<Tensor> {
    if s == 1 {
        return Ok(x.clone());
    }
    let mut dims = x.dims().to_vec();
    let mut expanded = dims.clone();
    expanded.insert(dim + 1, s);
    let y = x.unsqueeze(dim + 1)?.broadcast_as(expanded)?;
    dims[dim] *= s;
    y.contiguous()?.reshape(dims)
}

impl LatentOde {
    /// The configuration.
    pub fn config(&self) -> &LatentOdeConfig {
        &self.cfg
    }

    fn solve_options(&self) -> SolveOptions {
        SolveOptions {
            method: self.cfg.method.to_ode(),
            rtol: self.cfg.rtol,
            atol: self.cfg.atol,
            step_size: (self.cfg.method != OdeMethod::Dopri5).then_some(self.cfg.step),
            ..SolveOptions::default()
        }
    }

    /// `q(z^j)` for every band: `(mu, logvar)`, each `(K, B, L)`, of the state at the frame
    /// [`Self::anchor`] names. The GRU reads each band backwards in time (towards the first frame), or with
    /// `latent_at_end` forwards (towards the last).
    pub fn encode(&self, bands: &Tensor) -> Result<(Tensor, Tensor)> {
        let x = bands.permute((1, 2, 0, 3))?.contiguous()?; // (K, T, B, D)
        // The fused scan (one op, hand-written backward); entry t is the state after reading x_t.
        let at_end = self.cfg.latent_at_end;
        let states = band_gru_scan(&self.encoder, &x, !at_end)?;
        let last = if at_end { states.dim(1)? - 1 } else { 0 };
        let h = states.narrow(1, last, 1)?.squeeze(1)?;
        let post = self.posterior.forward(&h)?;
        let l = self.cfg.latent;
        Ok((post.narrow(2, 0, l)?, post.narrow(2, l, l)?))
    }

    /// The motion that starts from the latents `z0` (`(K, N, L)`: every band's initial latent for `N`
    /// sequences): `(N, K, frames, D)` Gaussians. With `z0` drawn from the prior this is [`BandElbo::generate`]; other
    /// `z0` (interpolations) decode the same way. An encoding is of the state at the frame [`Self::anchor`] names,
    /// which [`Self::reconstruct`] decodes.
    pub fn generate_from(&self, z0: &Tensor, frames: usize, fps: f64) -> Result<BandGaussians> {
        self.decode(&self.solve(z0, 0, frames, fps)?)
    }

    /// The reconstruction of each window from its posterior mean: `(B, K, T, D)` Gaussians.
    pub fn reconstruct(&self, batch: &BandBatch) -> Result<BandGaussians> {
        let (mu, _) = self.encode(&batch.bands)?;
        self.decode(&self.solve(&mu, self.anchor(batch.frames()), batch.frames(), batch.fps)?)
    }

    /// The frame whose state the encoder gives after reading `seen` frames: the first, or with
    /// `latent_at_end` the last.
    pub fn anchor(&self, seen: usize) -> usize {
        if self.cfg.latent_at_end { seen.saturating_sub(1) } else { 0 }
    }

    /// `z0 = mu + exp(logvar / 2) eps`, `s` draws per window (window-major), `(K, B s, L)`.
    fn sample(&self, mu: &Tensor, logvar: &Tensor, s: usize, ctx: &mut ElboCtx) -> Result<(Tensor, Tensor)> {
        let mu = repeat_each(mu, 1, s)?;
        let logvar = repeat_each(logvar, 1, s)?;
        let eps = ctx.rng.normal_tensor(mu.shape(), mu.dtype(), mu.device())?;
        let z0 = (&mu + (logvar.affine(0.5, 0.0)?.exp()? * &eps)?)?;
        Ok((z0, eps))
    }

    /// The latent path at `frames` frames of `fps` through the state `z` at frame `anchor`: `(T, K, N, L)`,
    /// solved backwards from `anchor` to frame 0 and forwards from it to the last frame.
    fn solve(&self, z: &Tensor, anchor: usize, frames: usize, fps: f64) -> Result<Tensor> {
        let time = |i: usize| i as f64 / fps * self.cfg.time_scale;
        let (ahead, nfe) = self.solve_times(z, &(anchor..frames).map(time).collect::<Vec<_>>())?;
        if anchor == 0 {
            self.nfe.set(nfe);
            return Ok(ahead);
        }
        // anchor, anchor - 1, .. 0; its first state is `z` itself, which `ahead` holds.
        let (behind, nfe_behind) = self.solve_times(z, &(0..=anchor).rev().map(time).collect::<Vec<_>>())?;
        self.nfe.set(nfe + nfe_behind);
        let order = Tensor::from_vec((1..=anchor as u32).rev().collect(), anchor, z.device())?; // frames 0 .. anchor - 1
        Tensor::cat(&[behind.index_select(&order, 0)?, ahead], 0)
    }

    /// The latent states at the times `ts` (increasing or decreasing) from `z` at `ts[0]`, `(ts.len(), K, N, L)`,
    /// and the field evaluations they took.
    fn solve_times(&self, z0: &Tensor, ts: &[f64]) -> Result<(Tensor, usize)> {
        let opts = self.solve_options();
        if let (true, Some(osc)) = (self.cfg.exact_oscillators, &self.dynamics.rotation) {
            let (dynamics, t0) = (self.dynamics.clone(), ts[0]);
            let (us, nfe) = if self.cfg.adjoint {
                let turning = Turning { dynamics, t0, fused: None };
                let sol = odeint_adjoint(Arc::new(turning), z0, ts, &opts, &AdjointOptions::default())?;
                (sol.ys, sol.stats.nfe)
            } else {
                let fused = match &self.dynamics.learned {
                    Learned::Free { mlp, norm_preserving } => {
                        Some(FusedDynamics(FusedBandMlp::new(mlp, None)?, *norm_preserving))
                    }
                    Learned::Hamiltonian(_) => None,
                };
                let sol = odeint(&Turning { dynamics, t0, fused }, z0, ts, &opts)?;
                (sol.ys, sol.stats.nfe)
            };
            let spans: Vec<f64> = ts.iter().map(|t| t - ts[0]).collect();
            return Ok((us.matmul(&osc.flow(&spans)?)?, nfe));
        }
        if self.cfg.adjoint {
            let sol = odeint_adjoint(self.dynamics.clone(), z0, ts, &opts, &AdjointOptions::default())?;
            return Ok((sol.ys, sol.stats.nfe));
        }
        let sol = if let Learned::Free { mlp, norm_preserving } = &self.dynamics.learned {
            // The free field as one op per evaluation (parameters packed once per solve).
            let fused = FusedBandMlp::new(mlp, self.dynamics.rotation.as_ref().map(Oscillators::generator))?;
            odeint(&FusedDynamics(fused, *norm_preserving), z0, ts, &opts)?
        } else {
            odeint(self.dynamics.as_ref(), z0, ts, &opts)?
        };
        Ok((sol.ys, sol.stats.nfe))
    }

    /// Per-band Gaussians of the latent path: `(N, K, T, D)` means and variances.
    fn decode(&self, zs: &Tensor) -> Result<BandGaussians> {
        let (t, k, n, l) = zs.dims4()?;
        let z = zs.permute((1, 0, 2, 3))?.contiguous()?.reshape((k, t * n, l))?;
        let d = self.dims;
        let width = if self.raw_var.is_some() { d } else { 2 * d };
        let out = self.decoder.forward(&z)?.reshape((k, t, n, width))?.permute((2, 0, 1, 3))?;
        let mean = out.narrow(3, 0, d)?.contiguous()?;
        let raw = match &self.raw_var {
            // (K, 1, D) -> (1, K, 1, D), broadcast over windows and frames.
            Some(r) => r.unsqueeze(0)?.broadcast_as(mean.shape())?.contiguous()?,
            None => out.narrow(3, d, d)?.contiguous()?,
        };
        Ok(BandGaussians { mean, var: floored_variance(&raw, self.cfg.var_floor)?, draws: None })
    }

    /// Encode, sample `s` latents per window, solve, decode: `(Gaussians, mu, logvar, z0)`.
    fn forward(
        &self,
        batch: &BandBatch,
        s: usize,
        ctx: &mut ElboCtx,
    ) -> Result<(BandGaussians, Tensor, Tensor, Tensor)> {
        // Extrapolation training: the encoder reads only the first part of each window; the whole window is
        // scored, so the latent path must continue what the encoder saw.
        let t = batch.frames();
        let seen = if ctx.train && self.cfg.observed_fraction < 1.0 {
            ((t as f64 * self.cfg.observed_fraction).round() as usize).clamp(1, t)
        } else {
            t
        };
        let (mu, logvar) = self.encode(&batch.bands.narrow(2, 0, seen)?)?;
        let (z0, _) = self.sample(&mu, &logvar, s, ctx)?;
        let g = self.decode(&self.solve(&z0, self.anchor(seen), batch.frames(), batch.fps)?)?;
        Ok((g, mu, logvar, z0))
    }

    /// The prior on `z0`.
    pub fn prior(&self) -> &BandPrior {
        &self.prior
    }

    /// Per-band KL to the prior summed over the latent, batch mean: `K` scalars.
    fn kl_terms(&self, mu: &Tensor, logvar: &Tensor) -> Result<Vec<Tensor>> {
        let kl = self.prior.kl(mu, logvar)?.sum(2)?.mean(1)?; // (K)
        (0..self.k).map(|j| kl.get(j)).collect()
    }
}

impl BandElbo for LatentOde {
    type Config = LatentOdeConfig;
    const NAME: &'static str = "latent-ode";

    fn new(cfg: &LatentOdeConfig, spec: &BandSpec, dims: usize, vb: VarBuilder<'_>) -> Result<Self> {
        cfg.validate()
            .map_err(|reason| mosyn_elbo::ElboError::Config { model: Self::NAME, reason }.into_candle())?;
        let k = spec.bands;
        let (l, h) = (cfg.latent, cfg.encoder_hidden);
        let mut ode_widths = vec![l];
        ode_widths.extend(std::iter::repeat_n(cfg.ode_hidden, cfg.ode_layers));
        ode_widths.push(l);
        let out = if cfg.state_variance { 2 * dims } else { dims };
        let dec_widths =
            if cfg.decoder_hidden == 0 { vec![l, out] } else { vec![l, cfg.decoder_hidden, out] };
        // Raw variance 0 gives softplus(0) = ln 2 ≈ 0.69 of a normalised unit's variance to start with.
        let raw_var = if cfg.state_variance {
            None
        } else {
            Some(vb.get_with_hints((k, 1, dims), "decoder_raw_var", candle_nn::Init::Const(0.0))?)
        };
        Ok(LatentOde {
            cfg: cfg.clone(),
            k,
            dims,
            encoder: BandGruCell::new(k, dims, h, vb.pp("encoder"))?,
            posterior: BandLinear::new(k, h, 2 * l, vb.pp("posterior"))?,
            prior: if cfg.learned_prior {
                BandPrior::learned(k, l, vb.pp("prior"))?
            } else {
                BandPrior::standard(k, l)
            },
            dynamics: Arc::new(Dynamics {
                learned: if cfg.hamiltonian {
                    let vb = vb.pp("dynamics");
                    Learned::Hamiltonian(Hamiltonian::new(k, l, cfg.ode_hidden, cfg.ode_layers, vb)?)
                } else {
                    Learned::Free {
                        mlp: BandMlp::new(k, &ode_widths, cfg.activation, vb.pp("dynamics"))?,
                        norm_preserving: cfg.norm_preserving,
                    }
                },
                rotation: Oscillators::new(
                    l,
                    &cfg.oscillator_ranges(k),
                    cfg.time_scale,
                    vb.dtype(),
                    vb.device(),
                )?,
            }),
            decoder: BandMlp::new(k, &dec_widths, cfg.activation, vb.pp("decoder"))?,
            raw_var,
            nfe: Cell::new(0),
        })
    }

    fn elbo(&self, batch: &BandBatch, ctx: &mut ElboCtx) -> Result<ElboTerms> {
        let s = ctx.samples.max(1);
        let (g, mu, logvar, _) = self.forward(batch, s, ctx)?;
        let bands = repeat_each(&batch.bands, 0, s)?;
        let ll = log_density(&bands, &g.mean, &g.var)?.sum((2, 3))?.mean(0)?; // (K)
        let recon = (0..self.k).map(|j| ll.get(j)).collect::<Result<_>>()?;
        Ok(ElboTerms { recon, kl: self.kl_terms(&mu, &logvar)?, frames: batch.frames(), dims: batch.dims() })
    }

    fn sequence_elbo(&self, batch: &BandBatch, ctx: &mut ElboCtx) -> Result<ElboTerms> {
        let s = ctx.samples.max(1);
        let (g, mu, logvar, _) = self.forward(batch, s, ctx)?;
        let (m, v) = g.combined()?;
        let x = repeat_each(&batch.x, 0, s)?;
        let recon = vec![log_density(&x, &m, &v)?.sum((1, 2))?.mean(0)?];
        Ok(ElboTerms { recon, kl: self.kl_terms(&mu, &logvar)?, frames: batch.frames(), dims: batch.dims() })
    }

    fn log_weights(&self, batch: &BandBatch, samples: usize, ctx: &mut ElboCtx) -> Result<Tensor> {
        let (mu, logvar) = self.encode(&batch.bands)?;
        let (z0, eps) = self.sample(&mu, &logvar, samples, ctx)?;
        let t = batch.frames();
        let g = self.decode(&self.solve(&z0, self.anchor(t), t, batch.fps)?)?;
        let (m, v) = g.combined()?;
        let x = repeat_each(&batch.x, 0, samples)?;
        let log_px = log_density(&x, &m, &v)?.sum((1, 2))?; // (N)
        // log p(z0) - log q(z0 | x), summed over bands and latent dims; q's standardised residual is eps.
        let lv = repeat_each(&logvar, 1, samples)?;
        let log_pz = self.prior.log_density(&z0)?;
        let log_qz = ((eps.sqr()? + &lv)? + LN_2PI)?.affine(-0.5, 0.0)?;
        let w = (log_px + (log_pz - log_qz)?.sum((0, 2))?)?;
        w.reshape((batch.size(), samples))?.t()?.contiguous()
    }

    fn generate(&self, n: usize, frames: usize, fps: f64, ctx: &mut ElboCtx) -> Result<BandGaussians> {
        let dtype: DType = self.encoder.hidden.weight.dtype();
        let device: Device = self.encoder.hidden.weight.device().clone();
        let z0 = self.prior.sample(n, &mut ctx.rng, dtype, &device)?;
        self.generate_from(&z0, frames, fps)
    }

    fn generate_aggregate(
        &self,
        n: usize,
        frames: usize,
        windows: &BandBatch,
        ctx: &mut ElboCtx,
    ) -> Result<Option<BandGaussians>> {
        let (mu, logvar) = self.encode(&windows.bands)?;
        let fitted = AggregateGaussian::fit(&mu, &logvar)?;
        let z0 = fitted.sample(n, &mut ctx.rng, mu.dtype(), mu.device())?;
        Ok(Some(self.generate_from(&z0, frames, windows.fps)?))
    }

    fn predict(
        &self,
        context: &BandBatch,
        horizon: usize,
        samples: usize,
        ctx: &mut ElboCtx,
    ) -> Result<BandGaussians> {
        let (mu, logvar) = self.encode(&context.bands)?;
        let (z0, _) = self.sample(&mu, &logvar, samples, ctx)?;
        let c = context.frames();
        let g = self.decode(&self.solve(&z0, self.anchor(c), c + horizon, context.fps)?)?;
        let mut mean = g.mean.narrow(2, c, horizon)?;
        if self.cfg.anchored_prediction && c > 0 {
            // (B s, K, 1, D): the last observed band values against the path's decoding of that frame.
            let seen = repeat_each(&context.bands.narrow(2, c - 1, 1)?, 0, samples.max(1))?;
            let offset = (seen.to_dtype(mean.dtype())? - g.mean.narrow(2, c - 1, 1)?)?;
            mean = mean.broadcast_add(&offset)?;
        }
        Ok(BandGaussians { mean: mean.contiguous()?, var: g.var.narrow(2, c, horizon)?, draws: None })
    }

    /// Per-band output variances start at the variance of each band and dimension in the first batch.
    fn init_from_data(&self, batch: &BandBatch, store: &ParamStore) -> Result<()> {
        let Some(var) = store.get("decoder_raw_var") else { return Ok(()) };
        let b = batch.bands.to_dtype(DType::F64)?; // (B, K, T, D)
        let mean = b.mean_keepdim(2)?.mean_keepdim(0)?;
        let v = b.broadcast_sub(&mean)?.sqr()?.mean_keepdim(2)?.mean_keepdim(0)?.squeeze(0)?; // (K, 1, D)
        // inverse softplus of (v - floor), kept above the floor
        let y = (v - self.cfg.var_floor)?.maximum(self.cfg.var_floor)?;
        let raw = (&y + (y.neg()?.exp()?.neg()? + 1.0)?.log()?)?;
        var.set(&raw.to_dtype(var.dtype())?)
    }

    fn posterior_means(&self, batch: &BandBatch) -> Result<Option<Tensor>> {
        Ok(Some(self.encode(&batch.bands)?.0.detach()))
    }

    fn last_nfe(&self) -> usize {
        self.nfe.get()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The model's dynamics with a zero learned field, or a random one, and oscillators over `ranges`.
    fn dynamics(ranges: &[[f64; 2]], zero: bool, hamiltonian: bool) -> Result<(LatentOde, Tensor)> {
        let dev = Device::Cpu;
        let spec = BandSpec::with_bands(ranges.len());
        let cfg = LatentOdeConfig {
            latent: 4,
            ode_hidden: 6,
            oscillator_hz: ranges[0],
            texture_oscillator_hz: ranges.get(1).copied(),
            hamiltonian,
            norm_preserving: !hamiltonian,
            ..LatentOdeConfig::default()
        };
        let store = ParamStore::new(5);
        let vb = if zero { VarBuilder::zeros(DType::F64, &dev) } else { store.var_builder(DType::F64, &dev) };
        let model = LatentOde::new(&cfg, &spec, 3, vb)?;
        let z0 = Tensor::from_vec(
            (0..ranges.len() * 8).map(|i| (i as f64 * 0.7).sin()).collect(),
            (ranges.len(), 2, 4),
            &dev,
        )?;
        Ok((model, z0))
    }

    /// Per band and pair, `|z_2p|^2 + |z_2p+1|^2`, `(K, N, L/2)`.
    fn pair_norms(z: &Tensor) -> Result<Tensor> {
        let (k, n, l) = z.dims3()?;
        z.sqr()?.reshape((k, n, l / 2, 2))?.sum(3)
    }

    /// With the oscillators exact, a pure rotation (the learned field zero) keeps every pair's amplitude over 512
    /// frames at 5 Hz, where plain RK4 at one step a frame loses 95% of it; and with a learned field the turning
    /// frame's path (RK4 at 20 steps a frame), forwards and backwards, is the plain field's solved by dopri5 at
    /// tight tolerances.
    #[test]
    fn exact_oscillators_keep_fast_rotations() -> Result<()> {
        let ranges = [[0.25, 4.0], [4.0, 5.0]];
        let (mut model, z0) = dynamics(&ranges, true, true)?;
        let fps = 30.0;
        let amplitude = |model: &LatentOde| -> Result<Vec<f32>> {
            let zs = model.solve(&z0, 0, 512, fps)?;
            let ratio = (pair_norms(&zs.get(511)?)? / pair_norms(&z0)?)?;
            ratio.flatten_all()?.to_dtype(DType::F32)?.to_vec1()
        };
        for r in amplitude(&model)? {
            assert!((r - 1.0).abs() < 1e-9, "exact: {r}");
        }
        model.cfg.exact_oscillators = false;
        let lossy = amplitude(&model)?;
        // Band 1's second pair turns at 5 Hz: (|R(i w h)|^2)^511 with w h = 2 pi 5 / 30.
        assert!(lossy.iter().any(|&r| r < 0.01), "plain RK4: {lossy:?}");

        // The Hamiltonian field, and the free norm-preserving one (the fused op in the turning frame).
        for hamiltonian in [true, false] {
            let (mut model, z0) = dynamics(&ranges, false, hamiltonian)?;
            model.cfg.step = 1.0 / 600.0;
            let exact = model.solve(&z0, 5, 12, fps)?;
            (model.cfg.exact_oscillators, model.cfg.method) = (false, OdeMethod::Dopri5);
            (model.cfg.rtol, model.cfg.atol) = (1e-10, 1e-11);
            let plain = model.solve(&z0, 5, 12, fps)?;
            let d = (exact - &plain)?.abs()?.flatten_all()?.max(0)?.to_scalar::<f64>()?;
            assert!(d < 1e-7, "hamiltonian {hamiltonian}: turning frame against the plain solve: {d}");
            // The learned field moves the path off the pure rotation, so the agreement is not the rotation's.
            let osc = model.dynamics.rotation.as_ref().unwrap();
            let spans: Vec<f64> = (0..12).map(|i| (i as f64 - 5.0) / fps).collect();
            let z = z0.unsqueeze(0)?.broadcast_as((12, 2, 2, 4))?.contiguous()?;
            let off =
                (plain - z.matmul(&osc.flow(&spans)?)?)?.abs()?.flatten_all()?.max(0)?.to_scalar::<f64>()?;
            assert!(off > 1e-3, "hamiltonian {hamiltonian}: the learned field barely moves the path: {off}");
        }
        Ok(())
    }

    /// An anchored prediction is the decoded path shifted so that it passes through each band's last observed
    /// value: `x^j_c-1 + (μ^j_c+i - μ^j_c-1)` for the same latent draws; without the anchor it is the path.
    #[test]
    fn anchored_predictions_start_from_the_last_observed_frame() -> Result<()> {
        let dev = Device::Cpu;
        let spec = BandSpec::with_bands(2);
        let (d, c, h, s, fps) = (4, 6, 5, 3, 30.0);
        let x = ndarray::Array2::from_shape_fn((c, d), |(t, j)| (0.3 * t as f64 + j as f64).sin());
        let batch = BandBatch::from_windows(
            &[x.view(), x.slice(ndarray::s![..;-1, ..])],
            &spec,
            fps,
            DType::F64,
            &dev,
        )?;
        for anchored in [true, false] {
            let cfg =
                LatentOdeConfig { anchored_prediction: anchored, latent: 4, ..LatentOdeConfig::default() };
            let model = LatentOde::new(&cfg, &spec, d, ParamStore::new(4).var_builder(DType::F64, &dev))?;
            let pred = model.predict(&batch, h, s, &mut ElboCtx::eval(9))?.mean; // (B s, K, h, D)
            let mut ctx = ElboCtx::eval(9);
            let (mu, logvar) = model.encode(&batch.bands)?;
            let (z0, _) = model.sample(&mu, &logvar, s, &mut ctx)?;
            let path = model.decode(&model.solve(&z0, model.anchor(c), c + h, fps)?)?.mean; // (B s, K, c + h, D)
            let mut want = path.narrow(2, c, h)?;
            if anchored {
                let seen = repeat_each(&batch.bands.narrow(2, c - 1, 1)?, 0, s)?;
                want = want.broadcast_add(&(seen - path.narrow(2, c - 1, 1)?)?)?;
            }
            let diff = (pred - want)?.abs()?.max_all()?.to_scalar::<f64>()?;
            assert!(diff < 1e-12, "anchored {anchored}: {diff}");
        }
        Ok(())
    }

    /// A path through the state at a later frame passes through it there, and its earlier frames are where the
    /// flow from its first frame goes: solving forwards from frame 0 comes back to the state (to RK4's error).
    #[test]
    fn a_path_solved_backwards_and_forwards_passes_through_its_anchor() -> Result<()> {
        let dev = Device::Cpu;
        let spec = BandSpec::with_bands(2);
        // RK4 at 20 steps a frame: at one step a frame its error at 4 Hz is a few percent of the move.
        let cfg = LatentOdeConfig {
            latent_at_end: true,
            latent: 4,
            step: 1.0 / 600.0,
            ..LatentOdeConfig::default()
        };
        let model = LatentOde::new(&cfg, &spec, 3, ParamStore::new(5).var_builder(DType::F64, &dev))?;
        let z = ElboCtx::eval(2).rng.normal_tensor((2, 3, 4), DType::F64, &dev)?; // (K, N, L)
        let (anchor, frames, fps) = (5, 9, 30.0);
        assert_eq!(model.anchor(6), anchor);
        let path = model.solve(&z, anchor, frames, fps)?; // (T, K, N, L)
        assert_eq!(path.dims(), [frames, 2, 3, 4]);
        let gap = |a: &Tensor, b: &Tensor| -> Result<f64> { (a - b)?.abs()?.max_all()?.to_scalar::<f64>() };
        assert_eq!(gap(&path.get(anchor)?, &z)?, 0.0);
        let again = model.solve(&path.get(0)?, 0, frames, fps)?;
        let moved = gap(&path.get(0)?, &z)?;
        let err = gap(&again, &path)?;
        assert!(moved > 1e-3 && err < 1e-6 * moved, "moved {moved}, forwards again {err}");
        Ok(())
    }

    /// With `observed_fraction` below 1 the training posterior reads only the first frames: two windows that
    /// agree there get the same KL (and different reconstructions, as the whole window is scored); evaluation
    /// reads the whole window.
    #[test]
    fn extrapolation_training_encodes_only_the_observed_frames() -> Result<()> {
        let dev = Device::Cpu;
        let spec = BandSpec::with_bands(2);
        let (d, t) = (3, 8);
        let a = ndarray::Array2::from_shape_fn((t, d), |(i, j)| (0.4 * i as f64 + j as f64).sin());
        let mut b = a.clone();
        // frames 5 on: the bands of the first 4 (one box3 smoothing reaches one frame) stay the same
        b.slice_mut(ndarray::s![5.., ..]).mapv_inplace(|v| v + 0.7);
        let batch =
            |x: &ndarray::Array2<f64>| BandBatch::from_windows(&[x.view()], &spec, 30.0, DType::F64, &dev);
        let (ba, bb) = (batch(&a)?, batch(&b)?);
        let cfg = LatentOdeConfig { observed_fraction: 0.5, latent: 4, ..LatentOdeConfig::default() };
        let model = LatentOde::new(&cfg, &spec, d, ParamStore::new(4).var_builder(DType::F64, &dev))?;
        let terms = |batch: &BandBatch, train: bool| -> Result<(f64, f64)> {
            let mut ctx = ElboCtx { train, ..ElboCtx::eval(3) };
            let v = model.elbo(batch, &mut ctx)?.values()?;
            Ok((v.kl.iter().sum(), v.recon.iter().sum()))
        };
        let ((kl_a, rec_a), (kl_b, rec_b)) = (terms(&ba, true)?, terms(&bb, true)?);
        assert!((kl_a - kl_b).abs() < 1e-12, "training KL read the unobserved frames: {kl_a} vs {kl_b}");
        assert!((rec_a - rec_b).abs() > 1e-6, "the unobserved frames are scored");
        let ((kl_a, _), (kl_b, _)) = (terms(&ba, false)?, terms(&bb, false)?);
        assert!((kl_a - kl_b).abs() > 1e-9, "evaluation reads the whole window");
        Ok(())
    }

    /// Under the adjoint method the field's parameters get their gradients from `loss.backward()` alone, equal in
    /// f64 to those of backpropagation through the solver (to 1e-6 of their scale), for both fields; and every
    /// other parameter's gradient is the same under both methods.
    #[test]
    fn adjoint_gradients_reach_the_field() -> Result<()> {
        let dev = Device::Cpu;
        let spec = BandSpec::with_bands(2);
        let (d, t) = (3, 10);
        let x = ndarray::Array2::from_shape_fn((t, d), |(i, j)| (0.5 * i as f64 + j as f64).sin());
        let y = ndarray::Array2::from_shape_fn((t, d), |(i, j)| (0.3 * i as f64 - j as f64).cos());
        let batch = BandBatch::from_windows(&[x.view(), y.view()], &spec, 30.0, DType::F64, &dev)?;
        for hamiltonian in [true, false] {
            type Named = Vec<(String, Tensor)>;
            let grads = |adjoint: bool| -> Result<(Vec<Tensor>, Named)> {
                let cfg = LatentOdeConfig {
                    adjoint,
                    hamiltonian,
                    norm_preserving: false,
                    method: OdeMethod::Dopri5,
                    rtol: 1e-10,
                    atol: 1e-12,
                    latent: 4,
                    ode_hidden: 6,
                    ..LatentOdeConfig::default()
                };
                let store = ParamStore::new(4);
                let model = LatentOde::new(&cfg, &spec, d, store.var_builder(DType::F64, &dev))?;
                let mut ctx = ElboCtx { train: true, ..ElboCtx::eval(3) };
                let g = model.elbo(&batch, &mut ctx)?.loss(1.0)?.backward()?;
                let get = |p: &Tensor| {
                    g.get(p).cloned().ok_or_else(|| candle_core::Error::Msg("no gradient".into()))
                };
                let field = model.dynamics.params().iter().map(get).collect::<Result<Vec<_>>>()?;
                let all = store
                    .vars()
                    .into_iter()
                    .filter_map(|(n, v)| g.get(v.as_tensor()).map(|t| (n, t.clone())));
                Ok((field, all.collect()))
            };
            let ((direct_field, direct), (adjoint_field, adjoint)) = (grads(false)?, grads(true)?);
            assert!(!direct_field.is_empty() && direct_field.len() == adjoint_field.len());
            let names = |v: &[(String, Tensor)]| v.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>();
            assert_eq!(names(&direct), names(&adjoint), "the same parameters get gradients");
            let (direct, adjoint): (Vec<_>, Vec<_>) =
                (direct.into_iter().map(|p| p.1).collect(), adjoint.into_iter().map(|p| p.1).collect());
            for (a, b) in direct_field.iter().chain(&direct).zip(adjoint_field.iter().chain(&adjoint)) {
                let scale = a.abs()?.max_all()?.to_scalar::<f64>()?;
                let diff = (a - b)?.abs()?.max_all()?.to_scalar::<f64>()?;
                assert!(scale > 1e-4 && diff < 1e-6 * scale, "hamiltonian {hamiltonian}: {diff} of {scale}");
            }
        }
        Ok(())
    }

    /// With `hamiltonian` (the default), every band's path keeps the flow's energy, oscillators included (to the
    /// solver's tolerance) while the latents move; the free field changes it.
    #[test]
    fn the_hamiltonian_field_keeps_each_band_energy() -> Result<()> {
        let dev = Device::Cpu;
        let spec = BandSpec::with_bands(2);
        let cfg = LatentOdeConfig {
            method: OdeMethod::Dopri5,
            rtol: 1e-7,
            atol: 1e-9,
            ..LatentOdeConfig::default()
        };
        assert!(cfg.hamiltonian && !cfg.norm_preserving);
        let model = LatentOde::new(&cfg, &spec, 5, ParamStore::new(4).var_builder(DType::F64, &dev))?;
        let z0 = ElboCtx::eval(3).rng.normal_tensor((2, 3, cfg.latent), DType::F64, &dev)?;
        let zs = model.solve(&z0, 0, 60, 30.0)?; // (T, K, N, L)
        let energy = |t: usize| -> Result<Tensor> {
            Ok(model.dynamics.energy(&zs.get(t)?)?.expect("a Hamiltonian field has an energy"))
        };
        let (first, last) = (energy(0)?, energy(59)?);
        let drift = (&last - &first)?.abs()?.max_all()?.to_scalar::<f64>()?;
        let scale = first.abs()?.max_all()?.to_scalar::<f64>()?;
        assert!(drift < 1e-4 * scale, "energy drifted by {drift} (of {scale})");
        let moved = (zs.get(59)? - zs.get(0)?)?.abs()?.max_all()?.to_scalar::<f64>()?;
        assert!(moved > 0.1, "the latents should move ({moved})");
        let free = LatentOdeConfig { hamiltonian: false, ..cfg };
        let model = LatentOde::new(&free, &spec, 5, ParamStore::new(4).var_builder(DType::F64, &dev))?;
        assert!(model.dynamics.energy(&z0)?.is_none());
        let bad = LatentOdeConfig { norm_preserving: true, ..LatentOdeConfig::default() };
        assert!(bad.validate().unwrap_err().contains("norm_preserving"));
        Ok(())
    }

    /// With `norm_preserving`, every band's latent keeps its norm along the path (to the solver's tolerance);
    /// without it, the same field changes it.
    #[test]
    fn the_norm_preserving_field_keeps_each_latent_norm() -> Result<()> {
        let dev = Device::Cpu;
        let spec = BandSpec::with_bands(2);
        for preserve in [true, false] {
            let cfg = LatentOdeConfig {
                norm_preserving: preserve,
                hamiltonian: false,
                method: OdeMethod::Dopri5,
                rtol: 1e-7,
                atol: 1e-9,
                ..LatentOdeConfig::default()
            };
            let model = LatentOde::new(&cfg, &spec, 5, ParamStore::new(4).var_builder(DType::F64, &dev))?;
            let z0 = ElboCtx::eval(3).rng.normal_tensor((2, 3, cfg.latent), DType::F64, &dev)?;
            let zs = model.solve(&z0, 0, 60, 30.0)?; // (T, K, N, L)
            let norms = zs.sqr()?.sum(3)?.sqrt()?; // (T, K, N)
            let first = norms.get(0)?.unsqueeze(0)?;
            let rel =
                norms.broadcast_sub(&first)?.abs()?.broadcast_div(&first)?.max_all()?.to_scalar::<f64>()?;
            if preserve {
                assert!(rel < 1e-5, "norm drifted by {rel}");
            } else {
                assert!(rel > 1e-3, "the plain field should change the norm ({rel})");
            }
        }
        Ok(())
    }
}
