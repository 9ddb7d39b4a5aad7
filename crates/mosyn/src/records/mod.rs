//! The files the commands write into a run folder, as the types they are written from and read back as:
//! `eval.json` ([`EvalRecord`]), `benchmark.json` ([`BenchmarkRecord`]), `motion_stats.json`
//! ([`MotionRecord`]) and `prediction.json` ([`PredictionRecord`]). `mosyn report` reads these same types.

mod benchmark;
mod eval;
mod motion;
mod prediction;

use std::path::Path;

use anyhow::{Context, Result};

pub use benchmark::{ActionWindowsRecord, BenchmarkRecord, Method, Multimodal, NpssMpjpe};
pub use eval::EvalRecord;
pub use motion::{BodyRecord, JointMotion, MotionKind, MotionRecord};
pub use prediction::PredictionRecord;

/// The record in the JSON file at `path`, `None` when there is no such file; a file that cannot be read or is
/// not that record is an error naming it.
pub fn read<T: serde::de::DeserializeOwned>(path: &Path) -> Result<Option<T>> {
    if !path.is_file() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))?;
    let v = serde_json::from_str(&text).with_context(|| format!("{}: not a valid record", path.display()))?;
    Ok(Some(v))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The records of a run written before these types existed (`fixtures/runs/records-80526c1`, a quick
    /// experiment's VRNN k=3) read back, and write back field for field (a tail now also names its carry limit).
    #[test]
    fn records_written_before_keep_loading() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/runs/records-80526c1");
        fn back<T: serde::de::DeserializeOwned + serde::Serialize>(path: &Path) -> (T, serde_json::Value) {
            let r: T = read(path).unwrap_or_else(|e| panic!("{e:#}")).expect("there");
            let json = serde_json::to_value(&r).unwrap();
            (r, json)
        }
        let written = |f: &str| -> serde_json::Value {
            serde_json::from_str(&std::fs::read_to_string(dir.join(f)).unwrap()).unwrap()
        };
        let (eval, json) = back::<EvalRecord>(&dir.join("eval.json"));
        assert_eq!(
            (eval.model, eval.bands, eval.test.latent_units),
            (mosyn_experiment::ModelKind::Vrnn, 3, Some(8))
        );
        assert_eq!(json, written("eval.json"));
        let (bench, json) = back::<BenchmarkRecord>(&dir.join("benchmark.json"));
        assert_eq!(json, written("benchmark.json"));
        assert_eq!(bench.samples(), Some(50));
        let mean = bench.errors_of(Method::is_mean);
        let zv = bench.errors_of(|m| m == Method::ZeroVelocity);
        assert_eq!((mean.len(), zv.len()), (6, 6));
        assert!(mean["walking"].len() == 25 && mean["walking"] != zv["walking"]);
        let (motion, mut json) = back::<MotionRecord>(&dir.join("motion_stats.json"));
        let tail = motion.tail.as_ref().expect("a tail");
        assert_eq!((tail.frames, motion.carry_limit), (Some(128), Some(0.985)));
        assert!(
            motion.of(MotionKind::Draws).is_some()
                && motion.body.as_ref().unwrap().of(MotionKind::Means).is_some()
        );
        json["tail"].as_object_mut().unwrap().remove("carry_limit");
        assert_eq!(json, written("motion_stats.json"));
        let (p, json) = back::<PredictionRecord>(&dir.join("prediction.json"));
        assert_eq!((p.take.as_str(), p.context), ("walking_1", 25));
        assert_eq!(json, written("prediction.json"));
        let (s, _) = back::<mosyn_train::TrainSummary>(&dir.join("summary.json"));
        assert!(s.seconds > 0.0);
        // A file that is not the record is one error naming it.
        let e = read::<EvalRecord>(&dir.join("prediction.json")).unwrap_err();
        assert!(format!("{e:#}").contains("prediction.json: not a valid record"), "{e:#}");
        assert!(read::<EvalRecord>(&dir.join("absent.json")).unwrap().is_none());
    }
}
