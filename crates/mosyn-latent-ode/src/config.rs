//! Hyperparameters of the banded latent ODE, with the paper's and the seed code's sizes as presets.

use mosyn_elbo::{ModelConfig, check_config};
use mosyn_nn::Activation;

/// The ODE method the model solves with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OdeMethod {
    /// Adaptive Dormand–Prince (torchdiffeq's steps).
    #[default]
    Dopri5,
    /// Classic RK4 on a fixed grid of `step` (ODE time units).
    Rk4,
    /// Explicit midpoint on a fixed grid.
    Midpoint,
    /// Forward Euler on a fixed grid.
    Euler,
}

impl OdeMethod {
    pub(crate) fn to_ode(self) -> mosyn_ode::Method {
        match self {
            OdeMethod::Dopri5 => mosyn_ode::Method::Dopri5,
            OdeMethod::Rk4 => mosyn_ode::Method::Rk4,
            OdeMethod::Midpoint => mosyn_ode::Method::Midpoint,
            OdeMethod::Euler => mosyn_ode::Method::Euler,
        }
    }
}

/// The banded latent ODE's hyperparameters (sizes are per band).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LatentOdeConfig {
    /// Latent size per band (`z0^j`).
    pub latent: usize,
    /// GRU encoder width per band.
    pub encoder_hidden: usize,
    /// Width of the dynamics MLP `f_j`.
    pub ode_hidden: usize,
    /// Hidden layers of `f_j`.
    pub ode_layers: usize,
    /// Decoder MLP width (0: a linear decoder).
    pub decoder_hidden: usize,
    /// Nonlinearity of the MLPs.
    pub activation: Activation,
    /// ODE method.
    pub method: OdeMethod,
    /// Tolerances (dopri5).
    pub rtol: f64,
    /// See `rtol`.
    pub atol: f64,
    /// Grid step for the fixed-step methods, in ODE time.
    pub step: f64,
    /// ODE time per second of motion.
    pub time_scale: f64,
    /// Smallest decoder variance (normalised units).
    pub var_floor: f64,
    /// Decoder variances that depend on the latent state (per frame); `false`: one learned variance per band and
    /// dimension, which generalises better from few takes (a state-dependent variance learns to be overconfident
    /// on the training takes).
    pub state_variance: bool,
    /// Fixed linear oscillators in the dynamics, `f_j(z) = z R_j^T + MLP_j(z)` with `R_j` block-diagonal 2x2
    /// rotations at frequencies log-spaced between `oscillator_hz[0]` and `oscillator_hz[1]` (cycles per second of
    /// motion): latents oscillate at the rates human motion has from the first step, instead of the MLP having to
    /// learn rotations from a near-zero start (without them, prior samples and even reconstructions barely move).
    /// `[0, 0]` turns them off.
    pub oscillator_hz: [f64; 2],
    /// Keep each band's latent norm constant along the path: the field's component along `z` is removed, so the
    /// flow can rotate the latent but not shrink it (long samples cannot settle into a still pose).
    #[serde(default = "yes")]
    pub norm_preserving: bool,
    /// A Hamiltonian field (`f_j = J ∇H_j` with a learned energy `H_j`, [`crate::Hamiltonian`]) instead of a free
    /// MLP: the flow keeps every band's energy and the volume of latent sets, so it has no attractor for prior
    /// draws to settle into. Excludes `norm_preserving`. Configurations written before the field read `false`.
    #[serde(default)]
    pub hamiltonian: bool,
    /// A learned per-band diagonal Gaussian prior on `z0` instead of N(0, I): it moves to the moments of each
    /// band's aggregate posterior. Off by default.
    pub learned_prior: bool,
    /// Gradients of the dynamics by the adjoint method (O(1) memory in the steps) instead of through the solver.
    pub adjoint: bool,
    /// Predictions start where the context ends: each band's predicted mean is its last observed value plus the
    /// change the latent path decodes to since the last context frame, `x^j_c-1 + (μ^j_t - μ^j_c-1)`. Without it
    /// the prediction is the decoded path itself, which starts wherever the model's reconstruction of the last
    /// context frame is (for a model whose reconstructions are smoother and stiller than the data, far from the
    /// last pose). Prediction only: training and likelihoods do not change.
    pub anchored_prediction: bool,
    /// Extrapolation training (Rubanova et al.'s extrapolation mode): in training the encoder reads only this
    /// fraction of each window's first frames and the whole window is scored, so the path must continue what
    /// was seen, as a prediction does (0.6 by default: 19 of 32 frames seen, 13 continued, the CMU protocol's
    /// 25 + 13 at 30 frames/s). 1 reads the whole window; evaluation always does. Configurations written
    /// before the field read 1, as they were trained.
    #[serde(default = "whole_window")]
    pub observed_fraction: f64,
    /// The posterior is of the state at the last frame the encoder reads, not at the first: the GRU reads the
    /// bands forwards in time, and the path is solved backwards from that frame to reconstruct what was seen
    /// and forwards to continue it. A prediction then starts from a state encoded where the context ends,
    /// instead of one integrated through the whole context. Unconditional samples start from a prior draw at
    /// frame 0, as before. Configurations written before the field read `false`, as they were trained, and it is
    /// written only when on (so that they read and write as they were).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub latent_at_end: bool,
    /// The texture bands' oscillator range (bands after the base; [`Self::oscillator_hz`] is then the base
    /// band's). A texture is the part of the motion a smoothing pass takes out, so it moves faster than the
    /// base: with box3 at 30 frames/s and 3 bands the first texture's response `H (1 - H)` peaks at 6 Hz and the
    /// second's `1 - H` passes everything above 10 Hz, where the base band's range, half of it below 1 Hz, has no
    /// oscillator.
    /// `[1.5, 5]` in every preset: without `exact_oscillators`, 5 Hz is about as fast as RK4 at one step a frame
    /// keeps a rotation (its amplitude falls 0.75% a step; at 8 Hz, 10%); with them, the finest texture over
    /// `[4, 12]` made samples shake (jitter 3.7x the data's, quick settings, 3 seeds). `None`: the base band's
    /// range, as configurations written before the field were trained; written only when set.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub texture_oscillator_hz: Option<[f64; 2]>,
    /// The oscillators are integrated exactly: the solver integrates the latent in the frame that turns with
    /// them (Lawson's integrating factor) and only the learned part of the field by its steps. Without it, RK4 at
    /// one step a frame shrinks a rotation's amplitude by `|R(i w h)|` a step: 0.2% at 4 Hz, 0.75% at 5 Hz, so
    /// over a 512-frame sample the fast latents die out (to 0.4 and 0.05 of their size). On in every preset;
    /// configurations written before the field read off, and it is written only when on.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub exact_oscillators: bool,
}

