//! Hostile run folders: a corpus made from two real (tiny) runs, one damaged file or setting per folder, each put
//! through the command that reads it. Every one must fail with one line naming the file, within seconds and
//! under 1 GiB of address space, and leave the folder byte for byte as it was.
//!
//! `MOSYN_HOSTILE_CORPUS=DIR` keeps the corpus in DIR (the fuzz targets' seeds).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn root() -> PathBuf {
    std::env::var_os("MOSYN_HOSTILE_CORPUS").map_or_else(
        || std::env::temp_dir().join(format!("mosyn-hostile-{}", std::process::id())),
        PathBuf::from,
    )
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

const TINY: &str = r#"{"model_config": {"latent": 4, "encoder_hidden": 8, "ode_hidden": 8, "ode_layers": 1,
    "decoder_hidden": 8, "method": "rk4", "step": 0.1}}"#;

/// A real run of a tiny latent ODE with `bands` bands, trained for 4 steps.
fn train(dir: &Path, bands: &str) {
    let cfg = dir.with_extension("json");
    std::fs::write(&cfg, TINY).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_mosyn"))
        .args(["train", "--config", s(&cfg), "--bands", bands, "--downsample", "4", "--window", "16"])
        .args(["--stride", "16", "--batch", "8", "--steps", "4", "--seed", "1", "--out", s(dir)])
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .unwrap();
    assert!(out.status.success(), "training the source run: {}", String::from_utf8_lossy(&out.stderr));
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        let dest = to.join(p.file_name().unwrap());
        if p.is_dir() { copy_dir(&p, &dest) } else { std::fs::copy(&p, &dest).map(|_| ()).unwrap() }
    }
}

