//! The results of an experiment folder (`cargo xtask experiment`): every run's files read back, aggregated per
//! model x band count over seeds (mean, sample standard deviation, the values), checked for completeness and
//! finiteness, as the `results.json` value that the markdown report and the figures are drawn from.

pub mod figures;
pub mod markdown;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde_json::{Value, json};

/// Mean, sample standard deviation (0 for one value) and the values over seeds.
#[derive(Debug, Clone, PartialEq)]
pub struct Stat {
    /// The mean.
    pub mean: f64,
    /// The sample standard deviation.
    pub std: f64,
    /// The values, one per seed.
    pub values: Vec<f64>,
}

impl Stat {
    /// The statistic of `values` (`None` when empty).
    pub fn of(values: Vec<f64>) -> Option<Stat> {
        if values.is_empty() {
            return None;
        }
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let std = if values.len() > 1 {
            (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
        } else {
            0.0
        };
        Some(Stat { mean, std, values })
    }

    /// As JSON: `{"mean", "std", "values"}`.
    pub fn to_json(&self) -> Value {
        json!({ "mean": self.mean, "std": self.std, "values": self.values })
    }

    /// `mean ± std` (just the mean for one value).
    pub fn show(&self, decimals: usize) -> String {
        if self.values.len() > 1 {
            format!("{:.d$} ± {:.d$}", self.mean, self.std, d = decimals)
        } else {
            format!("{:.d$}", self.mean, d = decimals)
        }
    }
}

/// The files of one run, as written by `mosyn train / eval / benchmark / sample`.
#[derive(Debug, Clone)]
pub struct RunFiles {
    /// `model-kK-sS`.
    pub id: String,
    /// Model name.
    pub model: String,
    /// Band count.
    pub bands: usize,
    /// Seed.
    pub seed: u64,
    /// The run folder.
    pub dir: PathBuf,
    /// `config.json`.
    pub config: Option<Value>,
    /// `summary.json`.
    pub summary: Option<Value>,
    /// `eval.json`.
    pub eval: Option<Value>,
    /// `benchmark.json`.
    pub benchmark: Option<Value>,
    /// `samples/motion_stats.json`.
    pub motion: Option<Value>,
    /// `samples_short/motion_stats.json` (the same at the training windows' length).
    pub motion_short: Option<Value>,
    /// `samples_long/motion_stats.json` (long samples, with their last frames measured as `tail`).
    pub motion_long: Option<Value>,
}

fn read_json(path: &Path) -> Result<Option<Value>> {
    if !path.is_file() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))?;
    let v = serde_json::from_str(&text).with_context(|| format!("{}: not valid JSON", path.display()))?;
    Ok(Some(v))
}

/// Reads `experiment.json` and the files of every run it lists.
pub fn load(dir: &Path) -> Result<(Value, Vec<RunFiles>)> {
    let path = dir.join("experiment.json");
    let exp = read_json(&path)?
        .with_context(|| format!("{}: not found (run `cargo xtask experiment` first)", path.display()))?;
    let runs = exp["runs"].as_array().with_context(|| format!("{}: no \"runs\" list", path.display()))?;
    let mut out = Vec::new();
    for (i, r) in runs.iter().enumerate() {
        let field =
            |k: &str| r.get(k).with_context(|| format!("{}: runs[{i}] has no \"{k}\"", path.display()));
        let id = field("id")?.as_str().unwrap_or_default().to_string();
        let model = field("model")?.as_str().unwrap_or_default().to_string();
        let bands = field("bands")?.as_u64().unwrap_or(0) as usize;
        let seed = field("seed")?.as_u64().unwrap_or(0);
        let run_dir = dir.join("runs").join(&id);
        out.push(RunFiles {
            config: read_json(&run_dir.join("config.json"))?,
            summary: read_json(&run_dir.join("summary.json"))?,
            eval: read_json(&run_dir.join("eval.json"))?,
            benchmark: read_json(&run_dir.join("benchmark.json"))?,
            motion: read_json(&run_dir.join("samples/motion_stats.json"))?,
            motion_short: read_json(&run_dir.join("samples_short/motion_stats.json"))?,
            motion_long: read_json(&run_dir.join("samples_long/motion_stats.json"))?,
            id,
            model,
            bands,
            seed,
            dir: run_dir,
        });
    }
    Ok((exp, out))
}

/// One kind of a `motion_stats.json` (`means` or `draws`); files from before both were recorded have only
/// `samples` (the means).
fn motion_kind<'a>(m: &'a Value, kind: &str) -> &'a Value {
    if kind == "means" && m.get("means").is_none() { &m["samples"] } else { &m[kind] }
}

