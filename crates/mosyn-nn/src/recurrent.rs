//! What the recurrent band models (VRNN, STORN) share: band-major layouts `(K, T, N, ·)` (bands first, so every
//! per-band map is one batched matmul, then time, then sequences), Gaussian heads, and the band and sequence
//! ELBO terms from per-frame Gaussians.

use crate::NnError;
use crate::autoregression::Autoregression;
use crate::correlation::NoiseCorrelation;
use candle_core::{DType, Result, Tensor};

use crate::{gaussian_head_log_density, gaussian_head_log_density_carry};
use mosyn_elbo::BandBatch;
use mosyn_elbo::BandGaussians;
use mosyn_elbo::ElboTerms;
use mosyn_elbo::SeededRng;
use mosyn_elbo::gaussian::{floored_variance, log_density};

/// `x` (`(B, ...)`) with each window repeated `s` times in place (window-major: `a, a, b, b` for `s = 2`).
pub fn repeat_windows(x: &Tensor, s: usize) -> Result<Tensor> {
    if s == 1 {
        return Ok(x.clone());
    }
    let mut dims = x.dims().to_vec();
    let mut expanded = dims.clone();
    expanded.insert(1, s);
    let y = x.unsqueeze(1)?.broadcast_as(expanded)?;
    dims[0] *= s;
    y.contiguous()?.reshape(dims)
}

/// The bands of a batch band-major, each window `s` times: `(K, T, B s, D)`.
pub fn band_major(batch: &BandBatch, s: usize) -> Result<Tensor> {
    repeat_windows(&batch.bands, s)?.permute((1, 2, 0, 3))?.contiguous()
}

/// `x_{t-1}` for every frame of `x` (`(K, T, N, D)`), zeros before the first: `(K, T, N, D)`.
pub fn previous_frames(x: &Tensor) -> Result<Tensor> {
    let (k, t, n, d) = x.dims4()?;
    let zero = Tensor::zeros((k, 1, n, d), x.dtype(), x.device())?;
    if t == 1 {
        return Ok(zero);
    }
    Tensor::cat(&[&zero, &x.narrow(1, 0, t - 1)?], 1)
}

/// `x_{t-1} - x_{t-2}` for every frame of `x` (`(K, T, N, D)`), zeros for the first two: `(K, T, N, D)`.
pub fn previous_changes(x: &Tensor) -> Result<Tensor> {
    let (k, t, n, d) = x.dims4()?;
    let zeros = Tensor::zeros((k, t.min(2), n, d), x.dtype(), x.device())?;
    if t <= 2 {
        return Ok(zeros);
    }
    Tensor::cat(&[&zeros, &(x.narrow(1, 1, t - 2)? - x.narrow(1, 0, t - 2)?)?], 1)
}

/// A residual decoder's offset: `c ⊙ x_{t-1}` per band and dimension, `c` = 1 for the base band and 0 for the
/// textures (zero-mean signals that change sign from frame to frame are predicted outright; with one band the
/// base is the motion itself), plus, when learned, a weight `w` (`(K, 1, D)`, from 0) that lets the base band
/// revert towards the mean (`c < 1`) and the textures carry their last value over (`c > 0`). With a velocity
/// carry, also `a ⊙ (x_{t-1} - x_{t-2})` (`a` learned, `(K, 1, D)`, from 0): the mean continues the last change,
/// so that what a draw adds moves the velocity, not the pose, and a sample's frame-to-frame changes are as
/// smooth as the data's. With an autoregression of `P` lags instead ([`Autoregression`]), the mean starts
/// from `sum_i φ_i ⊙ x_{t-i}`, stationary, the least-squares fit to the training windows
/// ([`fit_carry_autoregression`], not trained): it continues a motion and brakes it as the data's last frames
/// do, and a sample fed back through it cannot run away.
#[derive(Debug, Clone)]
pub struct Carry {
    /// `[band is the base]`, `(K, 1, D)`.
    base: Tensor,
    w: Option<Tensor>,
    /// The velocity carry `a`, `(K, 1, D)`.
    velocity: Option<Tensor>,
    /// The autoregression that replaces `c` and `a`.
    ar: Option<Autoregression>,
    /// The base band's largest coefficient, `(K, 1, D)` (the textures' unbounded), when bounded.
    limit: Option<Tensor>,
    /// With an autoregression: the bound `s` (`(K, 1, D)`) of the level the head's means set
    /// ([`Carry::with_level`]), how many of each band's RMS values it is, and how the head's mean reaches it.
    level: Option<(Tensor, f64, LevelForm)>,
}

/// How a head's mean `m` sets the level bounded by `s` ([`Carry::with_level`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LevelForm {
    /// `s ⊙ tanh(m)`: the head's mean is the level as a share of its bound, in every band's own units. What
    /// the head must learn is then of one scale in every band and dimension, and a network's first outputs,
    /// about 1 in size, start inside the bound.
    Share,
    /// `s ⊙ tanh(m / s)` (runs trained with `level` before `level_bound`): the head's mean is the level itself
    /// until it nears the bound. Where a band's RMS value is small (the finest texture of a smooth joint: `s`
    /// about 0.02 in normalised units) a network's first outputs lie far beyond the bound, the tanh is
    /// saturated and passes no gradient, and the mean stays at the bound for good.
    Ratio,
}

/// Checks a residual decoder's carry fields as a model's config names them (`autoregression`, `level_bound`,
/// `level`; `model` prefixes the message): at most 64 lags, an autoregression only with `residual`, the levels
/// finite and not negative, `level_bound` only with an autoregression and not with `level`, its earlier form.
pub fn check_carry_fields(
    model: &str,
    residual: bool,
    autoregression: usize,
    level_bound: f64,
    level: f64,
    innovation_lags: usize,
) -> std::result::Result<(), String> {
    if autoregression > 64 {
        return Err(format!("{model}: autoregression must be 64 lags or fewer, got {autoregression}"));
    }
    if innovation_lags > 16 {
        return Err(format!("{model}: innovation_lags must be 16 or fewer, got {innovation_lags}"));
    }
    if autoregression > 0 && !residual {
        return Err(format!("{model}: autoregression needs residual"));
    }
    mosyn_elbo::check_non_negative(model, &[("level_bound", level_bound), ("level", level)])?;
    if level_bound > 0.0 && level > 0.0 {
        return Err(format!("{model}: level_bound and level (its earlier form) exclude each other"));
    }
    if level_bound > 0.0 && autoregression == 0 {
        return Err(format!("{model}: level_bound needs autoregression"));
    }
    Ok(())
}

/// The innovations factor's lags a model of `bands` bands uses for its config's `innovation_lags`: those lags
/// with bands, none with one. The factor undoes the smoothing that makes a base band's innovations smooth; a lone
/// band is the motion itself, whose innovations are nearly white (with the factor the one-band VRNN's long draws
/// bent limbs past the data's range in 29-48% of their last frames).
pub fn innovation_lags_for(bands: usize, innovation_lags: usize) -> usize {
    if bands > 1 { innovation_lags } else { 0 }
}

impl Carry {
    /// The carry of `k` bands of `d` dimensions (`learned`: with the weight `carry`, zeros at first; `velocity`:
    /// with the velocity carry `velocity`, zeros at first; `autoregression` > 0: instead of both, an
    /// [`Autoregression`] of that many lags, `autoregression`).
    pub fn new(
        k: usize,
        d: usize,
        learned: bool,
        velocity: bool,
        autoregression: usize,
        vb: candle_nn::VarBuilder<'_>,
    ) -> Result<Self> {
        if autoregression > 0 {
            let base = Tensor::zeros((k, 1, d), vb.dtype(), vb.device())?;
            let ar = Some(Autoregression::new(k, autoregression, d, vb)?);
            return Ok(Carry { base, w: None, velocity: None, ar, limit: None, level: None });
        }
        let zeros = |name| vb.get_with_hints((k, 1, d), name, candle_nn::Init::Const(0.0));
        let w = learned.then(|| zeros("carry")).transpose()?;
        let velocity = velocity.then(|| zeros("velocity")).transpose()?;
        let base: Vec<f64> = (0..k * d).map(|i| if i < d { 1.0 } else { 0.0 }).collect();
        let base = Tensor::from_vec(base, (k, 1, d), vb.device())?.to_dtype(vb.dtype())?;
        Ok(Carry { base, w, velocity, ar: None, limit: None, level: None })
    }

    /// This carry's autoregression with a second factor of `q` lags on the base band's innovations
    /// ([`Autoregression::with_innovations`]); as it is for `q` = 0 or without an autoregression.
    pub fn with_innovations(self, q: usize, vb: candle_nn::VarBuilder<'_>) -> Result<Self> {
        match self.ar {
            Some(ar) if q > 0 => Ok(Carry { ar: Some(ar.with_innovations(q, vb)?), ..self }),
            ar => Ok(Carry { ar, ..self }),
        }
    }

