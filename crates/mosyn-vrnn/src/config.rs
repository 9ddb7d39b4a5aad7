//! Hyperparameters of the banded VRNN, with presets from minutes-on-two-cores to larger than DVAE's.

use mosyn_elbo::{ModelConfig, check_config, check_non_negative};
use mosyn_nn::Activation;

/// The banded VRNN's hyperparameters (sizes are per band).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VrnnConfig {
    /// GRU state `h_t`.
    pub hidden: usize,
    /// Latent `z_t`.
    pub latent: usize,
    /// Width of the feature extractors `φ^x`, `φ^z`.
    pub features: usize,
    /// Hidden width of the prior, encoder and decoder MLPs.
    pub mlp_hidden: usize,
    /// Nonlinearity of the MLPs.
    pub activation: Activation,
    /// Smallest variance of every Gaussian (latent and output), added to a softplus.
    pub var_floor: f64,
    /// The base band's decoder predicts the change from its previous frame, `μ_t = x_{t-1} + μ(z_t, h_{t-1})`
    /// (texture bands are predicted outright; with one band the base is the motion). On in every preset; a config
    /// without the field (runs made before it) reads as off.
    #[serde(default)]
    pub residual: bool,
    /// With `residual`: learn per band and dimension how much of the previous frame the mean starts from
    /// (`mosyn_nn::recurrent::Carry`): below 1 the base band reverts towards the mean instead of drifting,
    /// above 0 a texture carries its last value over. On in every preset; off for configs without the field.
    #[serde(default)]
    pub carry: bool,
    /// With `carry`: the means also continue each band's last change, `a ⊙ (x_{t-1} - x_{t-2})` (`a` learned per
    /// band and dimension, from 0; `mosyn_nn::recurrent::Carry`), so that the noise of a draw moves the
    /// velocity rather than the pose. Off for configs without the field, and written only when on (so that
    /// configs of runs without it read and write as they were).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub velocity: bool,
    /// With `residual`: the base band's means start from a stationary linear autoregression of its last this
    /// many frames, `sum_i φ_i ⊙ x_{t-i}` per dimension (`mosyn_nn::Autoregression`), instead of the carry
    /// (`carry`, `velocity`), fitted by least squares to the motion of the training windows (with bands, their
    /// sum: a band is the motion filtered, and the motion's recursion holds for it) before training and not
    /// trained: the mean continues a motion and brakes it as the data do, so a draw's noise is filtered like the
    /// data's frame-to-frame changes and samples cannot drift away. The texture bands are predicted outright.
    /// Scored by the graph of candle ops, not the fused op; the carry limit does not apply. 8 in every preset;
    /// 0 (configs without the field, runs made before it was the default): off, the carry. Written only when on.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub autoregression: usize,
    /// With `autoregression`: what the motion's recursion leaves of the base band (its innovations, smooth where
    /// the base band is the motion low-passed) follows its own fitted autoregression of this many lags, a second
    /// factor of the base band's recursion (`mosyn_nn::Autoregression::with_innovations`), so that the base band
    /// is drawn as smoothly as the data move in it (docs/training.md, "Innovations"). Used with bands only: with
    /// one band the base band is the motion itself, whose innovations are nearly white, and the factor made the
    /// draws fold their limbs in long samples. 2 in every preset; 0 (none) in configs without the field. Written
    /// only when on.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub innovation_lags: usize,
    /// With `autoregression`: the decoder's means set a level the frames settle at, bounded by this many of
    /// each band's RMS values, instead of adding to the autoregression (`mosyn_nn::recurrent::Carry::with_level`;
    /// added, what the network adds is integrated and the samples fall). The head's mean is the level as a share
    /// of its bound (`mosyn_nn::recurrent::LevelForm::Share`), so it is learned at one scale in every band and
    /// dimension, and the texture heads' variances start at each texture's mean square in the first batch
    /// (`mosyn_nn::recurrent::init_head_variances`). 3 in every preset; 0 (configs without the field): off.
    /// Written only when on.
    #[serde(default, skip_serializing_if = "is_zero_f64")]
    pub level_bound: f64,
    /// The earlier form of `level_bound`, kept so that runs trained with it load and sample as trained: the
    /// head's mean is the level itself until it nears the bound (`mosyn_nn::recurrent::LevelForm::Ratio`), and
    /// where a band's RMS value is small (the finest textures) the network's first outputs saturate the bound
    /// and stay there. 0 (configs without the field): off. Written only when on.
    #[serde(default, skip_serializing_if = "is_zero_f64")]
    pub level: f64,
    /// Training only: the residual carry's previous frames are the data plus Gaussian noise of this many times
    /// each band's frame-to-frame RMS change (`mosyn_nn::recurrent::noisy_frames`), as generation carries the
    /// model's own draws over; the encoder and the scored frames stay the data (the GRU too, unless
    /// `noisy_recurrence`). 0.5 in every preset; 0 (configs without the field): the data.
    #[serde(default)]
    pub input_noise: f64,
    /// Training only: the texture bands' scale of that noise (`None`: `input_noise`, as for the base band). 0 in
    /// every preset (docs/notes/2026-12-21-model-defaults.md). Configs without the field read as `None`, as they
    /// were trained.
    #[serde(default)]
    pub texture_input_noise: Option<f64>,
    /// Training only, with `input_noise`: the GRU reads the fed frames too (`φ^x` of the noisy frames into its
    /// input gates), as generation feeds it the model's own draws; the encoder still reads the data it infers
    /// `z_t` from. Off, the recurrence only ever sees clean data. On in every preset; off for configs without the
    /// field.
    #[serde(default)]
    pub noisy_recurrence: bool,
    /// The base band's per-frame noise is correlated across its channels as what the trained model leaves of
    /// the training windows is (`mosyn_nn::NoiseCorrelation`, fitted after training, not trained): its frames
    /// are `N(mean, S R S)` in the likelihoods and the draws, where the heads' independent noise makes a body's
    /// joints tremble each on its own (docs/training.md, "Correlated noise"). On in every preset; off in configs
    /// without the field; written only when on.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub noise_correlation: bool,
    /// Generation only: each band's draws have at most, per dimension, the mean variance the trained heads give
    /// the training windows' frames (`mosyn_nn::recurrent::fit_variance_cap`, fitted after training, not
    /// trained; training, the likelihoods and the means are as without it). Fed back its own draws, a head meets
    /// states teacher forcing never showed it, where its variance can burst for many frames and the draws flail
    /// (docs/training.md, "The variance cap"). On in every preset; off in configs without the field; written only
    /// when on.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub variance_cap: bool,
}

