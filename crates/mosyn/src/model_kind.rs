//! The models the command line knows, in one place: their names, size presets and configuration types.

use mosyn_elbo::BandElbo;
use mosyn_latent_ode::{LatentOde, LatentOdeConfig};
use mosyn_storn::{Storn, StornConfig};
use mosyn_vrnn::{Vrnn, VrnnConfig};

pub use mosyn_experiment::ModelKind;

/// A model size preset (`--preset`); which ones a model has: [`presets`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Preset {
    /// Every model's default: minutes on two cores.
    Small,
    /// Latent ODE: the paper's sizes (latent 96, widths 128).
    Paper,
    /// Latent ODE: the seed code's sizes.
    Seed,
    /// VRNN, STORN: DVAE's sizes (Girin et al.).
    Dvae,
    /// VRNN, STORN: larger than DVAE's.
    Large,
}

impl Preset {
    /// The preset's name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Preset::Small => "small",
            Preset::Paper => "paper",
            Preset::Seed => "seed",
            Preset::Dvae => "dvae",
            Preset::Large => "large",
        }
    }
}

/// The size presets `kind` has.
pub fn presets(kind: ModelKind) -> &'static [Preset] {
    match kind {
        ModelKind::LatentOde => &[Preset::Small, Preset::Paper, Preset::Seed],
        ModelKind::Vrnn | ModelKind::Storn => &[Preset::Small, Preset::Dvae, Preset::Large],
    }
}

/// A model's configuration, tagged by its model.
#[derive(Debug, Clone, PartialEq)]
pub enum ModelConfig {
    /// [`LatentOde`]'s.
    LatentOde(LatentOdeConfig),
    /// [`Vrnn`]'s.
    Vrnn(VrnnConfig),
    /// [`Storn`]'s.
    Storn(StornConfig),
}

impl Default for ModelConfig {
    fn default() -> Self {
        ModelConfig::default_of(ModelKind::default())
    }
}

impl ModelConfig {
    /// `kind`'s default configuration (its `small` preset).
    pub fn default_of(kind: ModelKind) -> ModelConfig {
        match kind {
            ModelKind::LatentOde => ModelConfig::LatentOde(LatentOdeConfig::default()),
            ModelKind::Vrnn => ModelConfig::Vrnn(VrnnConfig::default()),
            ModelKind::Storn => ModelConfig::Storn(StornConfig::default()),
        }
    }

    /// `kind`'s configuration at `preset`; a preset the model does not have is refused, naming those it has.
    pub fn preset(kind: ModelKind, preset: Preset) -> Result<ModelConfig, String> {
        let cfg = match kind {
            ModelKind::LatentOde => LatentOdeConfig::preset(preset.name()).map(ModelConfig::LatentOde),
            ModelKind::Vrnn => VrnnConfig::preset(preset.name()).map(ModelConfig::Vrnn),
            ModelKind::Storn => StornConfig::preset(preset.name()).map(ModelConfig::Storn),
        };
        cfg.ok_or_else(|| {
            let names: Vec<&str> = presets(kind).iter().map(|p| p.name()).collect();
            format!("{} has no preset '{}': expected {}", kind.name(), preset.name(), names.join(", "))
        })
    }

    /// Whose configuration this is.
    pub fn kind(&self) -> ModelKind {
        match self {
            ModelConfig::LatentOde(_) => ModelKind::LatentOde,
            ModelConfig::Vrnn(_) => ModelKind::Vrnn,
            ModelConfig::Storn(_) => ModelKind::Storn,
        }
    }