    /// This carry with its autoregression's heads setting a level instead of adding to the mean (`rms` > 0 and
    /// an autoregression; otherwise as it is): the mean of frame `t` is `sum_i φ_i ⊙ x_{t-i} + (1 - sum_i φ_i) ⊙
    /// s ⊙ tanh(m_t)` ([`LevelForm::Share`]; `s ⊙ tanh(m_t / s)` for [`LevelForm::Ratio`]), `m_t` the head's
    /// mean, so a constant head output is the level the frames settle at (the filter's gain at zero frequency
    /// is 1) and no level lies beyond `s`. The bound `s` is the tensor
    /// `level_scale` (`(K, 1, D)`, not trained), `rms` times each band's RMS value per dimension over the training
    /// windows the autoregression is fitted to ([`fit_carry_autoregression`]; `rms` before it). Without it the
    /// head's mean is added to the autoregression, and what it adds frame after frame is integrated by a filter
    /// whose roots are near 1: samples spread and fall.
    pub fn with_level(self, rms: f64, form: LevelForm, vb: candle_nn::VarBuilder<'_>) -> Result<Self> {
        if rms <= 0.0 || self.ar.is_none() {
            return Ok(self);
        }
        let (k, _, d) = self.base.dims3()?;
        let s = vb.get_with_hints((k, 1, d), "level_scale", candle_nn::Init::Const(rms))?;
        Ok(Carry { level: Some((s, rms, form)), ..self })
    }

    /// A head's raw output (`(K, N, 2D)` or `(K, T, N, 2D)`) as the residual decoder adds it to its offset: as it
    /// is, or with a level ([`Carry::with_level`]) its means mapped to `(1 - sum_i φ_i) ⊙ s ⊙ tanh(m)` (or
    /// `tanh(m / s)`, [`LevelForm::Ratio`]).
    pub fn head(&self, raw: &Tensor) -> Result<Tensor> {
        let (Some((s, _, form)), Some(ar)) = (&self.level, &self.ar) else { return Ok(raw.clone()) };
        let axis = raw.rank() - 1;
        let d = raw.dim(axis)? / 2;
        let gain = ar.level_gain()?; // (K, 1, D)
        let s = s.detach();
        let (gain, s) = if raw.rank() == 4 { (gain.unsqueeze(1)?, s.unsqueeze(1)?) } else { (gain, s) };
        let m = raw.narrow(axis, 0, d)?;
        let share = match form {
            LevelForm::Share => m.tanh()?,
            LevelForm::Ratio => m.broadcast_div(&s)?.tanh()?,
        };
        let level = share.broadcast_mul(&s)?.broadcast_mul(&gain)?;
        Tensor::cat(&[&level, &raw.narrow(axis, d, d)?], axis)
    }

    /// Whether the means also continue the last change.
    pub fn has_velocity(&self) -> bool {
        self.velocity.is_some()
    }

    /// The velocity carry `a`, `(K, 1, D)` (`None`: none).
    pub fn velocity(&self) -> Option<&Tensor> {
        self.velocity.as_ref()
    }

    /// The autoregression (`None`: none).
    pub fn autoregression(&self) -> Option<&Autoregression> {
        self.ar.as_ref()
    }

    /// How many frames before the previous one the offset reads: the autoregression's lags less one, 1 for a
    /// velocity carry, else 0.
    pub fn history(&self) -> usize {
        match (&self.ar, &self.velocity) {
            (Some(ar), _) => ar.lags() - 1,
            (None, Some(_)) => 1,
            (None, None) => 0,
        }
    }

    /// How many innovations of the frames before the autoregression's innovations factor reads (0: none;
    /// [`Autoregression::with_innovations`]).
    pub fn innovation_lags(&self) -> usize {
        self.ar.as_ref().map_or(0, Autoregression::innovation_lags)
    }

    /// What the innovations factor adds to the offset, from the innovations of the frames before (the latest
    /// first, each `(K, N, D)`; [`Autoregression::predict_innovations`]); `None` without one or with none
    /// given.
    pub fn innovation_offset(&self, innovations: &[Tensor]) -> Result<Option<Tensor>> {
        match &self.ar {
            Some(ar) => ar.predict_innovations(innovations),
            None => Ok(None),
        }
    }

    /// Whether the fused ops can score this carry: not an autoregression.
    pub fn fusable(&self) -> bool {
        self.ar.is_none()
    }

    /// The coefficients as the fused ops take them: `c` (`(K, 1, D)`), then `a` when there is a velocity carry
    /// (`(K, 1, 2D)`). Only for a [`Carry::fusable`] carry.
    pub fn packed(&self) -> Result<Tensor> {
        let c = self.coefficients()?;
        match &self.velocity {
            Some(a) => Tensor::cat(&[&c, a], 2),
            None => Ok(c),
        }
    }

    /// This carry with the base band's coefficients at most `limit` (`None`: as learned), for generation
    /// ([`crate::ElboCtx::carry_limit`]); the textures' are kept.
    pub fn limited(&self, limit: Option<f64>) -> Result<Carry> {
        let Some(l) = limit else { return Ok(self.clone()) };
        let (k, _, d) = self.base.dims3()?;
        let v: Vec<f64> = (0..k * d).map(|i| if i < d { l } else { f64::MAX }).collect();
        let limit = Tensor::from_vec(v, (k, 1, d), self.base.device())?.to_dtype(self.base.dtype())?;
        Ok(Carry { limit: Some(limit), ..self.clone() })
    }

    /// The coefficients `c`, `(K, 1, D)`; with a limit ([`Carry::limited`]), the base band's are
    /// `min(c, limit)`.
    pub fn coefficients(&self) -> Result<Tensor> {
        let c = match &self.w {
            Some(w) => (&self.base + w)?,
            None => self.base.clone(),
        };
        match &self.limit {
            Some(l) => c.minimum(l),
            None => Ok(c),
        }
    }

    /// What the means of the Gaussians of `bands` (`(K, T, N, D)`, teacher forcing) start from, for the fused
    /// op: only for a [`Carry::fusable`] carry.
    pub fn for_bands(&self, bands: &Tensor) -> Result<Offset> {
        Ok(Offset::Carry { c: self.packed()?, bands: bands.clone() })
    }

    /// The offset after previous frame `x` (`(K, N, D)`, or `(K, T, N, D)` without an autoregression) and the
    /// frames `before` it (each of that shape, the latest first; a velocity carry reads one, an autoregression
    /// up to its lags less one, and repeats the earliest it is given for the rest), of the same shape.
    pub fn offset(&self, x: &Tensor, before: &[Tensor]) -> Result<Tensor> {
        if let Some(ar) = &self.ar {
            let lags: Vec<Tensor> = (0..ar.lags())
                .map(|i| {
                    if i == 0 { x.clone() } else { before.get(i - 1).or(before.last()).unwrap_or(x).clone() }
                })
                .collect();
            return ar.predict(&lags);
        }
        let shaped = |c: Tensor| if x.rank() == 4 { c.unsqueeze(1) } else { Ok(c) };
        let o = x.broadcast_mul(&shaped(self.coefficients()?)?)?;
        match (&self.velocity, before.first()) {
            (Some(a), Some(b)) => o + (x - b)?.broadcast_mul(&shaped(a.clone())?)?,
            _ => Ok(o),
        }
    }

    /// The offsets of every frame (`(K, T, N, D)`) in teacher forcing: from its previous frame in `frames` and
    /// that frame's change in `data` (training: the frames fed, then the data; fed noise perturbs the pose
    /// carried over, not the change); an autoregression reads its lags from `data`
    /// ([`Autoregression::teacher_lags`]).
    pub fn offset_frames(&self, frames: &Tensor, data: &Tensor) -> Result<Tensor> {
        if let Some(ar) = &self.ar {
            return ar.teacher_offset(data);
        }
        let o = previous_frames(frames)?.broadcast_mul(&self.coefficients()?.unsqueeze(1)?)?;
        match &self.velocity {
            Some(a) => o + previous_changes(data)?.broadcast_mul(&a.unsqueeze(1)?)?,
            None => Ok(o),
        }
    }
}

/// Fits an autoregressive carry to `batch` (training windows, [`Autoregression::fit`]): the tensor `name` of
/// `store`, then its innovations' factor `innovation_autoregression` beside it where it has one
/// ([`Autoregression::fit_innovations`]) and its level's bound `level_scale` ([`Carry::with_level`]). Does
/// nothing for another carry.
pub fn fit_carry_autoregression(
    carry: Option<&Carry>,
    batch: &BandBatch,
    store: &mosyn_elbo::ParamStore,
    name: &str,
) -> Result<()> {
    let (Some(c), Some(var)) = (carry, store.get(name)) else { return Ok(()) };
    let Some(ar) = c.autoregression() else { return Ok(()) };
    let bands = band_major(batch, 1)?;
    var.set(&ar.fit(&bands)?)?;
    if let (Some(theta), Some(inner)) =
        (ar.fit_innovations(&bands)?, store.get(&name.replace("autoregression", "innovation_autoregression")))
    {
        inner.set(&theta)?;
    }
    let (Some((_, rms, _)), Some(scale)) =
        (&c.level, store.get(&name.replace("autoregression", "level_scale")))
    else {
        return Ok(());
    };
    let (k, _, _, d) = bands.dims4()?;
    let band_rms = bands.sqr()?.mean((1, 2))?.sqrt()?.reshape((k, 1, d))?;
    scale.set(&band_rms.affine(*rms, 0.0)?.maximum(1e-3)?.to_dtype(scale.dtype())?)
}