fn is_zero(v: &usize) -> bool {
    *v == 0
}

fn is_zero_f64(v: &f64) -> bool {
    *v == 0.0
}

impl Default for VrnnConfig {
    /// Small sizes that train in minutes on two cores.
    fn default() -> Self {
        VrnnConfig {
            hidden: 64,
            latent: 8,
            features: 32,
            mlp_hidden: 32,
            activation: Activation::Tanh,
            var_floor: 1e-4,
            residual: true,
            carry: true,
            velocity: false,
            autoregression: 8,
            innovation_lags: 2,
            level_bound: 3.0,
            level: 0.0,
            input_noise: 0.5,
            texture_input_noise: Some(0.0),
            noisy_recurrence: true,
            noise_correlation: true,
            variance_cap: true,
        }
    }
}

impl VrnnConfig {
    /// DVAE-style sizes (Girin et al.): recurrent state 64, latent 16.
    pub fn dvae() -> Self {
        VrnnConfig { hidden: 64, latent: 16, features: 64, mlp_hidden: 64, ..Self::default() }
    }

    /// Larger: state 256, latent 32.
    pub fn large() -> Self {
        VrnnConfig { hidden: 256, latent: 32, features: 128, mlp_hidden: 128, ..Self::default() }
    }

    /// A preset by name: `small` (the default), `dvae`, `large`.
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "small" => Some(Self::default()),
            "dvae" => Some(Self::dvae()),
            "large" => Some(Self::large()),
            _ => None,
        }
    }
}

impl ModelConfig for VrnnConfig {
    fn validate(&self) -> Result<(), String> {
        check_config(
            "vrnn",
            &[
                ("hidden", self.hidden),
                ("latent", self.latent),
                ("features", self.features),
                ("mlp_hidden", self.mlp_hidden),
            ],
            &[("var_floor", self.var_floor)],
        )?;
        let texture = self.texture_input_noise.unwrap_or(0.0);
        check_non_negative("vrnn", &[("input_noise", self.input_noise), ("texture_input_noise", texture)])?;
        mosyn_nn::recurrent::check_carry_fields(
            "vrnn",
            self.residual,
            self.autoregression,
            self.level_bound,
            self.level,
            self.innovation_lags,
        )
    }
}