fn num(v: &Value) -> Option<f64> {
    v.as_f64()
}

fn nums(v: &Value) -> Vec<f64> {
    v.as_array().map(|a| a.iter().filter_map(num).collect()).unwrap_or_default()
}

/// The benchmark's per-frame errors of the method whose name ends with `suffix` (`" mean of N"`), per action.
fn method_errors(bench: &Value, suffix: &str) -> BTreeMap<String, Vec<f64>> {
    let mut out = BTreeMap::new();
    if let Some(actions) = bench["errors"].as_object() {
        for (action, methods) in actions {
            if let Some((_, e)) = methods.as_object().and_then(|m| m.iter().find(|(k, _)| k.contains(suffix)))
            {
                out.insert(action.clone(), nums(e));
            }
        }
    }
    out
}

/// NPSS (averaged over actions) and per-frame MPJPE (per action) of the method whose name contains `pat`.
fn npss_mpjpe(bench: &Value, pat: &str) -> (Option<f64>, BTreeMap<String, Vec<f64>>) {
    let (mut npss, mut mpjpe) = (Vec::new(), BTreeMap::new());
    if let Some(actions) = bench["npss_mpjpe"].as_object() {
        for (action, methods) in actions {
            if let Some((_, x)) = methods.as_object().and_then(|m| m.iter().find(|(k, _)| k.contains(pat))) {
                npss.extend(num(&x["npss"]));
                mpjpe.insert(action.clone(), nums(&x["mpjpe"]));
            }
        }
    }
    let n = (!npss.is_empty()).then(|| npss.iter().sum::<f64>() / npss.len() as f64);
    (n, mpjpe)
}

/// Element-wise statistics of equally long vectors (one per seed).
fn stats_of(vectors: &[Vec<f64>]) -> Vec<Stat> {
    let n = vectors.iter().map(Vec::len).min().unwrap_or(0);
    (0..n).filter_map(|i| Stat::of(vectors.iter().map(|v| v[i]).collect())).collect()
}

fn stats_json(s: &[Stat]) -> Value {
    Value::Array(s.iter().map(Stat::to_json).collect())
}

fn opt_stat(values: Vec<f64>) -> Value {
    Stat::of(values).map_or(Value::Null, |s| s.to_json())
}

/// Per-action errors (`action -> per-frame errors`) of several seeds as per-action statistics and the average
/// over actions (per frame).
fn prediction(per_seed: &[BTreeMap<String, Vec<f64>>]) -> Value {
    let actions: Vec<String> = per_seed.first().map(|m| m.keys().cloned().collect()).unwrap_or_default();
    let mut by_action = serde_json::Map::new();
    for a in &actions {
        let v: Vec<Vec<f64>> = per_seed.iter().filter_map(|m| m.get(a).cloned()).collect();
        by_action.insert(a.clone(), stats_json(&stats_of(&v)));
    }
    let averages: Vec<Vec<f64>> = per_seed
        .iter()
        .map(|m| {
            let n = m.values().map(Vec::len).min().unwrap_or(0);
            (0..n).map(|i| m.values().map(|e| e[i]).sum::<f64>() / m.len().max(1) as f64).collect()
        })
        .collect();
    json!({ "actions": by_action, "average": stats_json(&stats_of(&averages)) })
}

