//! `mosyn train / eval / sample / predict` end to end on the embedded CMU set with a tiny latent ODE (with their
//! animations, and `render` of a sample's CSV with its run): the run
//! folder's files, a resume through the command line that logs what a straight run logs, BVH samples that parse
//! with the training skeleton, and one-line errors for bad training options.
#![allow(clippy::print_stdout)] // the skip notice

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn mosyn(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mosyn")).args(args).env("RAYON_NUM_THREADS", "1").output().unwrap()
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("mosyn-train-cli-{}", std::process::id())).join(name);
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn ok(out: &Output) -> String {
    assert!(out.status.success(), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout.clone()).unwrap()
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())))
        .unwrap()
}

/// `metrics.jsonl` without wall-clock times.
fn metrics(run: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(run.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            v.as_object_mut().unwrap().remove("seconds");
            v
        })
        .collect()
}

/// Frames in a GIF (decoded with the crate that wrote it).
fn gif_frames(p: &Path) -> usize {
    let mut d = gif::DecodeOptions::new().read_info(std::fs::File::open(p).unwrap()).unwrap();
    let mut n = 0;
    while d.read_next_frame().unwrap().is_some() {
        n += 1;
    }
    n
}

const TINY: &str = r#"{"model_config": {"latent": 4, "encoder_hidden": 16, "ode_hidden": 16, "ode_layers": 1,
    "decoder_hidden": 16, "method": "rk4", "step": 0.1}}"#;

fn train(out: &Path, steps: &str, extra: &[&str]) -> Output {
    let cfg = out.with_extension("json");
    std::fs::create_dir_all(out.parent().unwrap()).unwrap();
    std::fs::write(&cfg, TINY).unwrap();
    let mut a = vec![
        "train",
        "--config",
        s(&cfg),
        "--bands",
        "3",
        "--downsample",
        "4",
        "--window",
        "16",
        "--stride",
        "16",
        "--steps",
        steps,
        "--lr",
        "0.003",
        "--seed",
        "5",
        "--out",
        s(out),
    ];
    a.extend_from_slice(extra);
    if !extra.contains(&"--batch") {
        a.extend(["--batch", "16"]);
    }
    mosyn(&a)
}

