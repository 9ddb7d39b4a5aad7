//! The protocol against numpy (`scripts/protocol_reference.py` -> `fixtures/reference/protocol.json`): the
//! legacy `RandomState.randint` draws for several seeds and ranges, the window starts of every test action of the
//! embedded set, and the zero-velocity Euler errors; and, when `../shared/data` is present, the same protocol on
//! the full-precision source files (downsampled by 2 here) agrees with the embedded 6-digit copy.
#![allow(clippy::print_stdout)] // the skip notice

use std::path::PathBuf;

use mosyn_eval::RandomState;
use mosyn_eval::baseline::zero_velocity;
use mosyn_eval::protocol::{Protocol, mean_error};

fn reference() -> serde_json::Value {
    let p = mosyn_data::paths::fixtures_dir().unwrap().join("reference/protocol.json");
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

fn embedded() -> PathBuf {
    mosyn_data::paths::embedded_cmu().unwrap()
}

#[test]
fn randint_draws_equal_numpys() {
    let r = reference();
    let cases = r["randint"].as_array().unwrap();
    assert!(cases.len() >= 40);
    for c in cases {
        let (seed, low, high) =
            (c["seed"].as_u64().unwrap(), c["low"].as_i64().unwrap(), c["high"].as_i64().unwrap());
        let mut rng = RandomState::new(seed as u32);
        let got: Vec<i64> = (0..20).map(|_| rng.randint(low, high).unwrap()).collect();
        let want: Vec<i64> = c["draws"].as_array().unwrap().iter().map(|v| v.as_i64().unwrap()).collect();
        assert_eq!(got, want, "seed {seed}, randint({low}, {high})");
    }
}

#[test]
fn window_starts_and_zero_velocity_errors_equal_numpys() {
    let r = reference();
    // The embedded files are already downsampled by 2.
    let p = Protocol { downsample: 1, ..Protocol::default() };
    let set = p.test_set(&embedded()).unwrap();
    let absent: Vec<&str> = r["absent"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
    assert_eq!(set.absent, absent);
    assert_eq!(set.actions.len(), 6);
    for aw in &set.actions {
        let want = &r["windows"][&aw.action];
        assert_eq!(aw.frames as u64, want["frames"].as_u64().unwrap(), "{}", aw.action);
        let starts: Vec<usize> =
            want["starts"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap() as usize).collect();
        assert_eq!(aw.starts, starts, "{}", aw.action);
        let got = mean_error(aw, &p, |c| zero_velocity(c, p.horizon)).unwrap();
        let want: Vec<f64> =
            r["zero_velocity"][&aw.action].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        assert_eq!(got.len(), 25);
        for (t, (a, b)) in got.iter().zip(&want).enumerate() {
            assert!((a - b).abs() <= 1e-9 * b.abs().max(1.0), "{} frame {t}: {a} vs numpy {b}", aw.action);
        }
    }
}

#[test]
fn the_source_files_downsampled_give_the_embedded_windows() {
    let Some(shared) = mosyn_data::paths::shared_data("cmu-mocap-subset") else {
        println!("skipped: ../shared/data/cmu-mocap-subset is absent");
        return;
    };
    let full = Protocol::default().test_set(&shared).unwrap();
    let p = Protocol { downsample: 1, ..Protocol::default() };
    let emb = p.test_set(&embedded()).unwrap();
    assert_eq!(full.absent, emb.absent);
    for (a, b) in full.actions.iter().zip(&emb.actions) {
        assert_eq!((a.frames, &a.starts), (b.frames, &b.starts), "{}", a.action);
        let ea = mean_error(a, &Protocol::default(), |c| zero_velocity(c, 25)).unwrap();
        let eb = mean_error(b, &p, |c| zero_velocity(c, 25)).unwrap();
        for (x, y) in ea.iter().zip(&eb) {
            assert!((x - y).abs() < 1e-3, "{}: {x} vs {y} (6-digit copy)", a.action);
        }
    }
}

/// NPSS equals the reference formula (numpy, quirk included) on smooth signals: 2 sequences x 25 frames x 3 dims.
#[test]
fn npss_equals_the_reference_formula() {
    let r = reference();
    let cases = r["npss"].as_array().unwrap();
    assert_eq!(cases.len(), 3);
    let to_arrays = |v: &serde_json::Value| -> Vec<ndarray::Array2<f64>> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|seq| {
                let rows: Vec<Vec<f64>> = serde_json::from_value(seq.clone()).unwrap();
                ndarray::Array2::from_shape_fn((rows.len(), rows[0].len()), |(t, d)| rows[t][d])
            })
            .collect()
    };
    for c in cases {
        let (gt, pred) = (to_arrays(&c["gt"]), to_arrays(&c["pred"]));
        let mut n = mosyn_eval::npss::Npss::default();
        for (p, g) in pred.iter().zip(&gt) {
            n.add(p.view(), g.view(), &[0, 1, 2]);
        }
        let want = c["npss"].as_f64().unwrap();
        assert!((n.value() - want).abs() < 1e-9, "{} vs {want}", n.value());
    }
}
