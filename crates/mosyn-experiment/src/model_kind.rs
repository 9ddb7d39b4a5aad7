//! The three banded models by name: `latent-ode`, `vrnn` and `storn` on the command line, in `config.json`
//! and in `experiment.json`.

/// One of the three banded models.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum ModelKind {
    /// The banded latent ODE (Sec. 4.2).
    #[default]
    LatentOde,
    /// The banded VRNN (Sec. 5.1).
    Vrnn,
    /// The banded STORN (Sec. 5.2).
    Storn,
}

impl ModelKind {
    /// Every model, in the order experiments run them.
    pub const ALL: [ModelKind; 3] = [ModelKind::LatentOde, ModelKind::Vrnn, ModelKind::Storn];

    /// The name on the command line and in the files.
    pub fn name(self) -> &'static str {
        match self {
            ModelKind::LatentOde => "latent-ode",
            ModelKind::Vrnn => "vrnn",
            ModelKind::Storn => "storn",
        }
    }

    /// The name in prose: `latent ODE`, `VRNN`, `STORN`.
    pub fn label(self) -> &'static str {
        match self {
            ModelKind::LatentOde => "latent ODE",
            ModelKind::Vrnn => "VRNN",
            ModelKind::Storn => "STORN",
        }
    }

    /// Whether the model generates by feeding its own draws back (the VRNN and STORN): its samples are
    /// judged by those draws; the latent ODE's by its means, since its draws add independent noise to every
    /// frame.
    pub fn feeds_back_draws(self) -> bool {
        !matches!(self, ModelKind::LatentOde)
    }
}

impl std::fmt::Display for ModelKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for ModelKind {
    type Err = String;

    /// A model by its name; an unknown name is refused, naming the known ones.
    fn from_str(s: &str) -> Result<Self, String> {
        ModelKind::ALL.into_iter().find(|m| m.name() == s).ok_or_else(|| {
            let names: Vec<&str> = ModelKind::ALL.iter().map(|m| m.name()).collect();
            format!("unknown model '{s}': expected {}", names.join(", "))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_agree_with_clap_serde_and_from_str() {
        for m in ModelKind::ALL {
            let clap_name = clap::ValueEnum::to_possible_value(&m).unwrap().get_name().to_string();
            assert_eq!(clap_name, m.name());
            assert_eq!(serde_json::to_string(&m).unwrap(), format!("\"{}\"", m.name()));
            assert_eq!(m.name().parse::<ModelKind>(), Ok(m));
        }
        let e = "lstm".parse::<ModelKind>().unwrap_err();
        assert_eq!(e, "unknown model 'lstm': expected latent-ode, vrnn, storn");
    }
}