/// A Gaussian head's output `(..., 2 W)` as the mean (first half) and floored variance (softplus of the second
/// half, plus `floor`), each `(..., W)`.
pub fn gaussian_head(raw: &Tensor, floor: f64) -> Result<(Tensor, Tensor)> {
    let axis = raw.rank() - 1;
    let w = raw.dims()[axis] / 2;
    Ok((raw.narrow(axis, 0, w)?, floored_variance(&raw.narrow(axis, w, w)?, floor)?))
}

/// The per-band scales of [`noisy_frames`] for `k` bands: `base` for the base band (band 0, the motion itself
/// with one band), `texture` for the texture bands (`None`: `base` too).
pub fn noise_scales(k: usize, base: f64, texture: Option<f64>) -> Vec<f64> {
    (0..k).map(|j| if j == 0 { base } else { texture.unwrap_or(base) }).collect()
}

/// Training frames fed to a model in place of its previous frames: `xs` (`(K, T, N, D)`) plus Gaussian noise of
/// `scales[j]` times band `j`'s RMS frame-to-frame change over the batch, per dimension (`scales`: `K` values, see
/// [`noise_scales`]); `(K, T, N, D)`, detached. Ancestral sampling feeds back the model's own draws, which teacher
/// forcing never shows it; trained on these, a recurrence and a residual carry learn to pull a perturbed frame
/// back instead of integrating it.
pub fn noisy_frames(xs: &Tensor, scales: &[f64], rng: &mut SeededRng) -> Result<Tensor> {
    let t = xs.dim(1)?;
    data_and_noisy_frames(xs, scales, rng)?.narrow(1, t, t)
}

/// `(K, 2T, N, D)`: per band the data `xs` (`(K, T, N, D)`), then its [`noisy_frames`] (the same draws): the
/// data of a fused training op whose model is fed other previous frames than the data. Built in one pass (the
/// candle ops it replaces cost a VRNN training step 10%). `scales` holds `K` values.
pub fn data_and_noisy_frames(xs: &Tensor, scales: &[f64], rng: &mut SeededRng) -> Result<Tensor> {
    fn build<T: candle_core::WithDType>(
        x: &[T],
        (k, t, n, d): (usize, usize, usize, usize),
        scales: &[f64],
        rng: &mut SeededRng,
    ) -> Vec<T> {
        let band = t * n * d;
        let mut out = Vec::with_capacity(2 * x.len());
        let mut sd = vec![0.0f64; d];
        for (xb, &scale) in x.chunks_exact(band).take(k).zip(scales) {
            sd.iter_mut().for_each(|v| *v = 0.0);
            for (prev, cur) in xb.chunks_exact(d).zip(xb[n * d..].chunks_exact(d)) {
                for ((v, a), b) in sd.iter_mut().zip(prev).zip(cur) {
                    let e = b.to_f64() - a.to_f64();
                    *v += e * e;
                }
            }
            let rows = ((t.max(2) - 1) * n) as f64;
            sd.iter_mut().for_each(|v| *v = scale * (*v / rows).sqrt());
            out.extend_from_slice(xb);
            for row in xb.chunks_exact(d) {
                out.extend(row.iter().zip(&sd).map(|(v, s)| T::from_f64(v.to_f64() + s * rng.normal())));
            }
        }
        out
    }
    let (k, t, n, d) = xs.dims4()?;
    if scales.len() != k {
        return Err(NnError::shape("noisy frames", format!("{} noise scales for {k} bands", scales.len())));
    }
    let xs = xs.detach().contiguous()?;
    let flat = xs.flatten_all()?;
    let out = match xs.dtype() {
        DType::F32 => Tensor::from_vec(
            build(&flat.to_vec1::<f32>()?, (k, t, n, d), scales, rng),
            (k, 2 * t, n, d),
            xs.device(),
        )?,
        DType::F64 => Tensor::from_vec(
            build(&flat.to_vec1::<f64>()?, (k, t, n, d), scales, rng),
            (k, 2 * t, n, d),
            xs.device(),
        )?,
        other => return Err(NnError::dtype("noisy frames", other)),
    };
    Ok(out)
}

/// What a residual decoder's means start from.
#[derive(Debug, Clone)]
pub enum Offset {
    /// The offsets themselves, `(K, T, N, D)` (generation: each frame's carried previous draw).
    Frames(Tensor),
    /// The carry `c` (`(K, 1, D)`, see [`Carry`]; `(K, 1, 2D)` with the velocity carry after it) of the previous
    /// frame of `bands` (`(K, T, N, D)`, the data these Gaussians are of); scored by one fused op
    /// ([`gaussian_head_log_density_carry`]).
    Carry {
        /// The coefficients ([`Carry::packed`]).
        c: Tensor,
        /// The data.
        bands: Tensor,
    },
}

/// Per-frame Gaussians of every band, band-major, as the decoder heads' raw output `(K, T, N, 2D)`: means, then
/// raw variances (see [`gaussian_head`]), and for residual decoders what the means start from.
#[derive(Debug, Clone)]
pub struct FrameGaussians {
    /// The heads' output.
    pub raw: Tensor,
    /// The variance floor.
    pub floor: f64,
    /// Added to the heads' means (a residual decoder: the head predicts the change); `None` otherwise.
    pub offset: Option<Offset>,
    /// The base band's (band 0's) noise correlated across its channels ([`NoiseCorrelation`]); `None`:
    /// independent, the heads' diagonal Gaussians.
    pub correlation: Option<NoiseCorrelation>,
}

impl FrameGaussians {
    /// The Gaussians of a decoder's raw output `raw` (`(K, T, N, 2D)`) for the data `xs` (`(K, T, N, D)`): with a
    /// carry, residual on the previous frames of `fed` (the frames the model was fed, see [`noisy_frames`]) or,
    /// without `fed`, of the data.
    pub fn residual(
        raw: Tensor,
        floor: f64,
        carry: Option<&Carry>,
        xs: &Tensor,
        fed: Option<&Tensor>,
    ) -> Result<Self> {
        let (raw, offset) = match (carry, fed) {
            (Some(c), None) if c.fusable() => (raw, Some(c.for_bands(xs)?)),
            // The carry of the fed frames (or, with several lags, of the data), added to the heads' means (the
            // scored frames are still the data).
            (Some(c), fed) => (offset_means(&c.head(&raw)?, &c.offset_frames(fed.unwrap_or(xs), xs)?)?, None),
            (None, _) => (raw, None),
        };
        Ok(FrameGaussians { raw, floor, offset, correlation: None })
    }

    /// These Gaussians with the base band's noise correlated by `correlation` (`None`: independent).
    pub fn correlated(self, correlation: Option<NoiseCorrelation>) -> Self {
        FrameGaussians { correlation, ..self }
    }

    /// Means and variances, each `(K, T, N, D)`.
    pub fn mean_var(&self) -> Result<(Tensor, Tensor)> {
        let (mean, var) = gaussian_head(&self.raw, self.floor)?;
        match &self.offset {
            Some(Offset::Frames(o)) => Ok(((mean + o)?, var)),
            Some(Offset::Carry { c, bands }) => {
                let d = bands.dim(3)?;
                let coef = |i: usize| c.narrow(2, i * d, d)?.unsqueeze(1);
                let mut mean = (mean + previous_frames(bands)?.broadcast_mul(&coef(0)?)?)?;
                if c.dim(2)? == 2 * d {
                    mean = (mean + previous_changes(bands)?.broadcast_mul(&coef(1)?)?)?;
                }
                Ok((mean, var))
            }
            None => Ok((mean, var)),
        }
    }

    /// Per band, `log p(x^j)` summed over frames and dims, mean over sequences (`bands` `(K, T, N, D)`); one
    /// fused op ([`gaussian_head_log_density`], or [`gaussian_head_log_density_carry`] for a carry).
    pub fn band_recon(&self, bands: &Tensor) -> Result<Vec<Tensor>> {
        let (k, t, n, w) = self.raw.dims4()?;
        let raw = self.raw.reshape((k, t * n, w))?;
        let rows = |x: &Tensor| x.reshape((k, t * n, w / 2));
        let ll = match &self.offset {
            Some(Offset::Carry { c, .. }) => {
                gaussian_head_log_density_carry(&raw, &rows(bands)?, c, n, self.floor)?
            }
            Some(Offset::Frames(o)) => gaussian_head_log_density(&raw, &rows(&(bands - o)?)?, self.floor)?,
            None => gaussian_head_log_density(&raw, &rows(bands)?, self.floor)?,
        };
        let ll = ll.affine(1.0 / n as f64, 0.0)?; // (K)
        let mut out: Vec<Tensor> = (0..k).map(|j| ll.get(j)).collect::<Result<_>>()?;
        if let Some(c) = &self.correlation {
            // Band 0's frames are N(mean, S R S): the diagonal Gaussian's log-density plus the correlation's
            // change, from the standardised residuals.
            let (mean, var) = self.mean_var()?;
            let e = ((bands.get(0)? - mean.get(0)?)? / var.get(0)?.sqrt()?)?;
            let change = c.log_density_change(&e)?.sum_all()?.affine(1.0 / n as f64, 0.0)?;
            out[0] = (&out[0] + change)?;
        }
        Ok(out)
    }