fn whole_window() -> f64 {
    1.0
}

fn yes() -> bool {
    true
}

impl Default for LatentOdeConfig {
    /// Small sizes that train in minutes on two cores.
    fn default() -> Self {
        LatentOdeConfig {
            latent: 16,
            encoder_hidden: 64,
            ode_hidden: 64,
            // One hidden layer of the energy, RK4 at one step per frame of 30 frames/s: a Hamiltonian field keeps
            // its latents moving, which costs dopri5 2.5x the evaluations a free field needs
            // (docs/notes/2026-12-21-model-defaults.md).
            ode_layers: 1,
            decoder_hidden: 64,
            activation: Activation::Tanh,
            method: OdeMethod::Rk4,
            rtol: 1e-3,
            atol: 1e-4,
            step: 1.0 / 30.0,
            time_scale: 1.0,
            var_floor: 1e-4,
            state_variance: false,
            oscillator_hz: [0.25, 4.0],
            norm_preserving: false,
            hamiltonian: true,
            learned_prior: false,
            adjoint: false,
            anchored_prediction: true,
            observed_fraction: 0.6,
            latent_at_end: true,
            texture_oscillator_hz: Some([1.5, 5.0]),
            exact_oscillators: true,
        }
    }
}

impl LatentOdeConfig {
    /// Per band (`bands` of them, the base first), the range of its oscillators in Hz (`[0, 0]`: none).
    pub fn oscillator_ranges(&self, bands: usize) -> Vec<[f64; 2]> {
        let texture = self.texture_oscillator_hz.unwrap_or(self.oscillator_hz);
        (0..bands).map(|j| if j == 0 { self.oscillator_hz } else { texture }).collect()
    }

    /// The paper's stated sizes (Sec. 4.3): hidden 128, latent 96 per band (use with 3 bands).
    pub fn paper() -> Self {
        LatentOdeConfig {
            latent: 96,
            encoder_hidden: 128,
            ode_hidden: 128,
            ode_layers: 1,
            decoder_hidden: 128,
            ..Self::default()
        }
    }

    /// The seed code's sizes: GRU 512, latent 256, ODE MLP 512 x 3 (use with 4 bands).
    pub fn seed_code() -> Self {
        LatentOdeConfig {
            latent: 256,
            encoder_hidden: 512,
            ode_hidden: 512,
            ode_layers: 3,
            decoder_hidden: 512,
            ..Self::default()
        }
    }

    /// A preset by name: `small` (the default), `paper`, `seed`.
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "small" => Some(Self::default()),
            "paper" => Some(Self::paper()),
            "seed" => Some(Self::seed_code()),
            _ => None,
        }
    }
}

impl ModelConfig for LatentOdeConfig {
    fn validate(&self) -> Result<(), String> {
        check_config(
            "latent-ode",
            &[
                ("latent", self.latent),
                ("encoder_hidden", self.encoder_hidden),
                ("ode_hidden", self.ode_hidden),
            ],
            &[
                ("rtol", self.rtol),
                ("atol", self.atol),
                ("step", self.step),
                ("time_scale", self.time_scale),
                ("var_floor", self.var_floor),
            ],
        )?;
        if !(self.observed_fraction > 0.0 && self.observed_fraction <= 1.0) {
            return Err(format!(
                "latent-ode: observed_fraction must be in (0, 1], got {}",
                self.observed_fraction
            ));
        }
        if self.hamiltonian && self.norm_preserving {
            return Err(
                "latent-ode: hamiltonian and norm_preserving exclude each other (set one false)".into()
            );
        }
        let ranges = [
            ("oscillator_hz", Some(self.oscillator_hz)),
            ("texture_oscillator_hz", self.texture_oscillator_hz),
        ];
        for (name, range) in ranges {
            let Some([lo, hi]) = range else { continue };
            let off = lo == 0.0 && hi == 0.0;
            let on = lo > 0.0 && hi >= lo && hi.is_finite();
            if !(off || on) {
                return Err(format!("latent-ode: {name} must be [0, 0] or 0 < lo <= hi, got {:?}", [lo, hi]));
            }
        }
        Ok(())
    }
}
