//! The `mosyn` binary end to end: inspect, decompose (+ plot), convert, and bad input (exit code, one line
//! naming the file and line, no output file left behind, an existing output untouched).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use mosyn_data::{Take, read_array3, read_bvh, read_matrix};

fn fixtures() -> PathBuf {
    mosyn_data::paths::fixtures_dir().unwrap()
}

fn mosyn(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mosyn")).args(args).output().unwrap()
}

fn tmp(name: &str) -> PathBuf {
    tmp_in("shared", name)
}

/// A file in a folder of its own for one test (so that one test's checks do not see another's files).
fn tmp_in(test: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("mosyn-cli-{}", std::process::id())).join(test);
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn ok(out: &Output) -> String {
    assert!(out.status.success(), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout.clone()).unwrap()
}

#[test]
fn inspect_reports_format_frames_rate_and_joints() {
    let bvh = fixtures().join("bvh/cmu_02_01_first120.bvh");
    let text = ok(&mosyn(&["inspect", s(&bvh)]));
    assert!(text.contains("bvh (31 joints, 96 channels)") && text.contains("frames      120"), "{text}");
    assert!(text.contains("LeftUpLeg") && text.contains("Zrotation Yrotation Xrotation"));
    let rows = fixtures().join("cmu/test/walking/walking_1.txt.gz");
    let text = ok(&mosyn(&["inspect", s(&rows)]));
    assert!(
        text.contains("expmap cmu (38 joints, 117 values per row)") && text.contains("60.000 frames/s"),
        "{text}"
    );
    assert!(text.contains("(constant)"));
}

#[test]
fn decompose_writes_bands_that_sum_to_the_input_and_a_plot() {
    let input = fixtures().join("cmu/test/walking/walking_1.txt.gz");
    let out = tmp("walk_bands.npy");
    let png = tmp("walk_bands.png");
    ok(&mosyn(&[
        "decompose",
        s(&input),
        "--bands",
        "4",
        "--filter",
        "binomial5",
        "--boundary",
        "replicate",
        "--out",
        s(&out),
        "--plot",
        s(&png),
        "--channels",
        "9,10,11",
    ]));
    let bands = read_array3(&out).unwrap();
    let x = Take::read(&input, None).unwrap().values;
    assert_eq!(bands.dim(), (4, x.nrows(), 117));
    let sum = bands.sum_axis(ndarray::Axis(0));
    assert!((&sum - &x).iter().all(|e| e.abs() < 1e-12));
    let head = std::fs::read(&png).unwrap();
    assert_eq!(&head[..8], b"\x89PNG\r\n\x1a\n");
    // BVH input, channel values as stored; and a representation.
    let bvh = fixtures().join("bvh/bandai_walk_normal_001_first60.bvh");
    ok(&mosyn(&["decompose", s(&bvh), "--bands", "3", "--out", s(&out)]));
    assert_eq!(read_array3(&out).unwrap().dim(), (3, 60, 132));
    ok(&mosyn(&["decompose", s(&input), "--bands", "2", "--repr", "quat", "--out", s(&out)]));
    assert_eq!(read_array3(&out).unwrap().dim(), (2, x.nrows(), 3 + 38 * 4));
}

#[test]
fn decompose_reads_npy() {
    let rows = fixtures().join("cmu/test/running/running_1.txt.gz");
    let positions = tmp("running_positions.npy");
    ok(&mosyn(&["convert", s(&rows), "--to", "positions", "--out", s(&positions)]));
    let p = read_matrix(&positions).unwrap();
    assert_eq!(p.ncols(), 38 * 3);
    let out = tmp("running_bands.npy");
    ok(&mosyn(&["decompose", s(&positions), "--bands", "5", "--filter", "gaussian:2", "--out", s(&out)]));
    assert_eq!(read_array3(&out).unwrap().dim(), (5, p.nrows(), 114));
}