    /// Per sequence, `log p(x)` of the windows `x` (`(T, N, D)`) under Eq. 4 (means and variances add over
    /// bands): `(N)`.
    pub fn sequence_log_density(&self, x: &Tensor) -> Result<Tensor> {
        let (mean, var) = self.mean_var()?;
        let Some(c) = &self.correlation else {
            return log_density(x, &mean.sum(0)?, &var.sum(0)?)?.sum((0, 2));
        };
        // The base band correlated: a full Gaussian per frame, its covariance `S R S` plus the other bands'
        // variances.
        let (k, t, n, d) = var.dims4()?;
        let rows = |v: &Tensor| v.reshape((t * n, d));
        let rest = match k {
            1 => var.get(0)?.zeros_like()?,
            _ => var.narrow(0, 1, k - 1)?.sum(0)?,
        };
        let ll =
            c.combined_log_density(&rows(x)?, &rows(&mean.sum(0)?)?, &rows(&var.get(0)?)?, &rows(&rest)?)?;
        ll.reshape((t, n))?.sum(0)
    }

    /// As [`BandGaussians`] (`(N, K, T, D)`).
    pub fn into_band_gaussians(self) -> Result<BandGaussians> {
        let (mean, var) = self.mean_var()?;
        Ok(BandGaussians {
            mean: mean.permute((2, 0, 1, 3))?.contiguous()?,
            var: var.permute((2, 0, 1, 3))?.contiguous()?,
            draws: None,
        })
    }
}

/// Ancestral sampling's record, frame by frame: each decoder head's raw output and, for a residual decoder, the
/// offset its draw was added to.
#[derive(Debug)]
pub struct Ancestral {
    raws: Vec<Tensor>,
    offsets: Vec<Tensor>,
    draws: Vec<Tensor>,
    floor: f64,
    carry: Option<Carry>,
    /// The frames before the next push's previous frame that are frames of the sequence, the latest last, at
    /// most [`Carry::history`] of them.
    history: Vec<Tensor>,
    /// Whether the next push's previous frame is a frame of the sequence (not the zeros generation starts from).
    started: bool,
    /// Feed back the texture bands' means, not draws ([`crate::ElboCtx::texture_means`]).
    texture_means: bool,
    /// With an innovations factor ([`Carry::innovation_lags`]): the innovations of the frames drawn so far, what
    /// the motion's recursion left of each (the latest last, at most that many). None at the start: the first
    /// frame of a draw from nothing has no past, and the innovations of observed frames are not continued (below,
    /// [`Ancestral::continuing`]).
    innovations: Vec<Tensor>,
    /// The base band's noise correlation ([`FrameGaussians::correlation`]); `None`: independent.
    correlation: Option<NoiseCorrelation>,
    /// The largest variance of each band's and dimension's draws (`(K, 1, D)`, [`variance_cap`]); `None`: the
    /// heads' variances as they are.
    cap: Option<Tensor>,
}

impl Ancestral {
    /// Room for `frames` frames of heads with variance floor `floor`, residual with `carry`, its base band's
    /// coefficients at most `limit` ([`crate::ElboCtx::carry_limit`]).
    pub fn new(frames: usize, floor: f64, carry: Option<&Carry>, limit: Option<f64>) -> Result<Self> {
        let (raws, offsets, draws) =
            (Vec::with_capacity(frames), Vec::with_capacity(frames), Vec::with_capacity(frames));
        let carry = carry.map(|c| c.limited(limit)).transpose()?;
        Ok(Ancestral {
            raws,
            offsets,
            draws,
            floor,
            carry,
            history: Vec::new(),
            started: false,
            texture_means: false,
            innovations: Vec::new(),
            correlation: None,
            cap: None,
        })
    }

    /// This record drawing each band's and dimension's noise with at most the variance `cap` (`(K, 1, D)`,
    /// [`variance_cap`]; `None`: the heads' variances as they are).
    pub fn capped(self, cap: Option<Tensor>) -> Self {
        Ancestral { cap, ..self }
    }

    /// This record drawing the base band's noise correlated by `correlation` (`None`: independent).
    pub fn correlated(self, correlation: Option<NoiseCorrelation>) -> Self {
        Ancestral { correlation, ..self }
    }

    /// The most frames before the previous one that the carry reads.
    fn lags(&self) -> usize {
        self.carry.as_ref().map_or(0, Carry::history)
    }

    /// This record feeding back the texture bands' means instead of draws when `means` is set
    /// ([`crate::ElboCtx::texture_means`]); the base band (band 0) is drawn either way.
    pub fn texture_means(self, means: bool) -> Self {
        Ancestral { texture_means: means, ..self }
    }

    /// This record continuing observed frames: the first push's previous frame is the last observed one, and
    /// `before` (each `(K, N, D)`, the latest last; empty for one observed frame) the ones before it. Without
    /// this, generation starts from zeros that are not a frame, and a velocity carry from no change, as in
    /// training. An innovations factor starts from none: the observed frames' bands end at the decomposition's
    /// boundary, where a base band is not smoothed as inside a take, and what the motion's recursion leaves of
    /// its last frames is not an innovation the factor should continue (continued, the banded VRNN's mean
    /// prediction at 80 ms was 0.41 against 0.32).
    pub fn continuing(self, before: Vec<Tensor>) -> Self {
        let keep = before.len().saturating_sub(self.lags());
        Ancestral { history: before[keep..].to_vec(), started: true, ..self }
    }

    /// [`Ancestral::continuing`] the observed frames `xs` (`(K, T, N, D)`), or as is for `None` (generation
    /// from nothing).
    pub fn observed(self, xs: Option<&Tensor>) -> Result<Self> {
        let Some(xs) = xs else { return Ok(self) };
        let t = xs.dim(1)?;
        let first = t.saturating_sub(1 + self.lags().max(1));
        let before =
            (first..t.saturating_sub(1)).map(|f| xs.narrow(1, f, 1)?.squeeze(1)).collect::<Result<_>>()?;
        Ok(self.continuing(before))
    }

    /// Records one frame's head output `raw` (`(K, N, 2D)`) after frame `x_prev` (`(K, N, D)`) and returns the
    /// frame to feed back: a draw from the head (plus the carried previous frame and its changes when residual).
    pub fn push(&mut self, raw: Tensor, x_prev: &Tensor, rng: &mut SeededRng) -> Result<Tensor> {
        let raw = match &self.carry {
            Some(c) => c.head(&raw)?,
            None => raw,
        };
        // One draw from the heads' Gaussians, the base band's noise correlated where there is a correlation, the
        // textures at their means when asked.
        let (mean, mut var) = gaussian_head(&raw, self.floor)?;
        if let Some(cap) = &self.cap {
            var = var.broadcast_minimum(cap)?;
        }
        let mut eps = rng.normal_tensor(mean.shape(), mean.dtype(), mean.device())?;
        let k = eps.dim(0)?;
        if let Some(c) = &self.correlation {
            let base = c.correlate(&eps.narrow(0, 0, 1)?)?;
            eps = if k > 1 { Tensor::cat(&[&base, &eps.narrow(0, 1, k - 1)?], 0)? } else { base };
        }
        let mut x = (&mean + (var.sqrt()? * eps)?)?;
        if self.texture_means && k > 1 {
            x = Tensor::cat(&[&x.narrow(0, 0, 1)?, &mean.narrow(0, 1, k - 1)?], 0)?;
        }
        if let Some(c) = &self.carry {
            let before: Vec<Tensor> = self.history.iter().rev().cloned().collect();
            let motion = c.offset(x_prev, &before)?.detach();
            let past: Vec<Tensor> = self.innovations.iter().rev().cloned().collect();
            let o = match c.innovation_offset(&past)? {
                Some(i) => (&motion + i.detach())?,
                None => motion.clone(),
            };
            x = (x + &o)?;
            let q = c.innovation_lags();
            if q > 0 {
                let u = if self.started { (&x - &motion)? } else { x.zeros_like()? };
                self.innovations.push(u);
                if self.innovations.len() > q {
                    self.innovations.remove(0);
                }
            }
            self.offsets.push(o);
            if self.started && c.history() > 0 {
                self.history.push(x_prev.clone());
                if self.history.len() > c.history() {
                    self.history.remove(0);
                }
            }
            self.started = true;
        }
        self.raws.push(raw);
        self.draws.push(x.clone());
        Ok(x)
    }

    /// The frames' Gaussians with the draws that were fed back (the ancestral sample).
    pub fn finish(self) -> Result<BandGaussians> {
        let offset =
            if self.carry.is_some() { Some(Offset::Frames(Tensor::stack(&self.offsets, 1)?)) } else { None };
        let g = FrameGaussians {
            raw: Tensor::stack(&self.raws, 1)?,
            floor: self.floor,
            offset,
            correlation: self.correlation,
        };
        // (K, N, D) per frame -> (N, K, F, D).
        let draws = Tensor::stack(&self.draws, 2)?.permute((1, 0, 2, 3))?.contiguous()?;
        let g = g.into_band_gaussians()?;
        // The variances the draws were drawn with.
        let var = match &self.cap {
            Some(cap) => g.var.broadcast_minimum(&cap.unsqueeze(0)?)?,
            None => g.var,
        };
        Ok(BandGaussians { draws: Some(draws), var, ..g })
    }
}

