//! `mosyn report` on an experiment folder built from records written by an earlier revision
//! (`fixtures/runs/records-80526c1`, `vrnn-80526c1.json`): it reads them as the typed records and writes
//! `results.json` and `report.md`; a record that is not one, or a model it does not know, gets one line naming
//! its file, and nothing of the report is written.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn mosyn(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mosyn")).args(args).output().unwrap()
}

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/runs")
}

/// An experiment of one run (the quick experiment's `vrnn-k3-s1` at 80526c1), in a fresh folder.
fn experiment(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mosyn-report-cli-{}", std::process::id())).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    let run = dir.join("runs/vrnn-k3-s1");
    let records = fixtures().join("records-80526c1");
    for sub in ["samples", "samples_long"] {
        std::fs::create_dir_all(run.join(sub)).unwrap();
        std::fs::copy(records.join("motion_stats.json"), run.join(sub).join("motion_stats.json")).unwrap();
    }
    for f in ["eval.json", "benchmark.json", "summary.json"] {
        std::fs::copy(records.join(f), run.join(f)).unwrap();
    }
    std::fs::copy(fixtures().join("vrnn-80526c1.json"), run.join("config.json")).unwrap();
    let exp = r#"{"preset": "quick", "git_revision": "80526c1", "jobs": 1, "wall_seconds": 60.0,
        "settings": {"steps": 1500, "iwae": 16, "gen_n": 128, "gen_frames": 128, "gen_long_frames": 512, "gen_tail_frames": 128},
        "runs": [{"id": "vrnn-k3-s1", "model": "vrnn", "bands": 3, "seed": 1}],
        "commands": [{"run": "vrnn-k3-s1", "step": "train", "command": "mosyn train ...", "seconds": 50.0, "ok": true}]}"#;
    std::fs::write(dir.join("experiment.json"), exp).unwrap();
    dir
}

fn one_line_naming(out: &Output, file: &str) {
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains(file), "{err}");
}