    /// `kind`'s configuration from its JSON object in `config.json`: fields it leaves out take their serde
    /// defaults (as runs written before a field were trained), an empty object (or none) is the model's
    /// default, and an unknown field is refused.
    pub fn from_json(kind: ModelKind, value: serde_json::Value) -> serde_json::Result<Self> {
        let empty = value.is_null() || value.as_object().is_some_and(serde_json::Map::is_empty);
        if empty {
            return Ok(ModelConfig::default_of(kind));
        }
        Ok(match kind {
            ModelKind::LatentOde => ModelConfig::LatentOde(serde_json::from_value(value)?),
            ModelKind::Vrnn => ModelConfig::Vrnn(serde_json::from_value(value)?),
            ModelKind::Storn => ModelConfig::Storn(serde_json::from_value(value)?),
        })
    }

    /// The JSON object `config.json` holds as `model_config`.
    pub fn to_json(&self) -> serde_json::Value {
        let v = match self {
            ModelConfig::LatentOde(c) => serde_json::to_value(c),
            ModelConfig::Vrnn(c) => serde_json::to_value(c),
            ModelConfig::Storn(c) => serde_json::to_value(c),
        };
        v.expect("a model configuration is plain data")
    }
}

/// A model the command line runs: where its configuration sits in [`ModelConfig`].
pub trait Registered: BandElbo {
    /// The model's kind.
    const KIND: ModelKind;
    /// Its configuration, when `c` is one of its.
    fn config(c: &ModelConfig) -> Option<&Self::Config>;
}

impl Registered for LatentOde {
    const KIND: ModelKind = ModelKind::LatentOde;
    fn config(c: &ModelConfig) -> Option<&LatentOdeConfig> {
        match c {
            ModelConfig::LatentOde(c) => Some(c),
            _ => None,
        }
    }
}

impl Registered for Vrnn {
    const KIND: ModelKind = ModelKind::Vrnn;
    fn config(c: &ModelConfig) -> Option<&VrnnConfig> {
        match c {
            ModelConfig::Vrnn(c) => Some(c),
            _ => None,
        }
    }
}

impl Registered for Storn {
    const KIND: ModelKind = ModelKind::Storn;
    fn config(c: &ModelConfig) -> Option<&StornConfig> {
        match c {
            ModelConfig::Storn(c) => Some(c),
            _ => None,
        }
    }
}

/// Runs `$body` with `$M` bound to the model type of the [`ModelKind`] `$kind`.
macro_rules! with_model {
    ($kind:expr, $M:ident => $body:expr) => {
        match $kind {
            $crate::model_kind::ModelKind::LatentOde => {
                type $M = mosyn_latent_ode::LatentOde;
                $body
            }
            $crate::model_kind::ModelKind::Vrnn => {
                type $M = mosyn_vrnn::Vrnn;
                $body
            }
            $crate::model_kind::ModelKind::Storn => {
                type $M = mosyn_storn::Storn;
                $body
            }
        }
    };
}
pub(crate) use with_model;

#[cfg(test)]
mod tests {
    use super::*;

    /// Every model's presets build, its name round-trips through serde, and a preset it lacks is refused by name.
    #[test]
    fn kinds_presets_and_names() {
        for kind in ModelKind::ALL {
            for &p in presets(kind) {
                assert_eq!(ModelConfig::preset(kind, p).unwrap().kind(), kind);
            }
            let json = serde_json::to_value(kind).unwrap();
            assert_eq!(json, serde_json::Value::from(kind.name()));
            assert_eq!(serde_json::from_value::<ModelKind>(json).unwrap(), kind);
            let back = ModelConfig::from_json(kind, ModelConfig::default_of(kind).to_json()).unwrap();
            assert_eq!(back, ModelConfig::default_of(kind));
        }
        assert_eq!(
            ModelConfig::preset(ModelKind::Vrnn, Preset::Small).unwrap(),
            ModelConfig::default_of(ModelKind::Vrnn)
        );
        let e = ModelConfig::preset(ModelKind::Vrnn, Preset::Paper).unwrap_err();
        assert!(e.contains("vrnn has no preset 'paper': expected small, dvae, large"), "{e}");
        assert!(ModelConfig::from_json(ModelKind::Storn, serde_json::json!({"latent_size": 3})).is_err());
    }
}