/// Per band, an elementwise KL `(K, T, N, Z)` summed over frames and latents, mean over sequences.
pub fn band_kl(kl: &Tensor) -> Result<Vec<Tensor>> {
    let k = kl.sum((1, 3))?.mean(1)?;
    (0..k.dims()[0]).map(|j| k.get(j)).collect()
}

/// The band ELBO's terms (`sequence == false`) or the sequence ELBO's (Eq. 4) from the model's Gaussians for a
/// batch whose windows were repeated `s` times, and its elementwise KL `(K, T, B s, Z)`.
pub fn elbo_terms(
    batch: &BandBatch,
    s: usize,
    g: &FrameGaussians,
    kl: &Tensor,
    sequence: bool,
) -> Result<ElboTerms> {
    let recon = if sequence {
        let x = repeat_windows(&batch.x, s)?.permute((1, 0, 2))?;
        vec![g.sequence_log_density(&x)?.mean(0)?]
    } else {
        g.band_recon(&band_major(batch, s)?)?
    };
    Ok(ElboTerms { recon, kl: band_kl(kl)?, frames: batch.frames(), dims: batch.dims() })
}

/// Importance weights `log p(x, z) - log q(z | x)` as `(s, B)` from the Gaussians of a batch repeated `s` times
/// and the elementwise `log p(z) - log q(z | x)` (`(K, T, B s, Z)`).
pub fn log_weights(batch: &BandBatch, s: usize, g: &FrameGaussians, log_pq: &Tensor) -> Result<Tensor> {
    let x = repeat_windows(&batch.x, s)?.permute((1, 0, 2))?;
    let w = (g.sequence_log_density(&x)? + log_pq.sum((0, 1, 3))?)?;
    w.reshape((batch.size(), s))?.t()?.contiguous()
}

/// A head's raw output `(K, T, N, 2D)` with `offset` (`(K, T, N, D)`) added to its means: the graph form of a
/// residual decoder whose previous frames are not the scored data (see [`noisy_frames`]).
fn offset_means(raw: &Tensor, offset: &Tensor) -> Result<Tensor> {
    let d = offset.dim(3)?;
    Tensor::cat(&[&(raw.narrow(3, 0, d)? + offset)?, &raw.narrow(3, d, d)?], 3)
}

/// The fitted, not trained, tensors of a recurrent model ([`mosyn_elbo::BandElbo::fitted`]) with an
/// autoregressive carry, with a noise correlation and with a variance cap.
pub fn fitted_names(autoregression: bool, noise: bool, cap: bool) -> Vec<&'static str> {
    let ar = ["decoder.autoregression", "decoder.innovation_autoregression", "decoder.level_scale"];
    let mut names = if autoregression { ar.to_vec() } else { Vec::new() };
    names.extend(noise.then_some(NOISE_CORRELATION));
    names.extend(cap.then_some(VARIANCE_CAP));
    names
}

/// The name of a recurrent model's base-band noise correlation factor in its store ([`noise_correlation_factor`]).
pub const NOISE_CORRELATION: &str = "decoder.noise_correlation";

/// The base band's noise correlation factor (`(D, D)`, [`NoiseCorrelation::fit`]) as a tensor of the store under
/// `vb` (named [`NOISE_CORRELATION`] when `vb` is the model's root), zeros until fitted: zeros and the identity
/// are independent noise ([`NoiseCorrelation::from_factor`]).
pub fn noise_correlation_factor(dims: usize, vb: candle_nn::VarBuilder<'_>) -> Result<Tensor> {
    vb.pp("decoder").get_with_hints((dims, dims), "noise_correlation", candle_nn::Init::Const(0.0))
}

/// Fits the [`NOISE_CORRELATION`] factor in `store` to what a trained model (residual with `carry`, its
/// Gaussians for a batch `gaussians` gives) leaves of its base band in `train`, shrunk by what it leaves in
/// `held_out` ([`NoiseCorrelation::fit`]): the standardised residuals of every frame that has every lag the
/// carry reads. Returns the shrinkage; `None`, and nothing run, when the store has no factor.
pub fn fit_noise_correlation(
    gaussians: impl Fn(&BandBatch) -> Result<FrameGaussians>,
    (train, held_out): (&BandBatch, Option<&BandBatch>),
    carry: Option<&Carry>,
    store: &mosyn_elbo::ParamStore,
) -> Result<Option<f64>> {
    let Some(var) = store.get(NOISE_CORRELATION) else { return Ok(None) };
    let residuals = |batch: &BandBatch| -> Result<Tensor> {
        let (mean, v) = gaussians(batch)?.mean_var()?;
        let xs = band_major(batch, 1)?;
        let (_, t, n, d) = xs.dims4()?;
        let skip = (1 + carry.map_or(0, Carry::history)).min(t.saturating_sub(1));
        let e = ((xs.get(0)? - mean.get(0)?)? / v.get(0)?.sqrt()?)?.narrow(0, skip, t - skip)?;
        e.reshape(((t - skip) * n, d))
    };
    let held_out = held_out.map(residuals).transpose()?;
    let (factor, shrinkage) = NoiseCorrelation::fit(&residuals(train)?, held_out.as_ref())?;
    var.set(&factor.to_dtype(var.dtype())?)?;
    Ok(Some(shrinkage))
}

/// The name of a recurrent model's variance cap in its store ([`variance_cap_tensor`]).
pub const VARIANCE_CAP: &str = "decoder.variance_cap";

/// The variance cap of a model of `k` bands of `dims` dimensions (`(K, 1, D)`), a tensor of the store under `vb`
/// (named [`VARIANCE_CAP`] when `vb` is the model's root), zeros until fitted ([`fit_variance_cap`]): zeros cap
/// nothing.
pub fn variance_cap_tensor(k: usize, dims: usize, vb: candle_nn::VarBuilder<'_>) -> Result<Tensor> {
    vb.pp("decoder").get_with_hints((k, 1, dims), "variance_cap", candle_nn::Init::Const(0.0))
}

/// The cap a stored [`variance_cap_tensor`] sets for the draws ([`Ancestral::capped`]): `None` for zeros (a model
/// whose cap was never fitted); an error unless every entry is finite and positive.
pub fn variance_cap(t: &Tensor) -> Result<Option<Tensor>> {
    let v = t.to_dtype(DType::F64)?.flatten_all()?.to_vec1::<f64>()?;
    if v.iter().all(|&x| x == 0.0) {
        return Ok(None);
    }
    if v.iter().any(|x| !x.is_finite() || *x <= 0.0) {
        candle_core::bail!("a variance cap must be finite and positive in every band and dimension");
    }
    Ok(Some(t.clone()))
}

/// Fits the [`VARIANCE_CAP`] in `store` to a trained model (residual with `carry`, its Gaussians for a batch
/// `gaussians` gives): per band and dimension, the mean of the variances its heads give the frames of `train`
/// that have every lag the carry reads, teacher-forced on the data. Fed back its own draws, a head meets states
/// that teacher forcing never showed it, and there its variance can burst: the one-band STORN's left foot's
/// channels at up to 6,000 times their median for some 60 frames, a leg that flails; with an innovations factor
/// the banded STORN's recursion integrated what its heads drew until the draws ran away (docs/training.md, "The
/// variance cap"). Capped, a draw is never noisier than the head makes an average training frame. Does nothing
/// when the store has no cap.
pub fn fit_variance_cap(
    gaussians: impl Fn(&BandBatch) -> Result<FrameGaussians>,
    train: &BandBatch,
    carry: Option<&Carry>,
    store: &mosyn_elbo::ParamStore,
) -> Result<()> {
    let Some(cap) = store.get(VARIANCE_CAP) else { return Ok(()) };
    let (_, v) = gaussians(train)?.mean_var()?;
    let t = v.dim(1)?;
    let skip = (1 + carry.map_or(0, Carry::history)).min(t.saturating_sub(1));
    let mean = v.narrow(1, skip, t - skip)?.mean(1)?.mean_keepdim(1)?;
    cap.set(&mean.to_dtype(cap.dtype())?)
}

/// [`init_head_variances`] for the decoder `name` (`decoder`: its last layer is `decoder.l{n - 1}` in `store`,
/// its `weight` and `bias`) of a model residual with `carry`, whose Gaussians over `batch` `gaussians()` gives,
/// from band `from` on: the residual is the batch's bands less [`means_without_head`], scored from the first
/// frame that has every lag the carry reads. Does nothing when the store holds no such layer.
pub fn init_decoder_variances(
    store: &mosyn_elbo::ParamStore,
    (name, decoder): (&str, &crate::BandMlp),
    carry: Option<&Carry>,
    batch: &BandBatch,
    gaussians: impl Fn() -> Result<(Tensor, Tensor)>,
    (floor, from): (f64, usize),
) -> Result<()> {
    let layer = format!("{name}.l{}", decoder.layers.len().saturating_sub(1));
    let (Some(weight), Some(bias)) =
        (store.get(&format!("{layer}.weight")), store.get(&format!("{layer}.bias")))
    else {
        return Ok(());
    };
    let (_, var) = gaussians()?;
    let bare = means_without_head(&weight, &bias, || Ok(gaussians()?.0))?;
    let skip = 1 + carry.map_or(0, Carry::history);
    init_head_variances(&bias, &var, &(band_major(batch, 1)? - bare)?, skip, floor, from)
}