#[test]
fn convert_to_every_target() {
    let rows = fixtures().join("cmu/test/walking/walking_1.txt.gz");
    let bvh_out = tmp("walk.bvh");
    ok(&mosyn(&["convert", s(&rows), "--to", "bvh", "--out", s(&bvh_out)]));
    let b = read_bvh(&bvh_out).unwrap();
    assert_eq!((b.skeleton.len(), b.motion.frames()), (31, 180));
    let csv = tmp("walk_euler.csv");
    ok(&mosyn(&["convert", s(&rows), "--to", "euler", "--out", s(&csv), "--downsample", "2"]));
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.starts_with("root.position_x,root.position_y,root.position_z,root.euler_1"));
    assert_eq!(text.lines().count(), 1 + 90);
    let bandai = fixtures().join("bvh/bandai_walk_normal_001_first60.bvh");
    let q = tmp("bandai_quat.npy");
    ok(&mosyn(&["convert", s(&bandai), "--to", "quat", "--out", s(&q)]));
    assert_eq!(read_matrix(&q).unwrap().dim(), (60, 22 * 3 + 22 * 4));
    let e = tmp("bandai_expmap.csv");
    ok(&mosyn(&["convert", s(&bandai), "--to", "expmap", "--out", s(&e)]));
    assert!(std::fs::read_to_string(&e).unwrap().starts_with("joint_Root.Xposition,"));
    let again = tmp("bandai_again.bvh");
    ok(&mosyn(&["convert", s(&bandai), "--to", "bvh", "--out", s(&again), "--decimals", "6"]));
    assert_eq!(read_bvh(&again).unwrap().skeleton, read_bvh(&bandai).unwrap().skeleton);
}

#[derive(serde::Deserialize)]
struct Expected {
    contains: String,
    line: Option<usize>,
}

#[test]
fn bad_input_is_one_line_with_file_and_line_and_leaves_no_output() {
    let dir = fixtures().join("bad");
    let cases: std::collections::BTreeMap<String, Expected> =
        serde_json::from_str(&std::fs::read_to_string(dir.join("expected.json")).unwrap()).unwrap();
    let out = tmp_in("bad", "never.npy");
    let kept = tmp_in("bad", "kept.npy");
    std::fs::write(&kept, b"previous result").unwrap();
    for (name, want) in &cases {
        let path = dir.join(name);
        for target in [&out, &kept] {
            let r = mosyn(&["decompose", s(&path), "--out", s(target)]);
            assert_eq!(r.status.code(), Some(1), "{name}");
            let err = String::from_utf8(r.stderr).unwrap();
            assert_eq!(err.lines().count(), 1, "{name}: {err}");
            assert!(err.contains(s(&path)) && err.contains(&want.contains), "{name}: {err}");
            if let Some(line) = want.line {
                assert!(err.contains(&format!("line {line}")), "{name}: {err}");
            }
            assert!(!err.contains("panicked"));
        }
        assert!(!out.exists(), "{name}: no output file on failure");
        assert_eq!(std::fs::read(&kept).unwrap(), b"previous result", "{name}: existing output untouched");
    }
    let leftovers: Vec<_> = std::fs::read_dir(out.parent().unwrap())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
}

#[test]
fn bad_options_are_one_line_errors() {
    let input = fixtures().join("cmu/test/walking/walking_1.txt.gz");
    let out = tmp("opt.npy");
    for (args, want) in [
        (vec!["--filter", "box4"], "box4"),
        (vec!["--filter", "median3"], "median3"),
        (vec!["--boundary", "wrap"], "wrap"),
        (vec!["--bands", "0"], "bands must be in 1..=64"),
        (vec!["--bands", "x"], "'x'"),
        (vec!["--channels", "500", "--plot", "/tmp/never.png"], "channel 500 does not exist"),
    ] {
        let mut a = vec!["decompose", s(&input), "--out", s(&out)];
        a.extend(args.iter().copied());
        let r = mosyn(&a);
        assert!(!r.status.success(), "{args:?}");
        let err = String::from_utf8(r.stderr).unwrap();
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(want), "{args:?}: {err}");
        assert!(!out.exists());
    }
    let r = mosyn(&["convert", s(&input), "--to", "fbx", "--out", "x.fbx"]);
    assert_eq!(r.status.code(), Some(2));
    let r = mosyn(&["convert", s(&input), "--to", "bvh", "--out", "/no/such/folder/x.bvh"]);
    assert!(String::from_utf8(r.stderr).unwrap().contains("does not exist"));
    let r = mosyn(&["convert", s(&input), "--to", "euler", "--out", s(&tmp("x.bvh"))]);
    assert!(String::from_utf8(r.stderr).unwrap().contains("must be .csv or .npy"));
}
