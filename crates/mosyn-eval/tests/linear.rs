//! The linear reference against numpy (`scripts/linear_ar_reference.py --json` -> `fixtures/reference/linear.json`):
//! fitted to the embedded training takes, its continuations' per-frame Euler errors on every test action's
//! protocol windows; and it beats zero velocity at every reported horizon on the action average.

use mosyn_eval::baseline::zero_velocity;
use mosyn_eval::linear::{LinearFit, LinearReference};
use mosyn_eval::protocol::{Protocol, REPORTED_FRAMES, mean_error};

#[test]
fn the_linear_references_errors_equal_numpys_and_beat_zero_velocity() {
    let fixtures = mosyn_data::paths::fixtures_dir().unwrap();
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixtures.join("reference/linear.json")).unwrap())
            .unwrap();
    let fit = LinearFit {
        lags: r["lags"].as_u64().unwrap() as usize,
        step: r["step"].as_u64().unwrap() as usize,
        window: r["window"].as_u64().unwrap() as usize,
        stride: r["stride"].as_u64().unwrap() as usize,
    };
    assert_eq!(fit, LinearFit::default());
    let root = mosyn_data::paths::embedded_cmu().unwrap();
    let p = Protocol { downsample: 1, ..Protocol::default() }; // the embedded files hold every 2nd frame already
    let reference = LinearReference::fit_folder(&root, p.downsample, fit).unwrap().expect("training takes");
    let set = p.test_set(&root).unwrap();
    let (mut linear, mut zv) = (vec![0.0; p.horizon], vec![0.0; p.horizon]);
    for aw in &set.actions {
        let got = mean_error(aw, &p, |c| reference.predict(c, p.horizon)).unwrap();
        let want: Vec<f64> =
            r["errors"][&aw.action].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        assert_eq!(got.len(), want.len());
        for (t, (a, b)) in got.iter().zip(&want).enumerate() {
            assert!((a - b).abs() <= 1e-7 * b.abs().max(1.0), "{} frame {t}: {a} vs numpy {b}", aw.action);
        }
        let z = mean_error(aw, &p, |c| zero_velocity(c, p.horizon)).unwrap();
        let n = set.actions.len() as f64;
        linear.iter_mut().zip(&got).for_each(|(s, v)| *s += v / n);
        zv.iter_mut().zip(&z).for_each(|(s, v)| *s += v / n);
    }
    for f in REPORTED_FRAMES {
        assert!(linear[f] < zv[f], "frame {f}: linear {} against zero velocity {}", linear[f], zv[f]);
    }
}

/// A folder without training takes has no reference (the benchmark then leaves its row out).
#[test]
fn no_training_takes_no_reference() {
    let dir = std::env::temp_dir().join(format!("mosyn-linear-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("test")).unwrap();
    assert!(LinearReference::fit_folder(&dir, 1, LinearFit::default()).unwrap().is_none());
    std::fs::remove_dir_all(&dir).unwrap();
}