/// Sets where a decoder's variances start: the variance half of `bias` (the head's last layer's `(K, 1, 2D)`
/// bias in the store) shifted, for band `from` on, per band and dimension so that the variances `var` the head
/// gives a batch (`(K, T, N, D)`; frames from `skip` on) are on average, in the softplus's raw units, the mean
/// square of `residual`, what the head must explain at first (the frames less the means it adds nothing to,
/// [`means_without_head`]). The bands before `from` are left as they are. A network's first raw outputs are
/// about 0, variances about 0.7 in every band and dimension, while the finest texture of a smooth joint holds
/// some 1e-4 in normalised units and what a fitted autoregression leaves of the base band a tenth of its
/// energy: the head would have to learn a scale up to four orders of magnitude away, channel by channel, and
/// in a short training it does not (its draws then add several times the data's energy to such channels).
pub fn init_head_variances(
    bias: &candle_core::Var,
    var: &Tensor,
    residual: &Tensor,
    skip: usize,
    floor: f64,
    from: usize,
) -> Result<()> {
    let (k, t, _, d) = residual.dims4()?;
    if from >= k {
        return Ok(());
    }
    let skip = skip.min(t - 1);
    let tail = |x: &Tensor| x.narrow(1, skip, t - skip)?.narrow(0, from, k - from)?.to_dtype(DType::F64);
    let per_dim = |x: Tensor| x.mean((1, 2))?.reshape((k - from, 1, d));
    let inv_softplus = |y: &Tensor| -> Result<Tensor> { y + (y.neg()?.exp()?.neg()? + 1.0)?.log()? };
    let target = per_dim(tail(residual)?.sqr()?)?;
    let want = inv_softplus(&(target - floor)?.maximum(floor)?)?;
    let raw = per_dim(inv_softplus(&(tail(var)? - floor)?.maximum(floor * 1e-3)?)?)?;
    let dev = residual.device();
    let mut shift = vec![(want - raw)?];
    if from > 0 {
        shift.insert(0, Tensor::zeros((from, 1, d), DType::F64, dev)?);
    }
    let shift = Tensor::cat(&[&Tensor::zeros((k, 1, d), DType::F64, dev)?, &Tensor::cat(&shift, 0)?], 2)?;
    let b = bias.as_tensor();
    bias.set(&(b.to_dtype(DType::F64)? + shift)?.to_dtype(b.dtype())?)
}