impl VrnnConfig {
    /// Per band, the scale of the fed-back noise in training ([`mosyn_nn::recurrent::noise_scales`]).
    pub fn noise_scales(&self, bands: usize) -> Vec<f64> {
        mosyn_nn::recurrent::noise_scales(bands, self.input_noise, self.texture_input_noise)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The presets feed noise to the base band's carry only; a config written before the field (read as `None`)
    /// feeds every band, as it was trained; a negative scale is refused by name.
    #[test]
    fn texture_noise_by_preset_and_by_old_configs() {
        for name in ["small", "dvae", "large"] {
            assert_eq!(VrnnConfig::preset(name).unwrap().noise_scales(3), [0.5, 0.0, 0.0], "{name}");
        }
        assert_eq!(VrnnConfig::default().noise_scales(1), [0.5]);
        let old: VrnnConfig =
            serde_json::from_str(r#"{"input_noise": 0.5, "residual": true, "carry": true}"#).unwrap();
        assert_eq!((old.texture_input_noise, old.noise_scales(3)), (None, vec![0.5; 3]));
        let off = VrnnConfig { input_noise: 0.0, ..VrnnConfig::default() };
        assert_eq!(off.noise_scales(3), [0.0; 3]);
        assert!(!old.noisy_recurrence && VrnnConfig::dvae().noisy_recurrence);
        let bad = VrnnConfig { texture_input_noise: Some(-0.1), ..VrnnConfig::default() };
        assert!(bad.validate().unwrap_err().contains("texture_input_noise"));
    }

    /// The autoregression's fields (with its innovations and the correlated noise): on in every preset and
    /// written; a config without them (a run made before they were the default) reads as off, the carry, and
    /// writes back without them; bad values refused by name;
    /// a config of the earlier level form reads as it was written.
    #[test]
    fn the_autoregression_is_on_in_the_presets_off_in_earlier_configs_and_checked() {
        for name in ["small", "dvae", "large"] {
            let p = VrnnConfig::preset(name).unwrap();
            assert_eq!((p.autoregression, p.level_bound, p.level), (8, 3.0, 0.0), "{name}");
            assert_eq!((p.innovation_lags, p.noise_correlation, p.variance_cap), (2, true, true), "{name}");
            assert!(p.validate().is_ok(), "{name}");
        }
        let before: VrnnConfig =
            serde_json::from_str(r#"{"input_noise": 0.5, "residual": true, "carry": true}"#).unwrap();
        assert_eq!((before.autoregression, before.level_bound, before.level), (0, 0.0, 0.0));
        assert_eq!((before.innovation_lags, before.noise_correlation), (0, false));
        let written = serde_json::to_string(&before).unwrap();
        assert!(!written.contains("autoregression") && !written.contains("level"), "{written}");
        let on = VrnnConfig::default();
        let back: VrnnConfig = serde_json::from_str(&serde_json::to_string(&on).unwrap()).unwrap();
        assert_eq!((back.autoregression, back.level_bound, back.level), (8, 3.0, 0.0));
        assert_eq!((before.innovation_lags, back.innovation_lags), (0, on.innovation_lags));
        assert!(!written.contains("innovation") && !written.contains("variance_cap"), "{written}");
        assert!(!before.variance_cap && back.variance_cap);
        let earlier: VrnnConfig =
            serde_json::from_str(r#"{"residual": true, "autoregression": 8, "level": 3.0}"#).unwrap();
        assert!(earlier.validate().is_ok());
        assert_eq!((earlier.level_bound, earlier.level), (0.0, 3.0));
        let cases = [
            (VrnnConfig { autoregression: 65, ..on.clone() }, "64 lags"),
            (VrnnConfig { innovation_lags: 17, ..on.clone() }, "16 or fewer"),
            (VrnnConfig { residual: false, ..on.clone() }, "needs residual"),
            (VrnnConfig { level_bound: -1.0, ..on.clone() }, "level_bound"),
            (VrnnConfig { level_bound: f64::NAN, ..on.clone() }, "level_bound"),
            (VrnnConfig { level: 3.0, ..on.clone() }, "exclude each other"),
            (VrnnConfig { autoregression: 0, ..on.clone() }, "level_bound needs autoregression"),
            (VrnnConfig { level: -1.0, ..earlier.clone() }, "level"),
        ];
        for (cfg, want) in cases {
            let err = cfg.validate().unwrap_err();
            assert!(err.contains(want), "{err}");
        }
    }
}