/// Every file below `dir` (relative path -> bytes; a symbolic link -> its target).
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            out.insert(d.clone(), std::fs::read_link(&d).map_or_else(|_| b"?".to_vec(), |t| s(&t).into()));
            continue;
        };
        for e in entries {
            let p = e.unwrap().path();
            let meta = std::fs::symlink_metadata(&p).unwrap();
            if meta.file_type().is_symlink() {
                out.insert(p.clone(), s(&std::fs::read_link(&p).unwrap()).into());
            } else if meta.is_dir() {
                out.insert(p.clone(), b"<dir>".to_vec());
                stack.push(p);
            } else {
                out.insert(p.clone(), std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

/// A safetensors file's header (JSON) and data.
fn split_safetensors(bytes: &[u8]) -> (serde_json::Value, Vec<u8>) {
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    (serde_json::from_slice(&bytes[8..8 + n]).unwrap(), bytes[8 + n..].to_vec())
}

fn join_safetensors(header: &serde_json::Value, data: &[u8]) -> Vec<u8> {
    let h = serde_json::to_vec(header).unwrap();
    let mut out = (h.len() as u64).to_le_bytes().to_vec();
    out.extend(h);
    out.extend(data);
    out
}

/// Rewrites the header of the safetensors file at `path` with `edit` (tensor names sorted).
fn edit_header(path: &Path, edit: impl FnOnce(&mut serde_json::Map<String, serde_json::Value>, &[String])) {
    let (mut h, data) = split_safetensors(&std::fs::read(path).unwrap());
    let obj = h.as_object_mut().unwrap();
    let mut names: Vec<String> = obj.keys().filter(|k| *k != "__metadata__").cloned().collect();
    names.sort_by_key(|n| obj[n]["data_offsets"][0].as_u64());
    edit(obj, &names);
    std::fs::write(path, join_safetensors(&h, &data)).unwrap();
}

/// Drops the tensor `name` from the safetensors file at `path` (its bytes stay; the header no longer names them).
fn drop_tensor(path: &Path, name: &str) {
    let (mut h, data) = split_safetensors(&std::fs::read(path).unwrap());
    h.as_object_mut().unwrap().remove(name);
    // Rebuild the data so the remaining offsets cover it exactly.
    let mut names: Vec<String> =
        h.as_object().unwrap().keys().filter(|k| *k != "__metadata__").cloned().collect();
    names.sort_by_key(|n| h[n]["data_offsets"][0].as_u64());
    let mut out = Vec::new();
    for n in &names {
        let (a, b) = (
            h[n]["data_offsets"][0].as_u64().unwrap() as usize,
            h[n]["data_offsets"][1].as_u64().unwrap() as usize,
        );
        let start = out.len();
        out.extend_from_slice(&data[a..b]);
        h[n]["data_offsets"] = serde_json::json!([start, out.len()]);
    }
    std::fs::write(path, join_safetensors(&h, &out)).unwrap();
}

/// Puts NaN into the first 16 bytes of the first tensor's data.
fn poison(path: &Path) {
    let (h, mut data) = split_safetensors(&std::fs::read(path).unwrap());
    let nan = f32::NAN.to_le_bytes();
    for k in 0..4 {
        data[4 * k..4 * k + 4].copy_from_slice(&nan);
    }
    std::fs::write(path, join_safetensors(&h, &data)).unwrap();
}

fn edit_json(path: &Path, edit: impl FnOnce(&mut serde_json::Value)) {
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    edit(&mut v);
    std::fs::write(path, serde_json::to_string_pretty(&v).unwrap()).unwrap();
}

/// FNV-1a 64 of `bytes`, as `mosyn_data::bytes_checksum` writes it (an attacker who rewrites a checkpoint's
/// files can rewrite their checksums too).
fn checksum(bytes: &[u8]) -> String {
    let mut h = 0xcbf2_9ce4_8422_2325_u64;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("fnv1a64:{h:016x}")
}

/// Records the checkpoint's current files in its `state.json` (or drops the record: a checkpoint written before
/// it had none).
fn restamp(run: &Path, keep: bool) {
    let ck = run.join("checkpoint");
    let (w, o) = (
        std::fs::read(ck.join("model.safetensors")).unwrap(),
        std::fs::read(ck.join("optimizer.safetensors")).unwrap(),
    );
    edit_json(&ck.join("state.json"), |v| {
        if keep {
            v["weights_checksum"] = checksum(&w).into();
            v["optimizer_checksum"] = checksum(&o).into();
        } else {
            let m = v.as_object_mut().unwrap();
            m.remove("weights_checksum");
            m.remove("optimizer_checksum");
        }
    });
}

/// A seed of the `run_folder` fuzz target: `config.json`, then the checkpoint's `state.json` and
/// `model.safetensors`, each after its length (u32, little-endian), then its `optimizer.safetensors`.
fn write_seed(run: &Path, seed: &Path) {
    let read = |p: PathBuf| std::fs::read(p).unwrap_or_default();
    let mut out = Vec::new();
    for p in
        [run.join("config.json"), run.join("checkpoint/state.json"), run.join("checkpoint/model.safetensors")]
    {
        let b = read(p);
        out.extend((b.len() as u32).to_le_bytes());
        out.extend(b);
    }
    out.extend(read(run.join("checkpoint/optimizer.safetensors")));
    std::fs::create_dir_all(seed.parent().unwrap()).unwrap();
    std::fs::write(seed, out).unwrap();
}

/// What reads a run folder.
#[derive(Clone, Copy, Debug)]
enum Cmd {
    Eval,
    Sample,
    Predict,
    Benchmark,
    Resume,
}

fn args(cmd: Cmd, run: &Path) -> Vec<String> {
    let r = s(run).to_string();
    let walk = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/cmu/test/walking/walking_1.txt.gz");
    let v: Vec<&str> = match cmd {
        Cmd::Eval => vec!["eval", &r, "--iwae", "2", "--out"],
        Cmd::Sample => vec!["sample", &r, "--n", "2", "--frames", "8", "--out"],
        Cmd::Predict => vec!["predict", &r, "--input", s(&walk), "--context", "8", "--horizon", "4", "--out"],
        Cmd::Benchmark => vec!["benchmark", &r, "--windows", "2", "--samples", "2", "--out"],
        Cmd::Resume => vec!["train", "--resume", "--steps", "8", "--out", &r],
    };
    let mut v: Vec<String> = v.into_iter().map(String::from).collect();
    // Outputs go into the run folder, so a failure that wrote anything shows in its snapshot.
    match cmd {
        Cmd::Eval | Cmd::Benchmark => v.push(format!("{r}/out.json")),
        Cmd::Sample | Cmd::Predict => v.push(format!("{r}/out")),
        Cmd::Resume => {}
    }
    v
}

#[test]
fn every_hostile_run_folder_gets_one_line_naming_its_file_and_stays_as_it_was() {
    let root = root();
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let (one, three) = (root.join("source-k1"), root.join("source-k3"));
    train(&one, "1");
    train(&three, "3");
    type Damage = Box<dyn Fn(&Path)>;
    let cases: Vec<(&str, Cmd, &str, Damage)> = vec![
        (
            "config-huge-hidden",
            Cmd::Eval,
            "too large",
            Box::new(|r| {
                edit_json(&r.join("config.json"), |v| {
                    v["model_config"]["encoder_hidden"] = 100_000_000_000u64.into()
                })
            }),
        ),
        (
            "config-huge-decoder",
            Cmd::Eval,
            "MOSYN_MAX_STEP_BYTES",
            Box::new(|r| {
                edit_json(&r.join("config.json"), |v| {
                    v["model_config"]["decoder_hidden"] = 400_000u64.into();
                    v["train"]["batch_size"] = 4096u64.into();
                })
            }),
        ),
        (
            "config-huge-batch",
            Cmd::Resume,
            "MOSYN_MAX_STEP_FRAMES",
            Box::new(|r| {
                edit_json(&r.join("config.json"), |v| v["train"]["batch_size"] = 1_000_000_000u64.into())
            }),
        ),
        (
            "config-missing",
            Cmd::Eval,
            "config.json",
            Box::new(|r| std::fs::remove_file(r.join("config.json")).unwrap()),
        ),
        (
            "config-empty",
            Cmd::Sample,
            "config.json",
            Box::new(|r| std::fs::write(r.join("config.json"), "").unwrap()),
        ),
        (
            "config-binary",
            Cmd::Eval,
            "config.json",
            Box::new(|r| std::fs::write(r.join("config.json"), [0u8, 159, 146, 150, 7]).unwrap()),
        ),
        (
            "config-other-model",
            Cmd::Eval,
            "model_config",
            Box::new(|r| edit_json(&r.join("config.json"), |v| v["model"] = "vrnn".into())),
        ),
        (
            "config-newer-version",
            Cmd::Eval,
            "unknown field",
            Box::new(|r| edit_json(&r.join("config.json"), |v| v["posture_prior"] = true.into())),
        ),
        (
            "config-is-a-folder",
            Cmd::Predict,
            "config.json",
            Box::new(|r| {
                std::fs::remove_file(r.join("config.json")).unwrap();
                std::fs::create_dir(r.join("config.json")).unwrap()
            }),
        ),
        (
            "config-no-bands",
            Cmd::Eval,
            "config.json",
            Box::new(|r| edit_json(&r.join("config.json"), |v| v["bands"]["bands"] = 0.into())),
        ),
        (
            "config-zero-lr",
            Cmd::Resume,
            "lr",
            Box::new(|r| edit_json(&r.join("config.json"), |v| v["train"]["lr"] = 0.0.into())),
        ),
        ("weights-nan", Cmd::Eval, "non-finite", Box::new(|r| poison(&r.join("model.safetensors")))),
        (
            "weights-nan-benchmark",
            Cmd::Benchmark,
            "non-finite",
            Box::new(|r| poison(&r.join("model.safetensors"))),
        ),
        (
            "weights-missing",
            Cmd::Eval,
            "model.safetensors",
            Box::new(|r| std::fs::remove_file(r.join("model.safetensors")).unwrap()),
        ),
        (
            "weights-empty",
            Cmd::Sample,
            "model.safetensors",
            Box::new(|r| std::fs::write(r.join("model.safetensors"), "").unwrap()),
        ),
        (
            "weights-truncated",
            Cmd::Eval,
            "model.safetensors",
            Box::new(|r| {
                let p = r.join("model.safetensors");
                let b = std::fs::read(&p).unwrap();
                std::fs::write(&p, &b[..b.len() / 2]).unwrap();
            }),
        ),
        (
            "weights-overlapping-offsets",
            Cmd::Eval,
            "model.safetensors",
            Box::new(|r| {
                edit_header(&r.join("model.safetensors"), |h, names| {
                    let first = h[&names[0]]["data_offsets"].clone();
                    h.get_mut(&names[1]).unwrap()["data_offsets"] = first;
                })
            }),
        ),
        (
            "weights-offsets-past-the-end",
            Cmd::Predict,
            "model.safetensors",
            Box::new(|r| {
                edit_header(&r.join("model.safetensors"), |h, names| {
                    let last = names.last().unwrap();
                    let end = h[last]["data_offsets"][1].as_u64().unwrap();
                    h.get_mut(last).unwrap()["data_offsets"][1] = (end + 4096).into();
                })
            }),
        ),
        (
            "weights-another-dtype",
            Cmd::Eval,
            "model.safetensors",
            Box::new(|r| {
                edit_header(&r.join("model.safetensors"), |h, names| {
                    h.get_mut(&names[0]).unwrap()["dtype"] = "I32".into();
                })
            }),
        ),
        (
            "weights-huge-declared-tensor",
            Cmd::Eval,
            "model.safetensors",
            Box::new(|r| {
                edit_header(&r.join("model.safetensors"), |h, names| {
                    h.get_mut(&names[0]).unwrap()["shape"] =
                        serde_json::json!([1_000_000_000u64, 1_000_000_000u64]);
                })
            }),
        ),
        ("weights-of-three-bands", Cmd::Eval, "model.safetensors", {
            let other = three.join("model.safetensors");
            Box::new(move |r| std::fs::copy(&other, r.join("model.safetensors")).map(|_| ()).unwrap())
        }),
        (
            "checkpoint-missing",
            Cmd::Resume,
            "checkpoint",
            Box::new(|r| std::fs::remove_dir_all(r.join("checkpoint")).unwrap()),
        ),
        (
            "checkpoint-optimizer-truncated",
            Cmd::Resume,
            "optimizer.safetensors",
            Box::new(|r| {
                let p = r.join("checkpoint/optimizer.safetensors");
                let b = std::fs::read(&p).unwrap();
                std::fs::write(&p, &b[..b.len() - 100]).unwrap();
            }),
        ),
        (
            "checkpoint-state-impossible-step",
            Cmd::Resume,
            "state.json",
            Box::new(|r| edit_json(&r.join("checkpoint/state.json"), |v| v["step"] = 1_000_000.into())),
        ),
        (
            "checkpoint-state-missing",
            Cmd::Resume,
            "state.json",
            Box::new(|r| std::fs::remove_file(r.join("checkpoint/state.json")).unwrap()),
        ),
        (
            "checkpoint-weights-of-another-checkpoint",
            Cmd::Resume,
            "checksum",
            Box::new(|r| {
                std::fs::copy(r.join("model.safetensors"), r.join("checkpoint/model.safetensors")).unwrap();
                poison(&r.join("checkpoint/model.safetensors"));
            }),
        ),
        ("checkpoint-optimizer-of-three-bands", Cmd::Resume, "optimizer.safetensors", {
            let other = three.join("checkpoint/optimizer.safetensors");
            Box::new(move |r| {
                std::fs::copy(&other, r.join("checkpoint/optimizer.safetensors")).unwrap();
                restamp(r, false);
            })
        }),
        (
            "checkpoint-optimizer-incomplete",
            Cmd::Resume,
            "is missing",
            Box::new(|r| {
                drop_tensor(&r.join("checkpoint/optimizer.safetensors"), "v.decoder.l0.weight");
                restamp(r, true);
            }),
        ),
        (
            "checkpoint-optimizer-nan",
            Cmd::Resume,
            "non-finite",
            Box::new(|r| {
                poison(&r.join("checkpoint/optimizer.safetensors"));
                restamp(r, true);
            }),
        ),
        (
            "checkpoint-weights-nan",
            Cmd::Resume,
            "non-finite",
            Box::new(|r| {
                poison(&r.join("checkpoint/model.safetensors"));
                restamp(r, true);
            }),
        ),
    ];
    assert!(cases.len() >= 20);
    let mut failures = Vec::new();
    let mut run_case = |name: &str, cmd: Cmd, needle: &str, run: &Path| {
        let before = snapshot(run);
        let t = Instant::now();
        let a = args(cmd, run);
        // 1 GiB of address space at most: a command that tried to allocate more would die, not fail cleanly.
        let out = Command::new("sh")
            .arg("-c")
            .arg("ulimit -v 1048576 && exec \"$0\" \"$@\"")
            .arg(env!("CARGO_BIN_EXE_mosyn"))
            .args(&a)
            .env("RAYON_NUM_THREADS", "1")
            .env_remove("RUST_BACKTRACE")
            .output()
            .unwrap();
        let took = t.elapsed();
        let err = String::from_utf8_lossy(&out.stderr).trim().to_string();
        let mut wrong = Vec::new();
        if out.status.success() {
            wrong.push("succeeded".to_string());
        }
        if err.lines().count() != 1 || err.contains("panicked") || err.contains("backtrace") {
            wrong.push(format!("not one clean line: {err:?}"));
        }
        if !err.contains(needle) {
            wrong.push(format!("no '{needle}' in {err:?}"));
        }
        if !err.contains(&format!("{}/", run.display())) {
            wrong.push(format!("no file of the folder named in {err:?}"));
        }
        if took > Duration::from_secs(20) {
            wrong.push(format!("took {took:?}"));
        }
        if snapshot(run) != before {
            wrong.push("the folder changed".into());
        }
        if !wrong.is_empty() {
            failures.push(format!("{name} ({cmd:?}): {}", wrong.join("; ")));
        }
    };
    for (name, cmd, needle, damage) in &cases {
        let run = root.join(name);
        copy_dir(&one, &run);
        damage(&run);
        run_case(name, *cmd, needle, &run);
        if std::env::var_os("MOSYN_HOSTILE_CORPUS").is_some() {
            write_seed(&run, &root.join("seeds").join(name));
        }
    }
    // A run folder that is a symbolic link to itself.
    let run = root.join("folder-symlink-loop");
    std::os::unix::fs::symlink(&run, &run).unwrap();
    run_case("folder-symlink-loop", Cmd::Eval, "folder-symlink-loop", &run);
    assert!(
        failures.is_empty(),
        "{} of {} folders:\n{}",
        failures.len(),
        cases.len() + 1,
        failures.join("\n")
    );
    if std::env::var_os("MOSYN_HOSTILE_CORPUS").is_none() {
        let _ = std::fs::remove_dir_all(&root);
    }
}