#[test]
fn train_resume_eval_sample_predict() {
    // Straight to 30 steps, and 12 + resume to 30: the same log.
    let straight = dir("straight");
    let text = ok(&train(&straight, "30", &[]));
    assert!(text.contains("30 steps") && text.contains("per-dim Gaussian"), "{text}");
    for f in
        ["config.json", "model.safetensors", "checkpoint/model.safetensors", "metrics.jsonl", "summary.json"]
    {
        assert!(straight.join(f).exists(), "{f} missing");
    }
    let summary = json(&straight.join("summary.json"));
    assert_eq!(summary["steps"], 30);
    let res = json(&straight.join("resources.json"));
    assert_eq!(res["steps"], 30);
    assert!(res["steps_per_second"].as_f64().is_some_and(|v| v > 0.0), "{res}");
    if cfg!(target_os = "linux") {
        assert!(res["peak_rss_mb"].as_f64().is_some_and(|v| v > 1.0 && v < 100_000.0), "{res}");
    }
    for key in ["band_elbo", "sequence_elbo"] {
        assert!(
            summary["train"][key].as_f64().unwrap().is_finite() && summary["valid"][key].as_f64().is_some()
        );
    }
    let split = dir("split");
    ok(&train(&split, "12", &[]));
    let r = mosyn(&["train", "--steps", "20", "--out", s(&split), "--resume"]);
    ok(&r);
    // The original command line with --resume appended (every flag equal to the run's) continues it too.
    ok(&train(&split, "30", &["--resume"]));
    assert_eq!(metrics(&straight), metrics(&split), "resumed run logged other losses");

    // Changing anything but the length on resume is refused by name, and the run folder is left as it was.
    let before = std::fs::read(split.join("config.json")).unwrap();
    let r = mosyn(&["train", "--steps", "40", "--lr", "0.1", "--out", s(&split), "--resume"]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("only --steps and --epochs") && err.contains("train.lr"),
        "{err}"
    );
    assert!(err.contains("0.1") && err.contains("0.003"), "{err}");
    assert_eq!(std::fs::read(split.join("config.json")).unwrap(), before, "config.json changed");

    let eval = straight.join("eval.json");
    ok(&mosyn(&["eval", s(&straight), "--iwae", "4", "--out", s(&eval)]));
    let e = json(&eval);
    let t = &e["test"];
    assert!(t["windows"].as_u64().unwrap() > 0);
    assert!(t["iwae"].as_f64().unwrap() >= t["sequence_elbo"].as_f64().unwrap() - 0.05, "{t}");

    // A copy whose weights hold a NaN is refused before any work, naming the file and the tensor.
    let poisoned = dir("poisoned");
    std::fs::create_dir_all(&poisoned).unwrap();
    std::fs::copy(straight.join("config.json"), poisoned.join("config.json")).unwrap();
    let mut bytes = std::fs::read(straight.join("model.safetensors")).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    let (name, info) = header.as_object().unwrap().iter().find(|(k, _)| *k != "__metadata__").unwrap();
    let at = 8 + n + info["data_offsets"][0].as_u64().unwrap() as usize;
    if info["dtype"] == "F64" {
        bytes[at..at + 8].copy_from_slice(&f64::NAN.to_le_bytes());
    } else {
        bytes[at..at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    }
    std::fs::write(poisoned.join("model.safetensors"), bytes).unwrap();
    let r = mosyn(&["eval", s(&poisoned), "--out", s(&poisoned.join("eval.json"))]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success() && err.contains("model.safetensors") && err.contains(name.as_str()), "{err}");
    assert!(!poisoned.join("eval.json").exists(), "eval.json written from non-finite weights");

    // A config asking for 10^11 hidden units is refused by its size, one line naming the file, not an abort.
    let mut cfg = json(&straight.join("config.json"));
    cfg["model_config"]["encoder_hidden"] = serde_json::json!(100_000_000_000u64);
    std::fs::write(poisoned.join("config.json"), cfg.to_string()).unwrap();
    let r = mosyn(&["eval", s(&poisoned), "--out", s(&poisoned.join("eval.json"))]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{err}");
    assert!(err.contains("config.json") && err.contains("MOSYN_MAX_PARAMS"), "{err}");

    let samples = dir("samples");
    ok(&mosyn(&["sample", s(&straight), "--n", "2", "--frames", "40", "--gif", "--out", s(&samples)]));
    // The animation of a sample, and the same drawn by `render` from its CSV with the run's skeleton.
    assert_eq!(gif_frames(&samples.join("sample_001.gif")), 40);
    let rendered = samples.join("rendered.gif");
    let title = "latent-ode x 3 bands: sample 0";
    ok(&mosyn(&[
        "render",
        s(&samples.join("sample_000.csv")),
        "--run",
        s(&straight),
        "--labels",
        "sample 0",
        "--title",
        title,
        "--out",
        s(&rendered),
    ]));
    assert_eq!(std::fs::read(&rendered).unwrap(), std::fs::read(samples.join("sample_000.gif")).unwrap());
    for i in 0..2 {
        let bvh = mosyn_data::read_bvh(&samples.join(format!("sample_{i:03}.bvh"))).unwrap();
        assert_eq!(bvh.motion.frames(), 40);
        assert!(samples.join(format!("sample_{i:03}.csv")).exists());
    }
    assert!(samples.join("samples.png").exists());
    let stats = json(&samples.join("motion_stats.json"));
    assert!(stats["samples"]["speed"].as_f64().unwrap() > 0.0, "{stats}");
    // Measured over all --n, written for the first --write; the energies also by blocks of the run's window.
    // Three samples of 40 frames, the first written, with `extra` options.
    let sample_three = |out: &Path, extra: &[&str]| {
        let mut args = vec!["sample", s(&straight), "--n", "3", "--frames", "40", "--write", "1"];
        args.extend_from_slice(extra);
        args.extend(["--out", s(out)]);
        ok(&mosyn(&args));
    };
    let few = dir("samples_few");
    sample_three(&few, &["--tail", "16"]);
    assert!(few.join("sample_000.csv").exists() && !few.join("sample_001.csv").exists());
    let stats = json(&few.join("motion_stats.json"));
    let window = json(&straight.join("config.json"))["dataset"]["window"].as_u64().unwrap();
    assert_eq!(stats["draws"]["sequences"], 3, "{stats}");
    // The test windows start after the CMU files' shared rest pose.
    assert_eq!(stats["reference_from"], 1, "{stats}");
    assert_eq!(stats["draws"]["block"].as_u64(), Some(window));
    let blocks = stats["draws"]["band_energy_by_block"].as_array().unwrap();
    assert_eq!(blocks.len() as u64, 40u64.div_ceil(window), "{stats}");
    assert!(blocks.iter().flat_map(|b| b.as_array().unwrap()).all(|e| e.as_f64().unwrap() >= 0.0));
    // What a viewer sees, from the written poses' joint positions, for the samples and the test windows: the
    // CMU test takes stand mostly upright on the floor they define.
    let body = &stats["body"];
    assert_eq!(body["up"], "+Y", "{body}");
    assert_eq!(body["draws"]["frames"], 3 * 40, "{body}");
    let r = &body["reference"];
    assert!(r["lean_mean"].as_f64().unwrap() < 30.0 && r["fallen_share"].as_f64().unwrap() < 0.15, "{r}");
    assert!(body["scale"]["height"].as_f64().unwrap() > 1000.0, "{body}"); // millimetres
    for k in ["lean_mean", "fallen_share", "below_floor_share", "foot_slide", "still_share", "jitter"] {
        assert!(body["draws"][k].as_f64().unwrap().is_finite(), "{k}: {body}");
    }
    // The test takes move smoothly: far from the white steps' 2.
    let j = r["jitter"].as_f64().unwrap();
    assert!(j > 0.0 && j < 1.5, "test windows' jitter {j}");
    // The training windows the run learned from, measured alike: windows of the samples' length, upright.
    let t = &body["training"];
    let frames = t["frames"].as_u64().unwrap();
    assert!(frames > 0 && frames.is_multiple_of(40), "{t}");
    assert!(t["lean_mean"].as_f64().unwrap() < 30.0 && t["jitter"].as_f64().unwrap().is_finite(), "{t}");
    // How much the joints move relative to the root, in body heights: a person's joints move a few
    // thousandths to a few hundredths of their height per frame at 30 frames/s (the test windows, and the
    // means of a model trained for a few steps); the same model's draws carry its untrained noise.
    let bands = json(&straight.join("config.json"))["bands"]["bands"].as_u64().unwrap() as usize;
    for kind in ["means", "draws", "reference", "training"] {
        let m = &body["joints"][kind];
        let speed = m["speed"].as_f64().unwrap();
        assert!(speed > 1e-4 && (kind == "draws" || speed < 0.05), "{kind}: {m}");
        assert!(m["variance"].as_f64().unwrap() > 0.0, "{kind}: {m}");
        assert_eq!(m["band_energy"].as_array().unwrap().len(), bands, "{kind}: {m}");
    }
    // The last 16 frames on their own, against test windows of 16 frames.
    assert_eq!(stats["tail"]["frames"], 16);
    assert_eq!(stats["tail"]["body"]["draws"]["frames"], 3 * 16, "{stats}");
    // Latents drawn from the training windows' aggregate posterior instead of the prior: recorded, and other
    // motions from the same seed.
    let agg = dir("samples_aggregate");
    sample_three(&agg, &["--latents", "aggregate"]);
    let a = json(&agg.join("motion_stats.json"));
    assert_eq!((a["latents"].as_str(), stats.get("latents")), (Some("aggregate"), None), "{a}");
    assert!(a["means"]["speed"].as_f64().is_some_and(|v| v.is_finite() && v > 0.0), "{a}");
    let csv = |d: &Path| std::fs::read_to_string(d.join("sample_000.csv")).unwrap();
    assert_ne!(csv(&agg), csv(&few), "the aggregate posterior's latents are the prior's");

    let pred = dir("predict");
    let input = mosyn_data::paths::fixtures_dir().unwrap().join("cmu/test/walking/walking_1.txt.gz");
    ok(&mosyn(&[
        "predict",
        s(&straight),
        "--input",
        s(&input),
        "--context",
        "16",
        "--horizon",
        "8",
        "--samples",
        "2",
        "--gif",
        "--out",
        s(&pred),
    ]));
    let p = mosyn_data::read_bvh(&pred.join("prediction_001.bvh")).unwrap();
    assert_eq!(p.motion.frames(), 24);
    assert_eq!(gif_frames(&pred.join("prediction_001.gif")), 24);
    assert_eq!(json(&pred.join("prediction.json"))["context"], 16);
    // The context starts after the CMU file's rest pose, not on it (the ground truth's first frame is frame 1's
    // pose, not frame 0's).
    assert_eq!(json(&pred.join("prediction.json"))["start"], 1);
    assert!(pred.join("ground_truth.bvh").exists() && pred.join("predictions.png").exists());
}

#[test]
fn bad_training_options_are_one_line_errors() {
    let out = dir("bad");
    for (extra, want) in [
        (
            vec!["--optimizer", "rmsprop"],
            "invalid value 'rmsprop' for '--optimizer <OPTIMIZER>' [possible values: adamw, sgd]",
        ),
        (vec!["--model", "gan"], "[possible values: latent-ode, vrnn, storn]"),
        (
            vec!["--model", "vrnn", "--preset", "paper"],
            "vrnn has no preset 'paper': expected small, dvae, large",
        ),
        (vec!["--window", "4000"], "window"),
        (vec!["--batch", "0"], "batch_size"),
        (vec!["--cut-root-jumps", "0"], "cut_root_jumps must be a positive number"),
    ] {
        let r = train(&out, "5", &extra);
        assert!(!r.status.success(), "{extra:?}");
        let err = String::from_utf8(r.stderr).unwrap();
        assert_eq!(err.lines().count(), 1, "{extra:?}: {err}");
        assert!(err.contains(want), "{extra:?}: {err}");
        assert!(!out.join("model.safetensors").exists());
    }
    // Mirroring needs a skeleton whose halves mirror each other at rest: a folder of Bandai BVH files (bones
    // laid along joint frames that are not mirror images) is refused in one line, naming it.
    let bvh = dir("bvh-data");
    std::fs::create_dir_all(&bvh).unwrap();
    let root =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/bvh/bandai_walk_normal_001_first60.bvh");
    std::fs::copy(root, bvh.join("walk.bvh")).unwrap();
    let r = train(&out, "5", &["--mirror", "--data", s(&bvh)]);
    let err = String::from_utf8(r.stderr).unwrap();
    assert!(!r.status.success() && err.lines().count() == 1, "{err}");
    assert!(err.contains("cannot mirror the BVH skeleton") && err.contains(s(&bvh)), "{err}");
    assert!(!out.join("model.safetensors").exists());
    // The cut at root jumps is recorded in the run's dataset configuration.
    let cut = dir("cut");
    ok(&train(&cut, "2", &["--cut-root-jumps", "1000"]));
    assert_eq!(json(&cut.join("config.json"))["dataset"]["cut_root_jumps"], 1000.0);
    let r = mosyn(&["eval", "/no/such/run", "--out", "/tmp/never.json"]);
    assert!(!r.status.success() && String::from_utf8_lossy(&r.stderr).contains("/no/such/run"));
}

/// `mosyn benchmark`: the zero-velocity errors equal numpy's (fixtures/reference/protocol.json) on the embedded
/// set, the linear reference's too (fixtures/reference/linear.json); a run at half the protocol's rate (the
/// default 30 frames/s, through the frame-rate adapter) and one at its rate get their mean and best-of-N errors;
/// a run at a rate that does not divide is refused.
#[test]
fn benchmark_reproduces_the_protocol_and_scores_a_run() {
    let out = dir("bench").join("zv.json");
    std::fs::create_dir_all(out.parent().unwrap()).unwrap();
    ok(&mosyn(&["benchmark", "--out", s(&out)]));
    let got = json(&out);
    let reference = |f: &str| json(&mosyn_data::paths::fixtures_dir().unwrap().join("reference").join(f));
    let (want, linear) = (reference("protocol.json"), reference("linear.json"));
    assert_eq!(got["absent"], want["absent"]);
    // Each baseline's per-frame errors against numpy's, action by action.
    for (method, errors, tolerance) in
        [("zero-velocity", &want["zero_velocity"], 1e-9), ("linear AR(8)", &linear["errors"], 1e-7)]
    {
        for (action, errs) in errors.as_object().unwrap() {
            let g = got["errors"][action][method].as_array().unwrap();
            for (a, b) in g.iter().zip(errs.as_array().unwrap()) {
                let (a, b) = (a.as_f64().unwrap(), b.as_f64().unwrap());
                assert!((a - b).abs() < tolerance, "{method}, {action}: {a} vs {b}");
            }
            assert!(got["npss_mpjpe"][action][method]["npss"].as_f64().is_some(), "{method}, {action}");
            assert_eq!(got["windows"][action]["starts"], want["windows"][action]["starts"]);
        }
    }

    let run = dir("bench-run");
    let cfg = run.with_extension("json");
    std::fs::write(&cfg, r#"{"model": "storn", "model_config": {"hidden": 8, "inference_hidden": 8, "latent": 2, "mlp_hidden": 8, "residual": true, "carry": true}}"#).unwrap();
    ok(&mosyn(&[
        "train",
        "--config",
        s(&cfg),
        "--downsample",
        "2",
        "--window",
        "16",
        "--stride",
        "16",
        "--steps",
        "5",
        "--batch",
        "8",
        "--out",
        s(&run),
    ]));
    let scored = run.join("bench.json");
    ok(&mosyn(&["benchmark", s(&run), "--samples", "2", "--out", s(&scored)]));
    let b = json(&scored);
    assert_eq!(b["carry_limit"], 0.985, "the default carry limit is recorded");
    assert_eq!(b["texture_means"], true, "a banded STORN predicts with its textures' means by default");
    // Its textures drawn too (`--texture-noise`): recorded by the field's absence, and other draws.
    let drawn = dir("bench-run-texture-noise");
    ok(&mosyn(&[
        "sample",
        s(&run),
        "--n",
        "2",
        "--frames",
        "48",
        "--noise",
        "--texture-noise",
        "--out",
        s(&drawn),
    ]));
    // Samples with the base band's carry limited (the default) and as learned: recorded, and other draws.
    let (limited, learned) = (dir("bench-run-limited"), dir("bench-run-learned"));
    for (out, extra) in [(&limited, None), (&learned, Some("off"))] {
        let mut a = vec!["sample", s(&run), "--n", "2", "--frames", "48", "--noise", "--out", s(out)];
        a.extend(extra.iter().flat_map(|v| ["--carry-limit", v]));
        ok(&mosyn(&a));
    }
    let limit = |d: &Path| json(&d.join("motion_stats.json"))["carry_limit"].clone();
    assert_eq!((limit(&limited), limit(&learned)), (0.985.into(), serde_json::Value::Null));
    let csv = |d: &Path| std::fs::read_to_string(d.join("sample_000.csv")).unwrap();
    let means = |d: &Path| json(&d.join("motion_stats.json"))["texture_means"].clone();
    assert_eq!((means(&limited), means(&drawn)), (true.into(), serde_json::Value::Null));
    assert_ne!(csv(&limited), csv(&drawn), "the texture means changed nothing");
    assert_ne!(csv(&limited), csv(&learned), "the carry limit changed nothing");
    // A burn-in draws its frames and drops them: the last 48 frames of a 68-frame sample, recorded.
    let (burnt, whole) = (dir("bench-run-burnt"), dir("bench-run-whole"));
    for (out, frames, burn) in [(&burnt, "48", "20"), (&whole, "68", "0")] {
        let a = [
            "sample",
            s(&run),
            "--n",
            "2",
            "--frames",
            frames,
            "--burn-in",
            burn,
            "--noise",
            "--out",
            s(out),
        ];
        ok(&mosyn(&a));
    }
    let (b_csv, w_csv) = (csv(&burnt), csv(&whole));
    let (b_rows, w_rows): (Vec<&str>, Vec<&str>) = (b_csv.lines().collect(), w_csv.lines().collect());
    assert_eq!((b_rows.len(), w_rows.len()), (49, 69), "a header and the frames");
    assert_eq!(b_rows[0], w_rows[0]);
    // The joints' rotations are the same frames; the root's position and heading are integrated from where
    // each written sample starts.
    let joints = |r: &str| r.split(',').skip(6).map(str::to_string).collect::<Vec<_>>();
    for (f, (b, w)) in b_rows[1..].iter().zip(&w_rows[21..]).enumerate() {
        assert_eq!(joints(b), joints(w), "frame {f}: the burnt-in sample is the longer one's last frames");
    }
    let burn = |d: &Path| json(&d.join("motion_stats.json"))["burn_in"].clone();
    // The default burn-in (`DEFAULT_BURN_IN`, 128 frames) is recorded too.
    assert_eq!((burn(&burnt), burn(&limited)), (20.into(), 128.into()));
    let r = mosyn(&["sample", s(&run), "--carry-limit", "1.5", "--out", s(&dir("bench-run-bad"))]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success() && err.contains("carry limit") && err.trim().lines().count() == 1, "{err}");
    // STORN draws a latent every frame from its own prior: no aggregate posterior to draw from, one line.
    let refused = dir("bench-run-aggregate");
    let r = mosyn(&["sample", s(&run), "--latents", "aggregate", "--out", s(&refused)]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success() && err.contains("storn") && err.trim().lines().count() == 1, "{err}");
    assert!(!refused.exists(), "a refused sample wrote its folder");
    for action in ["walking", "running"] {
        for method in ["storn mean of 2", "storn best of 2"] {
            let e =
                b["errors"][action][method].as_array().unwrap_or_else(|| panic!("{action} {method}: {b}"));
            assert_eq!(e.len(), 25);
            assert!(e.iter().all(|v| v.as_f64().unwrap().is_finite() && v.as_f64().unwrap() >= 0.0));
        }
        let x = &b["npss_mpjpe"][action]["storn mean of 2"];
        assert!(x["npss"].as_f64().is_some_and(|v| v.is_finite() && v >= 0.0), "{action}: {x}");
        assert_eq!(x["mpjpe"].as_array().map(Vec::len), Some(25), "{action}: {x}");
        let zv = &b["npss_mpjpe"][action]["zero-velocity"]["mpjpe"][0];
        assert!(zv.as_f64().is_some_and(|v| v > 0.0 && v < 1000.0), "{action}: zero velocity MPJPE {zv} mm");
        let mm = &b["multimodal"][action];
        // The window's own future is always one of its pseudo ground truths.
        assert!(mm["pseudo_per_window"].as_f64().is_some_and(|v| v >= 1.0), "{action}: {mm}");
        assert!(mm["mmade"].as_f64().is_some_and(|v| v.is_finite() && v >= 0.0), "{action}: {mm}");
        let st = &b["stochastic"][action];
        for k in ["apd", "ade", "fde"] {
            assert!(st[k].as_f64().is_some_and(|v| v.is_finite() && v >= 0.0), "{action} {k}: {st}");
        }
    }
    // The same weights read as a model at the protocol's own 60 frames/s (no adapter).
    let same = dir("bench-60");
    std::fs::create_dir_all(&same).unwrap();
    for f in ["model.safetensors", "summary.json"] {
        std::fs::copy(run.join(f), same.join(f)).unwrap();
    }
    let mut c = json(&run.join("config.json"));
    c["dataset"]["downsample"] = 1.into();
    std::fs::write(same.join("config.json"), c.to_string()).unwrap();
    ok(&mosyn(&["benchmark", s(&same), "--samples", "2", "--out", s(&same.join("bench.json"))]));
    let e = &json(&same.join("bench.json"))["errors"]["walking"]["storn mean of 2"];
    assert_eq!(e.as_array().map(Vec::len), Some(25), "{e}");
    // On the full-rate shared files (the protocol keeps every 2nd frame), a run keeping every 3rd is refused with
    // the fix in the message.
    let Some(full) = mosyn_data::paths::shared_data("cmu-mocap-subset") else {
        println!("skipped the full-rate part: ../shared/data/cmu-mocap-subset is absent");
        return;
    };
    c["dataset"]["downsample"] = 3.into();
    std::fs::write(same.join("config.json"), c.to_string()).unwrap();
    let r = mosyn(&["benchmark", s(&same), "--data", s(&full), "--out", s(&same.join("refused.json"))]);
    assert!(!r.status.success() && String::from_utf8_lossy(&r.stderr).contains("--downsample 2"), "{r:?}");
}