/// The means `means()` gives with the mean half of a head's last layer (`weight` `(K, M, 2D)`, `bias` `(K, 1,
/// 2D)`) at zero: what the carry or autoregression and a level of zero set without the network; the layer is
/// restored after.
pub fn means_without_head(
    weight: &candle_core::Var,
    bias: &candle_core::Var,
    means: impl Fn() -> Result<Tensor>,
) -> Result<Tensor> {
    let kept = (weight.as_tensor().copy()?, bias.as_tensor().copy()?);
    let zero_means = |x: &Tensor| -> Result<Tensor> {
        let d = x.dim(2)? / 2;
        Tensor::cat(&[&x.narrow(2, 0, d)?.zeros_like()?, &x.narrow(2, d, d)?], 2)
    };
    weight.set(&zero_means(&kept.0)?)?;
    bias.set(&zero_means(&kept.1)?)?;
    let bare = means();
    weight.set(&kept.0)?;
    bias.set(&kept.1)?;
    bare
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};

    #[test]
    fn layouts() -> Result<()> {
        let dev = Device::Cpu;
        let x = Tensor::arange(0f64, 2.0 * 3.0 * 2.0, &dev)?.reshape((2, 3, 1, 2))?; // (K, T, N, D)
        let p = previous_frames(&x)?;
        assert_eq!(p.narrow(1, 0, 1)?.sum_all()?.to_scalar::<f64>()?, 0.0);
        let diff = (p.narrow(1, 1, 2)? - x.narrow(1, 0, 2)?)?.abs()?.sum_all()?.to_scalar::<f64>()?;
        assert_eq!(diff, 0.0);
        let r = repeat_windows(&Tensor::new(&[[1f64], [2.0]], &dev)?, 2)?;
        assert_eq!(r.flatten_all()?.to_vec1::<f64>()?, [1.0, 1.0, 2.0, 2.0]);
        // A fixed carry keeps the base band only; one band is kept whole.
        let vb = || mosyn_elbo::ParamStore::new(0).var_builder(DType::F64, &dev);
        let o = Carry::new(2, 2, false, false, 0, vb())?.offset(&x, &[])?;
        assert_eq!(o.get(0)?.flatten_all()?.to_vec1::<f64>()?, x.get(0)?.flatten_all()?.to_vec1::<f64>()?);
        assert_eq!(o.get(1)?.abs()?.sum_all()?.to_scalar::<f64>()?, 0.0);
        let one = x.narrow(0, 1, 1)?;
        let kept = Carry::new(1, 2, false, false, 0, vb())?.offset(&one, &[])?;
        assert_eq!(kept.flatten_all()?.to_vec1::<f64>()?, one.flatten_all()?.to_vec1::<f64>()?);
        // A learned carry starts at the fixed one, for (K, N, D) frames too.
        let frame = x.narrow(1, 2, 1)?.squeeze(1)?;
        let learned = Carry::new(2, 2, true, false, 0, vb())?.offset(&frame, &[])?;
        assert_eq!(
            learned.get(0)?.flatten_all()?.to_vec1::<f64>()?,
            frame.get(0)?.flatten_all()?.to_vec1::<f64>()?
        );
        assert_eq!(learned.get(1)?.abs()?.sum_all()?.to_scalar::<f64>()?, 0.0);
        // A limit bounds the base band's coefficients only, and `None` keeps them.
        let store = mosyn_elbo::ParamStore::new(0);
        let moved = Carry::new(2, 2, true, false, 0, store.var_builder(DType::F64, &dev))?;
        for (_, v) in store.vars() {
            v.set(&Tensor::new(&[[[0.2f64, -0.3]], [[0.5, 1.5]]], &dev)?)?;
        }
        let c = |c: &Carry| c.coefficients()?.flatten_all()?.to_vec1::<f64>();
        assert_eq!(c(&moved)?, [1.2, 0.7, 0.5, 1.5]);
        assert_eq!(c(&moved.limited(Some(0.9))?)?, [0.9, 0.7, 0.5, 1.5]);
        assert_eq!(c(&moved.limited(None)?)?, [1.2, 0.7, 0.5, 1.5]);
        let (m, v) = gaussian_head(&Tensor::zeros((3, 4), DType::F64, &dev)?, 1e-4)?;
        assert_eq!((m.dims(), v.dims()), (&[3, 2][..], &[3, 2][..]));
        Ok(())
    }

    /// With a velocity carry, ancestral sampling continues the last change: of the observed frames when it
    /// continues them, and from the second generated frame on (as in training) when it starts from nothing.
    #[test]
    fn ancestral_draws_continue_the_last_change() -> Result<()> {
        let dev = Device::Cpu;
        let store = mosyn_elbo::ParamStore::new(0);
        let carry = Carry::new(1, 1, false, true, 0, store.var_builder(DType::F64, &dev))?;
        assert_eq!(store.vars().len(), 1);
        for (_, v) in store.vars() {
            v.set(&Tensor::new(&[[[0.5f64]]], &dev)?)?;
        }
        // A head with mean `m` and a standard deviation of 1e-6 (the floor), for one band, one sequence, one dimension.
        let head = |m: f64| Tensor::new(&[[[m, -80.0]]], &dev);
        let frame = |v: f64| Tensor::new(&[[[v]]], &dev);
        let run = |mut record: Ancestral, mut x: Tensor, m: f64| -> Result<Vec<f64>> {
            let mut rng = SeededRng::new(0);
            let mut out = Vec::new();
            for _ in 0..3 {
                x = record.push(head(m)?, &x, &mut rng)?;
                out.push(x.flatten_all()?.to_vec1::<f64>()?[0]);
            }
            Ok(out)
        };
        let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-4);
        // Observed ..., 0, 1: the change 1 is carried at half strength, then halved again.
        let cont = Ancestral::new(3, 1e-12, Some(&carry), None)?.continuing(vec![frame(0.0)?]);
        let got = run(cont, frame(1.0)?, 0.0)?;
        assert!(close(&got, &[1.5, 1.75, 1.875]), "{got:?}");
        // From nothing (zeros that are not a frame), each head adding 1: no change is carried until two frames
        // are drawn.
        let got = run(Ancestral::new(3, 1e-12, Some(&carry), None)?, frame(0.0)?, 1.0)?;
        assert!(close(&got, &[1.0, 2.0, 3.5]), "{got:?}");
        Ok(())
    }

    /// With an innovations factor, ancestral sampling adds `θ ⊙ u` of the frames it drew, `u` what the motion's
    /// recursion left of each: not of observed frames (their bands end at a boundary), nor of the first frame
    /// drawn from nothing (it has no past).
    #[test]
    fn ancestral_draws_continue_their_own_innovations() -> Result<()> {
        let dev = Device::Cpu;
        let store = mosyn_elbo::ParamStore::new(0);
        let vb = store.var_builder(DType::F64, &dev);
        let carry = Carry::new(1, 1, false, false, 1, vb.clone())?.with_innovations(1, vb)?;
        assert_eq!(carry.innovation_lags(), 1);
        for (_, v) in store.vars() {
            v.set(&Tensor::new(&[[[0.5f64.atanh()]]], &dev)?)?; // φ = θ = 1/2
        }
        let head = Tensor::new(&[[[1.0f64, -80.0]]], &dev)?; // mean 1, standard deviation 1e-6
        let run = |mut record: Ancestral, mut x: Tensor| -> Result<Vec<f64>> {
            let mut rng = SeededRng::new(0);
            (0..3)
                .map(|_| {
                    x = record.push(head.clone(), &x, &mut rng)?;
                    Ok(x.flatten_all()?.to_vec1::<f64>()?[0])
                })
                .collect()
        };
        let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-4);
        // After the observed frame 2: 1 + 1; then 1 + 1/2 (u = 1) + 1; then 1.25 + 0.75 (u = 1.5) + 1.
        let two = Tensor::new(&[[[2.0f64]]], &dev)?;
        let got = run(Ancestral::new(3, 1e-12, Some(&carry), None)?.continuing(vec![]), two)?;
        assert!(close(&got, &[2.0, 2.5, 3.0]), "{got:?}");
        // From nothing: 1 (u = 0); 1/2 + 1 (u = 1); 3/4 + 1/2 + 1.
        let got =
            run(Ancestral::new(3, 1e-12, Some(&carry), None)?, Tensor::zeros((1, 1, 1), DType::F64, &dev)?)?;
        assert!(close(&got, &[1.0, 1.5, 2.25]), "{got:?}");
        Ok(())
    }

    /// With a noise correlation, the base band's draws are correlated across its channels as fitted and the
    /// other bands' are not; the per-channel spread is the head's either way.
    #[test]
    fn ancestral_draws_correlate_the_base_bands_noise() -> Result<()> {
        let dev = Device::Cpu;
        let factor = Tensor::new(&[[1.0f64, 0.0], [0.8, 0.6]], &dev)?; // correlation 0.8
        let c = NoiseCorrelation::from_factor(&factor)?.expect("fitted");
        let n = 20_000;
        // Two bands, mean 0 and variance 4 (softplus^-1(4) = ln(e^4 - 1)) in both channels.
        let raw_var = (4.0f64.exp() - 1.0).ln();
        let head = Tensor::cat(
            &[Tensor::zeros((2, n, 2), DType::F64, &dev)?, Tensor::full(raw_var, (2, n, 2), &dev)?],
            2,
        )?;
        let mut record = Ancestral::new(1, 0.0, None, None)?.correlated(Some(c));
        let x = record.push(head, &Tensor::zeros((2, n, 2), DType::F64, &dev)?, &mut SeededRng::new(3))?;
        for (band, want) in [(0usize, 0.8), (1, 0.0)] {
            let v: Vec<Vec<f64>> = x.get(band)?.to_vec2()?;
            let m = |f: &dyn Fn(&[f64]) -> f64| v.iter().map(|r| f(r)).sum::<f64>() / n as f64;
            let (a, b, ab) = (m(&|r| r[0] * r[0]), m(&|r| r[1] * r[1]), m(&|r| r[0] * r[1]));
            assert!((a - 4.0).abs() < 0.2 && (b - 4.0).abs() < 0.2, "band {band}: variances {a}, {b}");
            assert!(
                (ab / (a * b).sqrt() - want).abs() < 0.03,
                "band {band}: correlation {}",
                ab / (a * b).sqrt()
            );
        }
        Ok(())
    }

    /// With a variance cap, each band's and dimension's draws spread by the smaller of the head's variance and
    /// the cap, and the Gaussians given back carry the variances the draws were drawn with; a cap of zeros (never
    /// fitted) caps nothing, and one that is not positive everywhere is refused.
    #[test]
    fn capped_draws_spread_by_at_most_the_cap() -> Result<()> {
        let dev = Device::Cpu;
        let n = 20_000;
        // Two bands of two channels, mean 0 and head variance 4 everywhere (softplus^-1(4) = ln(e^4 - 1)).
        let raw_var = (4.0f64.exp() - 1.0).ln();
        let head =
            Tensor::new(&[0.0f64, 0.0, raw_var, raw_var], &dev)?.broadcast_as((2, n, 4))?.contiguous()?;
        let cap = Tensor::new(&[[[1.0f64, 9.0]], [[0.25, 4.0]]], &dev)?; // (K, 1, D)
        let cap = variance_cap(&cap)?.expect("a cap");
        let mut record = Ancestral::new(1, 0.0, None, None)?.capped(Some(cap));
        let x = record.push(head, &Tensor::zeros((2, n, 2), DType::F64, &dev)?, &mut SeededRng::new(3))?;
        for (band, want) in [(0usize, [1.0, 4.0]), (1, [0.25, 4.0])] {
            let v: Vec<Vec<f64>> = x.get(band)?.to_vec2()?;
            for (d, w) in want.iter().enumerate() {
                let got = v.iter().map(|r| r[d] * r[d]).sum::<f64>() / n as f64;
                assert!((got / w - 1.0).abs() < 0.05, "band {band}, dimension {d}: variance {got}, want {w}");
            }
        }
        let g = record.finish()?; // (N, K, F, D)
        let var: Vec<f64> = g.var.get(0)?.flatten_all()?.to_vec1()?;
        assert_eq!(var, [1.0, 4.0, 0.25, 4.0]);
        assert!(variance_cap(&Tensor::zeros((2, 1, 2), DType::F64, &dev)?)?.is_none());
        let bad = Tensor::new(&[[[1.0f64, 0.0]]], &dev)?;
        assert!(variance_cap(&bad).is_err());
        Ok(())
    }

    /// An autoregressive carry: teacher forcing predicts each frame from the data's frames before it (the
    /// window's first frame repeated before it), and ancestral draws continue the observed frames through it.
    #[test]
    fn an_autoregressive_carry_predicts_and_continues_from_past_frames() -> Result<()> {
        let dev = Device::Cpu;
        let store = mosyn_elbo::ParamStore::new(0);
        let carry = Carry::new(1, 1, true, true, 2, store.var_builder(DType::F64, &dev))?;
        assert!(!carry.fusable() && carry.history() == 1 && carry.velocity().is_none());
        assert_eq!(store.vars().len(), 1, "the autoregression replaces the carry's weights");
        // Reflection coefficients 0.8 and -0.5: φ = (0.8 - (-0.5) 0.8, -0.5) = (1.2, -0.5).
        store
            .get("autoregression")
            .expect("it")
            .set(&Tensor::new(&[[[0.8f64.atanh()], [(-0.5f64).atanh()]]], &dev)?)?;
        let phi = carry.autoregression().expect("it").coefficients()?.flatten_all()?.to_vec1::<f64>()?;
        assert!((phi[0] - 1.2).abs() < 1e-12 && (phi[1] + 0.5).abs() < 1e-12, "{phi:?}");
        let x = Tensor::new(&[1.0f64, 2.0, 4.0, 3.0], &dev)?.reshape((1, 4, 1, 1))?;
        let o = carry.offset_frames(&x, &x)?.flatten_all()?.to_vec1::<f64>()?;
        let want = [0.0, 1.2 - 0.5, 1.2 * 2.0 - 0.5, 1.2 * 4.0 - 1.0];
        assert!(o.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-12), "{o:?}");
        // From observed 2, 4: 1.2 4 - 0.5 2 = 3.8, then 1.2 3.8 - 0.5 4 = 2.56 (no noise: the floor).
        let mut record = Ancestral::new(2, 1e-12, Some(&carry), None)?.observed(Some(&x.narrow(1, 1, 2)?))?;
        let mut prev = Tensor::new(&[[[4.0f64]]], &dev)?;
        let mut got = Vec::new();
        for _ in 0..2 {
            prev = record.push(Tensor::new(&[[[0.0f64, -80.0]]], &dev)?, &prev, &mut SeededRng::new(0))?;
            got.push(prev.flatten_all()?.to_vec1::<f64>()?[0]);
        }
        assert!((got[0] - 3.8).abs() < 1e-4 && (got[1] - 2.56).abs() < 1e-4, "{got:?}");
        Ok(())
    }

    /// With texture means, the texture bands feed back exactly their heads' means and the base band is drawn
    /// as before; without, every band is drawn.
    #[test]
    fn texture_means_feed_back_the_textures_means_and_draw_the_base_band() -> Result<()> {
        let dev = Device::Cpu;
        // Three bands, two dimensions: means 1..6, variances softplus(0) = ln 2.
        let raw =
            Tensor::new(&[[[1.0f64, 2.0, 0.0, 0.0]], [[3.0, 4.0, 0.0, 0.0]], [[5.0, 6.0, 0.0, 0.0]]], &dev)?;
        let (mean, _) = gaussian_head(&raw, 1e-4)?;
        let prev = Tensor::zeros((3, 1, 2), DType::F64, &dev)?;
        let pushed = |means: bool| -> Result<Vec<f64>> {
            let mut record = Ancestral::new(1, 1e-4, None, None)?.texture_means(means);
            record.push(raw.clone(), &prev, &mut SeededRng::new(5))?.flatten_all()?.to_vec1::<f64>()
        };
        let (with, without) = (pushed(true)?, pushed(false)?);
        let m = mean.flatten_all()?.to_vec1::<f64>()?;
        assert_eq!(&with[2..], &m[2..], "the textures are their means");
        assert_eq!(&with[..2], &without[..2], "the base band is drawn as without");
        assert!(with[..2].iter().zip(&m[..2]).all(|(d, m)| (d - m).abs() > 1e-6), "{with:?}");
        assert!(without[2..].iter().zip(&m[2..]).all(|(d, m)| (d - m).abs() > 1e-6), "{without:?}");
        Ok(())
    }

    /// With a level, a constant head mean `m` is where the draws settle (`s tanh(m)`, or `s tanh(m / s)` in the
    /// earlier form: the filter's gain at zero frequency is 1), however large `m`, never past the bound `s`; the
    /// autoregression's own dynamics are kept.
    #[test]
    fn a_level_is_where_the_frames_settle_and_never_past_its_bound() -> Result<()> {
        let dev = Device::Cpu;
        for (form, half) in [(LevelForm::Share, 0.5f64.tanh()), (LevelForm::Ratio, 0.25f64.tanh())] {
            let store = mosyn_elbo::ParamStore::new(0);
            let vb = store.var_builder(DType::F64, &dev);
            let carry = Carry::new(1, 1, true, false, 2, vb.clone())?.with_level(2.0, form, vb)?;
            assert_eq!(store.vars().len(), 2, "the autoregression and the level's bound");
            store
                .get("autoregression")
                .expect("it")
                .set(&Tensor::new(&[[[0.95f64.atanh()], [(-0.3f64).atanh()]]], &dev)?)?;
            for (m, want) in [(0.5f64, 2.0 * half), (-1e3, -2.0)] {
                let mut record = Ancestral::new(400, 1e-12, Some(&carry), None)?;
                let mut prev = Tensor::zeros((1, 1, 1), DType::F64, &dev)?;
                let mut largest = 0f64;
                for _ in 0..400 {
                    prev = record.push(Tensor::new(&[[[m, -80.0]]], &dev)?, &prev, &mut SeededRng::new(0))?;
                    largest = largest.max(prev.flatten_all()?.to_vec1::<f64>()?[0].abs());
                }
                let last = prev.flatten_all()?.to_vec1::<f64>()?[0];
                assert!((last - want).abs() < 1e-3, "{form:?}, head mean {m}: settled at {last}, not {want}");
                assert!(largest <= 2.0 + 1e-3, "{form:?}, head mean {m}: reached {largest}");
            }
            // Teacher forcing maps the head the same way: a zero head mean adds nothing to the offset.
            let x = Tensor::new(&[1.0f64, 2.0, 4.0], &dev)?.reshape((1, 3, 1, 1))?;
            let raw = Tensor::zeros((1, 3, 1, 2), DType::F64, &dev)?;
            let g = FrameGaussians::residual(raw, 1e-4, Some(&carry), &x, None)?;
            let (mean, _) = g.mean_var()?;
            let o = carry.offset_frames(&x, &x)?;
            assert!((mean - o)?.abs()?.flatten_all()?.max(0)?.to_scalar::<f64>()? < 1e-12);
        }
        Ok(())
    }

    /// A head's variances start at each band's and dimension's mean square of what it must explain (frames from
    /// `skip` on), from band `from` on; the bands before it and the means' half of the bias are left as they
    /// were; `from` past the last band changes nothing.
    #[test]
    fn head_variances_start_at_each_bands_scale() -> Result<()> {
        let dev = Device::Cpu;
        let (k, t, n, d, floor) = (3, 6, 4, 2, 1e-9);
        // Band j, dimension i: values of size 10^-(j + i), the first frame far larger (skipped).
        let xs: Vec<f64> = (0..k * t * n * d)
            .map(|f| {
                let (j, frame, i) = (f / (t * n * d), f / (n * d) % t, f % d);
                let sign = if f % 3 == 0 { -1.0 } else { 1.0 };
                sign * 10f64.powi(-((j + i) as i32))
                    * if frame == 0 { 100.0 } else { 1.0 + (f % 5) as f64 * 0.1 }
            })
            .collect();
        let xs = Tensor::from_vec(xs, (k, t, n, d), &dev)?;
        let ms = xs.narrow(1, 1, t - 1)?.sqr()?.mean((1, 2))?.flatten_all()?.to_vec1::<f64>()?;
        let raw0: Vec<f64> = (0..k * 2 * d).map(|i| 0.1 * i as f64 - 0.3).collect();
        let var_of = |b: &Tensor| -> Result<Tensor> {
            let (_, v) = gaussian_head(&b.broadcast_as((k, 1, 2 * d))?.unsqueeze(1)?, floor)?;
            v.broadcast_as((k, t, n, d))?.contiguous()
        };
        for from in [0, 1, 3] {
            let bias = candle_core::Var::from_tensor(&Tensor::from_vec(raw0.clone(), (k, 1, 2 * d), &dev)?)?;
            init_head_variances(&bias, &var_of(bias.as_tensor())?, &xs, 1, floor, from)?;
            let after = bias.as_tensor().flatten_all()?.to_vec1::<f64>()?;
            let v = var_of(bias.as_tensor())?
                .narrow(1, 0, 1)?
                .narrow(2, 0, 1)?
                .flatten_all()?
                .to_vec1::<f64>()?;
            for j in 0..k {
                for i in 0..d {
                    let (mean_half, var_half) = (j * 2 * d + i, j * 2 * d + d + i);
                    assert_eq!(after[mean_half], raw0[mean_half], "from {from}, band {j}: the means' bias");
                    if j < from {
                        assert_eq!(after[var_half], raw0[var_half], "from {from}: band {j} left as it was");
                    } else {
                        let want = ms[j * d + i];
                        let got = v[j * d + i];
                        assert!((got - want).abs() < 1e-9 * want.max(1.0), "from {from}, band {j}, dim {i}");
                    }
                }
            }
        }
        Ok(())
    }

    /// The means of a head whose last layer's mean half is zeroed, and the layer restored to the bit after.
    #[test]
    fn means_without_the_head_and_the_head_restored() -> Result<()> {
        let dev = Device::Cpu;
        let w0 = Tensor::new(&[[[1.0f64, 2.0, 3.0, 4.0], [5.0, 6.0, 7.0, 8.0]]], &dev)?; // (1, 2, 2D), D = 2
        let b0 = Tensor::new(&[[[0.5f64, -0.5, 0.25, 0.75]]], &dev)?;
        let (w, b) = (candle_core::Var::from_tensor(&w0)?, candle_core::Var::from_tensor(&b0)?);
        let h = Tensor::new(&[[[1.0f64, -1.0]]], &dev)?; // (1, N = 1, M = 2)
        let means = || h.matmul(w.as_tensor())?.broadcast_add(b.as_tensor())?.narrow(2, 0, 2);
        assert_eq!(means()?.flatten_all()?.to_vec1::<f64>()?, [-3.5, -4.5]);
        let bare = means_without_head(&w, &b, means)?;
        assert_eq!(bare.flatten_all()?.to_vec1::<f64>()?, [0.0, 0.0]);
        assert_eq!(w.as_tensor().flatten_all()?.to_vec1::<f64>()?, w0.flatten_all()?.to_vec1::<f64>()?);
        assert_eq!(b.as_tensor().flatten_all()?.to_vec1::<f64>()?, b0.flatten_all()?.to_vec1::<f64>()?);
        Ok(())
    }

    /// Each band is perturbed by its own scale: a band at 0 is fed the data, the others are not, and the noise
    /// grows with the scale; the wrong number of scales is an error.
    #[test]
    fn noisy_frames_scale_per_band() -> Result<()> {
        let dev = Device::Cpu;
        // (K = 3, T = 8, N = 2, D = 2): a ramp, so every band and dimension changes from frame to frame.
        let x = Tensor::arange(0f64, 3.0 * 8.0 * 2.0 * 2.0, &dev)?.reshape((3, 8, 2, 2))?;
        assert_eq!(noise_scales(3, 0.5, Some(0.0)), [0.5, 0.0, 0.0]);
        assert_eq!(noise_scales(2, 0.5, None), [0.5, 0.5]);
        let noisy = noisy_frames(&x, &[0.0, 1.0, 3.0], &mut SeededRng::new(3))?;
        let rms = |j: usize| -> Result<f64> {
            Ok((noisy.get(j)? - x.get(j)?)?.sqr()?.mean_all()?.to_scalar::<f64>()?.sqrt())
        };
        let (r0, r1, r2) = (rms(0)?, rms(1)?, rms(2)?);
        assert_eq!(r0, 0.0);
        assert!(r1 > 0.2 && r2 > 2.0 * r1, "{r1} {r2}");
        let both = data_and_noisy_frames(&x, &[0.0, 1.0, 3.0], &mut SeededRng::new(3))?;
        let diff = (both.narrow(1, 8, 8)? - &noisy)?.abs()?.sum_all()?.to_scalar::<f64>()?;
        assert_eq!(diff, 0.0);
        assert!(noisy_frames(&x, &[0.5, 0.5], &mut SeededRng::new(3)).is_err());
        Ok(())
    }
}