#[test]
fn a_report_from_earlier_records_and_one_line_for_a_bad_one() {
    let dir = experiment("good");
    let out = mosyn(&["report", dir.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("results.json")).unwrap()).unwrap();
    let row = &results["rows"][0];
    assert_eq!((row["model"].as_str(), row["bands"].as_u64()), (Some("vrnn"), Some(3)));
    assert!(row["prediction"]["mean"]["average"].as_array().is_some_and(|a| a.len() == 25));
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(md.contains("| vrnn k=3 |") && md.contains("### Mean of 50 continuations"), "{md}");
    assert!(md.contains("| vrnn k=3 | 128 | 27.78 / 17.51 |"), "the body table reads the draws: {md}");
    assert!(!md.contains("mirror images"), "a run of 80526c1 trained on the recorded takes: {md}");

    // A run trained on the mirror images too (`dataset.mirror` in its config) is named as one.
    let mirrored = experiment("mirrored");
    let config = mirrored.join("runs/vrnn-k3-s1/config.json");
    let mut c: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&config).unwrap()).unwrap();
    c["dataset"]["mirror"] = serde_json::Value::Bool(true);
    std::fs::write(&config, c.to_string()).unwrap();
    let out = mosyn(&["report", mirrored.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let md = std::fs::read_to_string(mirrored.join("report.md")).unwrap();
    assert!(md.contains("(the `vrnn` runs trained on its training takes and their mirror images)"), "{md}");
    assert!(md.contains("means start from (docs/training.md): `vrnn: learned carry`."), "{md}");
    assert!(!md.contains("fitted autoregression, which a carry limit"), "{md}");

    // A run trained on cut takes with the fitted autoregression (docs/training.md) is named with both.
    let options = experiment("options");
    let config = options.join("runs/vrnn-k3-s1/config.json");
    let mut c: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&config).unwrap()).unwrap();
    c["dataset"]["cut_root_jumps"] = 1000.0.into();
    c["model_config"]["autoregression"] = 8.into();
    c["model_config"]["level_bound"] = 3.0.into();
    std::fs::write(&config, c.to_string()).unwrap();
    let out = mosyn(&["report", options.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let md = std::fs::read_to_string(options.join("report.md")).unwrap();
    assert!(
        md.contains(
            "`vrnn: training takes cut at root jumps over 1000 deg/s, autoregression 8, level bound 3`"
        ),
        "{md}"
    );
    assert!(
        md.contains("The `vrnn` runs' base band starts from a fitted autoregression, which a carry"),
        "{md}"
    );

    // Records with the training windows (`body.training`, `body.joints.training`): a third figure in every cell
    // of the body table, and their ratios to the test windows in the joints table.
    let trained = experiment("training");
    for sub in ["samples", "samples_long"] {
        let stats = trained.join("runs/vrnn-k3-s1").join(sub).join("motion_stats.json");
        let mut m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
        let mut training = m["body"]["reference"].clone();
        training["lean_mean"] = 9.0.into();
        m["body"]["training"] = training;
        let (draws, reference) = (m["draws"].clone(), m["reference"].clone());
        let mut doubled = reference.clone();
        doubled["speed"] = (2.0 * reference["speed"].as_f64().unwrap()).into();
        m["body"]["joints"] = serde_json::json!({"means": draws, "draws": draws, "reference": reference,
            "training": doubled});
        std::fs::write(&stats, m.to_string()).unwrap();
    }
    let out = mosyn(&["report", trained.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let md = std::fs::read_to_string(trained.join("report.md")).unwrap();
    assert!(md.contains("| vrnn k=3 | 128 | 27.78 / 17.51 / 9.00 |"), "{md}");
    assert!(md.contains("| 2.00 / 1.00 / 1.00, 1.00, 1.00 |"), "the training windows' ratios: {md}");

    // Samples whose latents came from the aggregate posterior (`latents` in motion_stats.json) are named.
    assert!(!md.contains("--latents aggregate"), "{md}");
    let aggregate = experiment("aggregate");
    let stats = aggregate.join("runs/vrnn-k3-s1/samples/motion_stats.json");
    let mut m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    m["latents"] = "aggregate".into();
    std::fs::write(&stats, m.to_string()).unwrap();
    let out = mosyn(&["report", aggregate.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let md = std::fs::read_to_string(aggregate.join("report.md")).unwrap();
    assert!(md.contains("Samples of the vrnn draw their latents from a Gaussian fitted"), "{md}");

    // A benchmark with the linear reference (`linear AR(8)`): a row in every error table and in NPSS / MPJPE, and
    // a line on which models beat it; records of earlier revisions have none.
    assert!(!md.contains("linear reference"), "{md}");
    let linear = experiment("linear");
    let bench = linear.join("runs/vrnn-k3-s1/benchmark.json");
    let mut b: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&bench).unwrap()).unwrap();
    for (_, methods) in b["errors"].as_object_mut().unwrap() {
        let half: Vec<f64> =
            methods["zero-velocity"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap() / 2.0).collect();
        methods["linear AR(8)"] = half.into();
    }
    for (_, methods) in b["npss_mpjpe"].as_object_mut().unwrap() {
        methods["linear AR(8)"] = methods["zero-velocity"].clone();
    }
    std::fs::write(&bench, b.to_string()).unwrap();
    let out = mosyn(&["report", linear.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let md = std::fs::read_to_string(linear.join("report.md")).unwrap();
    let rows = md.lines().filter(|l| l.starts_with("| linear reference AR(8) |")).count();
    assert!(rows >= 4, "mean, best, the actions and NPSS / MPJPE: {rows} rows\n{md}");
    assert!(
        md.contains("no model's mean prediction beats it beyond the seeds' spread at any horizon"),
        "half zero velocity's error is beaten by no row: {md}"
    );
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(linear.join("results.json")).unwrap()).unwrap();
    assert_eq!(results["linear"]["lags"], 8);

    // A truncated eval.json: one line naming it, and no report.
    let bad = experiment("bad-eval");
    let eval = bad.join("runs/vrnn-k3-s1/eval.json");
    let text = std::fs::read_to_string(&eval).unwrap();
    std::fs::write(&eval, &text[..text.len() / 2]).unwrap();
    one_line_naming(&mosyn(&["report", bad.to_str().unwrap()]), "eval.json");
    assert!(!bad.join("report.md").exists() && !bad.join("results.json").exists());

    // A model the record does not know.
    let bad = experiment("bad-model");
    let path = bad.join("experiment.json");
    let text = std::fs::read_to_string(&path).unwrap().replace(r#""model": "vrnn""#, r#""model": "lstm""#);
    std::fs::write(&path, text).unwrap();
    one_line_naming(&mosyn(&["report", bad.to_str().unwrap()]), "experiment.json");
    assert!(!bad.join("report.md").exists());
}
