//! `benchmark.json` (`mosyn benchmark`): the CMU protocol's scores of zero velocity and of a run, per action
//! and method, with the windows they were measured on.

use std::collections::BTreeMap;
use std::path::PathBuf;

use mosyn_eval::protocol::Protocol;
use mosyn_eval::stochastic::Stochastic;
use mosyn_experiment::ModelKind;

/// A predictor the benchmark scores; its key in the record's per-action tables is [`Method::key`]
/// (`zero-velocity`, `vrnn mean of 50`, `vrnn best of 50`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// The last context frame, held.
    ZeroVelocity,
    /// The linear reference of `lags` frames (`mosyn_eval::linear`), fitted to the data folder's training takes.
    Linear {
        /// Its lags.
        lags: usize,
    },
    /// The mean of a model's `samples` continuations.
    Mean {
        /// The model.
        model: ModelKind,
        /// Continuations averaged.
        samples: usize,
    },
    /// Per window, the one of a model's `samples` continuations with the least mean error.
    Best {
        /// The model.
        model: ModelKind,
        /// Continuations to choose from.
        samples: usize,
    },
}

impl Method {
    /// The method's key in the record.
    pub fn key(self) -> String {
        match self {
            Method::ZeroVelocity => "zero-velocity".to_string(),
            Method::Linear { lags } => format!("linear AR({lags})"),
            Method::Mean { model, samples } => format!("{model} mean of {samples}"),
            Method::Best { model, samples } => format!("{model} best of {samples}"),
        }
    }

    /// The method a key names (`None` for a key no method writes).
    pub fn parse(key: &str) -> Option<Method> {
        if key == "zero-velocity" {
            return Some(Method::ZeroVelocity);
        }
        if let Some(lags) = key.strip_prefix("linear AR(").and_then(|r| r.strip_suffix(')')) {
            return Some(Method::Linear { lags: lags.parse().ok()? });
        }
        let (model, rest) = key.split_once(' ')?;
        let model = model.parse().ok()?;
        if let Some(n) = rest.strip_prefix("mean of ") {
            return Some(Method::Mean { model, samples: n.parse().ok()? });
        }
        let n = rest.strip_prefix("best of ")?;
        Some(Method::Best { model, samples: n.parse().ok()? })
    }

    /// Whether it is the mean of a model's continuations.
    pub fn is_mean(self) -> bool {
        matches!(self, Method::Mean { .. })
    }

    /// Whether it is the best of a model's continuations.
    pub fn is_best(self) -> bool {
        matches!(self, Method::Best { .. })
    }
}

/// MMADE, MMFDE and the mean number of pseudo ground truths per window of one action.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Multimodal {
    /// The best continuation's ADE against every pseudo ground truth, averaged.
    pub mmade: f64,
    /// The same of FDE.
    pub mmfde: f64,
    /// Pseudo ground truths per window.
    pub pseudo_per_window: f64,
}

/// NPSS and per-frame MPJPE (mm) of one method on one action.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NpssMpjpe {
    /// The power-spectrum distance over the predicted frames.
    pub npss: f64,
    /// Mean per-joint position error at every predicted frame, millimetres.
    pub mpjpe: Vec<f64>,
}

/// Where one action's windows lie in its test take.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ActionWindowsRecord {
    /// Frames of the take (after downsampling).
    pub frames: usize,
    /// First frame of every window.
    pub starts: Vec<usize>,
}

/// What `mosyn benchmark` writes.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BenchmarkRecord {
    /// The protocol's settings.
    pub protocol: Protocol,
    /// The data folder.
    pub data: PathBuf,
    /// The run scored, if any.
    pub run: Option<PathBuf>,
    /// Its model.
    pub model: Option<ModelKind>,
    /// The reported horizons' indices into the per-frame errors.
    pub reported_frames: Vec<usize>,
    /// Their labels, milliseconds.
    pub reported_ms: Vec<u32>,
    /// Every action's windows.
    pub windows: BTreeMap<String, ActionWindowsRecord>,
    /// Actions without a test file.
    pub absent: Vec<String>,
    /// `action -> method key -> ` the Euler-angle error at every predicted frame.
    pub errors: BTreeMap<String, BTreeMap<String, Vec<f64>>>,
    /// `action ->` APD, ADE and FDE of the run's continuations.
    pub stochastic: BTreeMap<String, Stochastic>,
    /// `action ->` MMADE and MMFDE of the run's continuations.
    pub multimodal: BTreeMap<String, Multimodal>,
    /// The pseudo ground truths' distance threshold.
    pub mm_threshold: f64,
    /// The recurrent models' carry limit while predicting (`None`: as learned).
    #[serde(default)]
    pub carry_limit: Option<f64>,
    /// Whether a banded recurrent model predicted with its texture bands at their means (false in files written
    /// before the choice, whose textures were drawn; written only when set).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub texture_means: bool,
    /// `action -> method key ->` NPSS and MPJPE.
    pub npss_mpjpe: BTreeMap<String, BTreeMap<String, NpssMpjpe>>,
}

impl BenchmarkRecord {
    /// Per action, the per-frame errors of the first method `pick` accepts.
    pub fn errors_of(&self, pick: impl Fn(Method) -> bool) -> BTreeMap<String, Vec<f64>> {
        self.errors.iter().filter_map(|(a, m)| Some((a.clone(), find(m, &pick)?.clone()))).collect()
    }

    /// Per action, NPSS and MPJPE of the first method `pick` accepts.
    pub fn npss_mpjpe_of(&self, pick: impl Fn(Method) -> bool) -> BTreeMap<String, &NpssMpjpe> {
        self.npss_mpjpe.iter().filter_map(|(a, m)| Some((a.clone(), find(m, &pick)?))).collect()
    }

    /// The number of continuations the run's mean prediction averages.
    pub fn samples(&self) -> Option<usize> {
        self.errors.values().flat_map(|m| m.keys()).find_map(|k| match Method::parse(k)? {
            Method::Mean { samples, .. } => Some(samples),
            _ => None,
        })
    }
}

fn find<'a, T>(methods: &'a BTreeMap<String, T>, pick: &impl Fn(Method) -> bool) -> Option<&'a T> {
    methods.iter().find(|(k, _)| Method::parse(k).is_some_and(pick)).map(|(_, v)| v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn method_keys_round_trip() {
        for m in [
            Method::ZeroVelocity,
            Method::Linear { lags: 8 },
            Method::Mean { model: ModelKind::LatentOde, samples: 50 },
            Method::Best { model: ModelKind::Storn, samples: 16 },
        ] {
            assert_eq!(Method::parse(&m.key()), Some(m));
        }
        assert_eq!(Method::Mean { model: ModelKind::Vrnn, samples: 50 }.key(), "vrnn mean of 50");
        assert_eq!(Method::Linear { lags: 8 }.key(), "linear AR(8)");
        assert_eq!(Method::parse("linear AR(x)"), None);
        assert_eq!(Method::parse("lstm mean of 3"), None);
        assert_eq!(Method::parse("vrnn median of 3"), None);
    }
}