/// One row: every metric of one model x band count over its seeds.
fn row(model: &str, bands: usize, runs: &[&RunFiles]) -> Value {
    let test = |k: &str| -> Vec<f64> {
        runs.iter().filter_map(|r| r.eval.as_ref().and_then(|e| num(&e["test"][k]))).collect()
    };
    let per_band = |k: &str| -> Vec<Vec<f64>> {
        runs.iter().filter_map(|r| r.eval.as_ref().map(|e| nums(&e["test"][k]))).collect()
    };
    let benches: Vec<&Value> = runs.iter().filter_map(|r| r.benchmark.as_ref()).collect();
    let mean_pred: Vec<_> = benches.iter().map(|b| method_errors(b, " mean of ")).collect();
    let best_pred: Vec<_> = benches.iter().map(|b| method_errors(b, " best of ")).collect();
    // Per seed, the mean over actions of `benchmark.json`'s `section.<action>.key`.
    let over_actions = |section: &str, k: &str| -> Vec<f64> {
        benches
            .iter()
            .filter_map(|b| {
                let m = b[section].as_object()?;
                let v: Vec<f64> = m.values().filter_map(|a| num(&a[k])).collect();
                (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
            })
            .collect()
    };
    let short: Vec<&Value> = runs.iter().filter_map(|r| r.motion_short.as_ref()).collect();
    let long: Vec<&Value> = runs.iter().filter_map(|r| r.motion_long.as_ref()).collect();
    let long_tail: Vec<&Value> = long.iter().filter_map(|m| m.get("tail").filter(|t| !t.is_null())).collect();
    let medium: Vec<&Value> = runs.iter().filter_map(|r| r.motion.as_ref()).collect();
    // The generated frames' movement against the test windows': of the means and of the ancestral draws.
    let movement = |motions: &[&Value], kind: &str| -> Value {
        let ratio = |k: &str| -> Vec<f64> {
            motions
                .iter()
                .filter_map(|m| Some(num(&motion_kind(m, kind)[k])? / num(&m["reference"][k])?))
                .collect()
        };
        let energy: Vec<Vec<f64>> = motions
            .iter()
            .map(|m| {
                nums(&motion_kind(m, kind)["band_energy"])
                    .iter()
                    .zip(nums(&m["reference"]["band_energy"]))
                    .map(|(s, r)| s / r)
                    .collect()
            })
            .filter(|e: &Vec<f64>| !e.is_empty())
            .collect();
        // `[block][band]` ratios over seeds (runs whose stats have no blocks, made before them, left out).
        let blocks: Vec<Vec<Vec<f64>>> = motions
            .iter()
            .map(|m| {
                let (g, r) =
                    (&motion_kind(m, kind)["band_energy_by_block"], &m["reference"]["band_energy_by_block"]);
                let (g, r) =
                    (g.as_array().cloned().unwrap_or_default(), r.as_array().cloned().unwrap_or_default());
                g.iter()
                    .zip(&r)
                    .map(|(g, r)| nums(g).iter().zip(nums(r)).map(|(g, r)| g / r).collect())
                    .collect()
            })
            .filter(|b: &Vec<Vec<f64>>| !b.is_empty())
            .collect();
        let n_blocks = blocks.iter().map(Vec::len).min().unwrap_or(0);
        let by_block: Vec<Value> = (0..n_blocks)
            .map(|b| stats_json(&stats_of(&blocks.iter().map(|s| s[b].clone()).collect::<Vec<_>>())))
            .collect();
        // What a viewer sees (`body`): the samples' values and the test windows', per seed.
        let body = |k: &str, of: &str| -> Value {
            opt_stat(motions.iter().filter_map(|m| num(&m["body"][of][k])).collect())
        };
        let body_json = json!({
            "lean_mean": body("lean_mean", kind),
            "lean_mean_ref": body("lean_mean", "reference"),
            "fallen_share": body("fallen_share", kind),
            "fallen_share_ref": body("fallen_share", "reference"),
            "below_floor_share": body("below_floor_share", kind),
            "below_floor_share_ref": body("below_floor_share", "reference"),
            "foot_slide": body("foot_slide", kind),
            "foot_slide_ref": body("foot_slide", "reference"),
            "still_share": body("still_share", kind),
            "still_share_ref": body("still_share", "reference"),
            "odd_bend_share": body("odd_bend_share", kind),
            "odd_bend_share_ref": body("odd_bend_share", "reference"),
            "jitter": body("jitter", kind),
            "jitter_ref": body("jitter", "reference"),
        });
        json!({
            "body": body_json,
            "speed_ratio": opt_stat(ratio("speed")),
            "variance_ratio": opt_stat(ratio("variance")),
            "band_energy_ratio": stats_json(&stats_of(&energy)),
            "block": motions.iter().find_map(|m| m["reference"]["block"].as_u64()),
            "band_energy_by_block_ratio": by_block,
        })
    };
    let samples = benches.first().and_then(|b| {
        b["errors"]
            .as_object()?
            .values()
            .next()?
            .as_object()?
            .keys()
            .find_map(|k| k.rsplit_once(" mean of ").and_then(|(_, n)| n.parse::<u64>().ok()))
    });
    let extras: Vec<_> = benches.iter().map(|b| npss_mpjpe(b, " mean of ")).collect();
    let seconds: Vec<f64> =
        runs.iter().filter_map(|r| r.summary.as_ref().and_then(|s| num(&s["seconds"]))).collect();
    json!({
        "model": model,
        "bands": bands,
        "seeds": runs.iter().map(|r| r.seed).collect::<Vec<_>>(),
        "runs": runs.iter().map(|r| r.id.clone()).collect::<Vec<_>>(),
        "test": {
            "sequence_elbo": opt_stat(test("sequence_elbo")),
            "iwae": opt_stat(test("iwae")),
            "band_elbo": opt_stat(test("band_elbo")),
            "band_kl": stats_json(&stats_of(&per_band("band_kl"))),
            "active_units": stats_json(&stats_of(&per_band("active_units"))),
            "latent_units": runs.iter().find_map(|r| r.eval.as_ref().and_then(|e| e["test"]["latent_units"].as_u64())),
            "gaussian_baseline": opt_stat(runs.iter().filter_map(|r| r.eval.as_ref().and_then(|e| num(&e["gaussian_baseline"]))).collect()),
        },
        "prediction": {
            "samples": samples,
            "mean": prediction(&mean_pred),
            "best": prediction(&best_pred),
        },
        "npss": opt_stat(extras.iter().filter_map(|e| e.0).collect()),
        "mpjpe": prediction(&extras.iter().map(|e| e.1.clone()).collect::<Vec<_>>()),
        "stochastic": {
            "apd": opt_stat(over_actions("stochastic", "apd")),
            "ade": opt_stat(over_actions("stochastic", "ade")),
            "fde": opt_stat(over_actions("stochastic", "fde")),
            "mmade": opt_stat(over_actions("multimodal", "mmade")),
            "mmfde": opt_stat(over_actions("multimodal", "mmfde")),
            "pseudo_per_window": opt_stat(over_actions("multimodal", "pseudo_per_window")),
        },
        "generation": movement(&medium, "means"),
        "generation_draws": movement(&medium, "draws"),
        "generation_long": movement(&long, "means"),
        "generation_long_draws": movement(&long, "draws"),
        "generation_long_tail": movement(&long_tail, "means"),
        "generation_long_tail_draws": movement(&long_tail, "draws"),
        "generation_short": movement(&short, "means"),
        "generation_short_draws": movement(&short, "draws"),
        "train_seconds": opt_stat(seconds),
    })
}

/// Paths of every non-finite number in `v` (`rows[2].test.iwae.mean`, ...).
fn non_finite(v: &Value, path: &str, out: &mut Vec<String>) {
    match v {
        Value::Number(n) if !n.as_f64().is_some_and(f64::is_finite) => out.push(path.to_string()),
        Value::Array(a) => {
            a.iter().enumerate().for_each(|(i, x)| non_finite(x, &format!("{path}[{i}]"), out))
        }
        Value::Object(m) => m.iter().for_each(|(k, x)| non_finite(x, &format!("{path}.{k}"), out)),
        _ => {}
    }
}

/// The results of an experiment: its record, the zero-velocity errors, one row per model x band count. Fails,
/// naming what is missing, when a run lacks its evaluation or benchmark, or when a number is not finite.
pub fn results(exp: &Value, runs: &[RunFiles]) -> Result<Value> {
    let mut missing = Vec::new();
    for r in runs {
        for (name, f) in
            [("eval.json", &r.eval), ("benchmark.json", &r.benchmark), ("summary.json", &r.summary)]
        {
            if f.is_none() {
                missing.push(format!("{}/{name}", r.dir.display()));
            }
        }
    }
    if !missing.is_empty() {
        bail!("the experiment is incomplete; missing: {}", missing.join(", "));
    }
    let mut groups: BTreeMap<(String, usize), Vec<&RunFiles>> = BTreeMap::new();
    for r in runs {
        groups.entry((r.model.clone(), r.bands)).or_default().push(r);
    }
    let rows: Vec<Value> = groups.iter().map(|((m, k), rs)| row(m, *k, rs)).collect();
    let zv = runs
        .first()
        .and_then(|r| r.benchmark.as_ref())
        .map(|b| prediction(&[method_errors(b, "zero-velocity")]));
    let first = runs.first().and_then(|r| r.benchmark.as_ref());
    let zv_extras = first.map(|b| npss_mpjpe(b, "zero-velocity"));
    let v = json!({
        "experiment": exp,
        "data_checksums": runs.iter().filter_map(|r| r.config.as_ref()?.get("data_checksum")?.as_str().map(str::to_string)).collect::<std::collections::BTreeSet<_>>(),
        // What the models model: the rotation representation, the root frame and the floor of each run's
        // dataset, read as the dataset config (a config from before a choice was recorded reads as it was
        // trained).
        "model_spaces": runs.iter().filter_map(|r| {
            let d: mosyn_data::DatasetConfig = serde_json::from_value(r.config.as_ref()?.get("dataset")?.clone()).ok()?;
            Some(match d.root {
                mosyn_data::RootFrame::World => format!("{}, root frame world", d.representation),
                root => format!("{}, root frame {root}, floor {}", d.representation, d.floor),
            })
        }).collect::<std::collections::BTreeSet<_>>(),
        "reported_frames": first.map(|b| b["reported_frames"].clone()),
        "reported_ms": first.map(|b| b["reported_ms"].clone()),
        "protocol": first.map(|b| b["protocol"].clone()),
        "absent_actions": first.map(|b| b["absent"].clone()),
        "mm_threshold": first.map(|b| b["mm_threshold"].clone()),
        // The recurrent models' carry limit while generating (`mosyn sample --carry-limit`), as the first
        // recurrent run's samples recorded it (`null`: as learned, or files from before it was recorded).
        "carry_limit": runs.iter().filter(|r| r.model != "latent-ode").find_map(|r| r.motion.as_ref()?.get("carry_limit").cloned()),
        "zero_velocity": zv,
        "zero_velocity_npss": zv_extras.as_ref().and_then(|e| e.0),
        "zero_velocity_mpjpe": zv_extras.map(|e| prediction(&[e.1])),
        "rows": rows,
    });
    let mut bad = Vec::new();
    non_finite(&v["rows"], "rows", &mut bad);
    // A NaN written by a command reads back as null: every headline number must be there for every seed.
    for (i, ((m, k), rs)) in groups.iter().enumerate() {
        let r = &rows[i];
        for key in [
            "/test/sequence_elbo",
            "/test/band_elbo",
            "/stochastic/apd",
            "/stochastic/ade",
            "/stochastic/fde",
            "/npss",
        ] {
            let n = r.pointer(&format!("{key}/values")).and_then(Value::as_array).map_or(0, Vec::len);
            if n != rs.len() {
                bad.push(format!("{m} with {k} bands: {key} has {n} of {} values", rs.len()));
            }
        }
        for key in ["/prediction/mean/average", "/prediction/best/average", "/mpjpe/average"] {
            if r.pointer(key).and_then(Value::as_array).is_none_or(Vec::is_empty) {
                bad.push(format!("{m} with {k} bands: no {key}"));
            }
        }
    }
    if !bad.is_empty() {
        bail!("results not finite or missing: {}", bad.join("; "));
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_over_seeds() {
        let s = Stat::of(vec![1.0, 2.0, 3.0]).unwrap();
        assert!((s.mean - 2.0).abs() < 1e-12 && (s.std - 1.0).abs() < 1e-12);
        assert_eq!(s.show(2), "2.00 ± 1.00");
        assert_eq!(Stat::of(vec![0.5]).unwrap().show(1), "0.5");
        assert!(Stat::of(vec![]).is_none());
        let per = stats_of(&[vec![1.0, 4.0], vec![3.0, 4.0]]);
        assert_eq!((per[0].mean, per[1].std), (2.0, 0.0));
    }

    #[test]
    fn averages_over_actions_then_seeds() {
        let seed =
            |a: f64| BTreeMap::from([("a".to_string(), vec![a, 1.0]), ("b".to_string(), vec![3.0, 1.0])]);
        let p = prediction(&[seed(1.0), seed(3.0)]);
        assert_eq!(p["average"][0]["values"], json!([2.0, 3.0]));
        assert_eq!(p["actions"]["a"][0]["mean"], json!(2.0));
    }

    #[test]
    fn non_finite_numbers_are_found() {
        let mut bad = Vec::new();
        let v = json!({"x": [1.0, {"y": 2.0}]});
        non_finite(&v, "rows", &mut bad);
        assert!(bad.is_empty());
        // serde_json keeps NaN out of numbers (it becomes null), so a row with a missing value shows as null,
        // and a finite check over the numbers passes; a missing eval is caught by `results`.
        let runs = vec![RunFiles {
            id: "storn-k1-s1".into(),
            model: "storn".into(),
            bands: 1,
            seed: 1,
            dir: PathBuf::from("/nowhere/storn-k1-s1"),
            config: None,
            summary: None,
            eval: None,
            benchmark: None,
            motion: None,
            motion_short: None,
            motion_long: None,
        }];
        let e = results(&json!({}), &runs).unwrap_err().to_string();
        assert!(e.contains("storn-k1-s1/eval.json"), "{e}");
    }
}
