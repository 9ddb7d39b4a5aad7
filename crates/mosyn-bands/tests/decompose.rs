//! The decomposition (Eq. 1-2): exact reconstruction on real takes and random signals for every band count,
//! filter and boundary; hand-computed values; agreement with scipy; prefixes that do not look ahead.

use mosyn_bands::{BandError, BandSpec, Boundary, Filter};
use mosyn_data::Take;
use ndarray::{Array2, Array3, ArrayView2, array};
use rand::{Rng, SeedableRng, rngs::StdRng};

const FILTERS: [Filter; 6] = [
    Filter::Box(3),
    Filter::Box(5),
    Filter::Binomial(5),
    Filter::Gaussian(1.5),
    Filter::Gaussian(4.0),
    Filter::Box(1),
];
const BOUNDARIES: [Boundary; 4] = [Boundary::Zero, Boundary::Reflect, Boundary::Replicate, Boundary::Odd];

fn fixtures() -> std::path::PathBuf {
    mosyn_data::paths::fixtures_dir().unwrap()
}

/// Real takes: the embedded CMU walk and soccer (expmap) and the Bandai walk (BVH channels, degrees and units),
/// plus one whole shared Bandai take when the shared data is there.
fn real_signals() -> Vec<(String, Array2<f64>)> {
    let mut paths = vec![
        fixtures().join("cmu/test/walking/walking_1.txt.gz"),
        fixtures().join("cmu/train/soccer/soccer_2.txt.gz"),
        fixtures().join("bvh/bandai_walk_normal_001_first60.bvh"),
    ];
    match mosyn_data::paths::shared_data("bandai-namco-1/data/dataset-1_dance-short_normal_001.bvh") {
        Some(p) => paths.push(p),
        None => notice("../shared/data not found; real-take checks use the embedded fixtures only"),
    }
    paths.into_iter().map(|p| (p.display().to_string(), Take::read(&p, None).unwrap().values)).collect()
}

fn random_signal(rng: &mut StdRng, frames: usize, dims: usize) -> Array2<f64> {
    Array2::from_shape_fn((frames, dims), |_| rng.random_range(-100.0..100.0))
}

/// max |sum of bands - x| / max |x|.
fn reconstruction_error<F: ndarray::NdFloat>(x: ArrayView2<'_, F>, spec: &BandSpec) -> f64 {
    let bands = spec.decompose(x).unwrap();
    assert_eq!(bands.as_array().dim(), (spec.bands, x.nrows(), x.ncols()));
    let scale = x.iter().fold(F::zero(), |m, v| m.max(v.abs())).max(F::min_positive_value());
    let err = (&bands.reconstruct() - &x).iter().fold(F::zero(), |m, v| m.max(v.abs()));
    (err / scale).to_f64().unwrap()
}

#[test]
fn bands_sum_to_the_signal_on_real_takes() {
    for (name, x) in real_signals() {
        let xf: Array2<f32> = x.mapv(|v| v as f32);
        for bands in 1..=6 {
            for filter in FILTERS {
                for boundary in BOUNDARIES {
                    let spec = BandSpec { bands, filter, boundary };
                    let e = reconstruction_error(x.view(), &spec);
                    assert!(e <= 1e-12, "{name} {spec:?}: f64 relative error {e}");
                    let e = reconstruction_error(xf.view(), &spec);
                    assert!(e <= 1e-5, "{name} {spec:?}: f32 relative error {e}");
                }
            }
        }
    }
}

#[test]
fn bands_sum_to_the_signal_on_random_signals() {
    let mut rng = StdRng::seed_from_u64(11);
    // Lengths shorter than the filter, and longer than one parallel block (2048 frames).
    for &(frames, dims) in &[(1, 3), (2, 1), (5, 4), (13, 2), (100, 7), (5000, 3)] {
        let x = random_signal(&mut rng, frames, dims);
        for bands in 1..=6 {
            for filter in FILTERS {
                for boundary in BOUNDARIES {
                    let spec = BandSpec { bands, filter, boundary };
                    let e = reconstruction_error(x.view(), &spec);
                    assert!(e <= 1e-12, "{frames}x{dims} {spec:?}: {e}");
                }
            }
        }
    }
}

/// A direct transcription of Eq. 1-2 for one dimension, index by index.
fn naive(x: &[f64], spec: &BandSpec) -> Vec<Vec<f64>> {
    let taps = spec.filter.taps().unwrap();
    let h = taps.len() as isize / 2;
    let n = x.len();
    let mut u = vec![x.to_vec()];
    for _ in 1..spec.bands {
        let prev = u.last().unwrap();
        let next: Vec<f64> = (0..n as isize)
            .map(|t| (-h..=h).map(|i| taps[(i + h) as usize] * spec.boundary.value(prev, t + i)).sum())
            .collect();
        u.push(next);
    }
    let k = spec.bands;
    let mut out = vec![u[k - 1].clone()];
    for i in 1..k {
        out.push(u[k - 1 - i].iter().zip(&u[k - i]).map(|(a, b)| a - b).collect());
    }
    out
}

#[test]
fn matches_a_direct_transcription_of_the_equations() {
    let mut rng = StdRng::seed_from_u64(12);
    for &frames in &[1usize, 3, 9, 64, 4500] {
        let x = random_signal(&mut rng, frames, 3);
        for filter in [Filter::Box(3), Filter::Binomial(5), Filter::Gaussian(2.5)] {
            for boundary in BOUNDARIES {
                let spec = BandSpec { bands: 4, filter, boundary };
                let bands = spec.decompose(x.view()).unwrap();
                for d in 0..3 {
                    let col: Vec<f64> = x.column(d).to_vec();
                    let want = naive(&col, &spec);
                    for (b, band) in want.iter().enumerate() {
                        for (t, v) in band.iter().enumerate() {
                            assert!(
                                (bands.band(b)[[t, d]] - v).abs() < 1e-10,
                                "{spec:?} T={frames} band {b} t {t}"
                            );
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn hand_computed_values_for_each_boundary() {
    let x: Array2<f64> = array![[1.0], [2.0], [3.0], [4.0], [5.0]];
    // box3, 2 bands: base = smoothed, texture = x - base.
    let cases = [
        (Boundary::Zero, [1.0f64, 2.0, 3.0, 4.0, 3.0]),
        (Boundary::Reflect, [5.0 / 3.0, 2.0, 3.0, 4.0, 13.0 / 3.0]),
        (Boundary::Replicate, [4.0 / 3.0, 2.0, 3.0, 4.0, 14.0 / 3.0]),
        // a line is its own smoothing under point reflection: no texture at the edges either
        (Boundary::Odd, [1.0, 2.0, 3.0, 4.0, 5.0]),
    ];
    for (boundary, base) in cases {
        let b = BandSpec { bands: 2, filter: Filter::Box(3), boundary }.decompose(x.view()).unwrap();
        for t in 0..5 {
            assert!((b.band(0)[[t, 0]] - base[t]).abs() < 1e-15, "{boundary} base {t}");
            assert!((b.band(1)[[t, 0]] - (x[[t, 0]] - base[t])).abs() < 1e-15, "{boundary} texture {t}");
        }
    }
    // 3 bands, reflect: U3 = box3 * U2 by hand. U2 = [5/3, 2, 3, 4, 13/3];
    // U3[0] = (U2[1] + U2[0] + U2[1]) / 3 = (2 + 5/3 + 2) / 3 = 17/9; U3[4] = (4 + 13/3 + 4) / 3 = 37/9.
    let b = BandSpec { bands: 3, filter: Filter::Box(3), boundary: Boundary::Reflect }
        .decompose(x.view())
        .unwrap();
    let u3: [f64; 5] = [17.0 / 9.0, 20.0 / 9.0, 3.0, 34.0 / 9.0, 37.0 / 9.0];
    let u2: [f64; 5] = [5.0 / 3.0, 2.0, 3.0, 4.0, 13.0 / 3.0];
    for t in 0..5 {
        assert!((b.band(0)[[t, 0]] - u3[t]).abs() < 1e-15, "base {t}");
        assert!((b.band(1)[[t, 0]] - (u2[t] - u3[t])).abs() < 1e-15, "coarse texture {t}");
        assert!((b.band(2)[[t, 0]] - (x[[t, 0]] - u2[t])).abs() < 1e-15, "fine texture {t}");
    }
    // Fine texture = x - U2 = [-2/3, 0, 0, 0, 2/3]: energy (4/9 + 4/9) / 5.
    assert!((b.energy()[2] - 8.0 / 45.0).abs() < 1e-15);
}

#[derive(serde::Deserialize)]
struct RefCase {
    filter: String,
    boundary: String,
    bands: usize,
    result: Vec<Vec<Vec<f64>>>,
}

#[derive(serde::Deserialize)]
struct RefFile {
    x: Vec<Vec<f64>>,
    cases: Vec<RefCase>,
    seed_np_convolve_same_box3_bands4: Vec<Vec<Vec<f64>>>,
}

fn to_array3(v: &[Vec<Vec<f64>>]) -> Array3<f64> {
    Array3::from_shape_fn((v.len(), v[0].len(), v[0][0].len()), |(k, t, d)| v[k][t][d])
}

#[test]
fn agrees_with_scipy_and_the_seed_code() {
    let text = std::fs::read_to_string(fixtures().join("reference/bands.json")).unwrap();
    let r: RefFile = serde_json::from_str(&text).unwrap();
    let x = Array2::from_shape_fn((r.x.len(), r.x[0].len()), |(t, d)| r.x[t][d]);
    assert_eq!(r.cases.len(), 9);
    for c in &r.cases {
        let spec = BandSpec {
            bands: c.bands,
            filter: c.filter.parse().unwrap(),
            boundary: c.boundary.parse().unwrap(),
        };
        let got = spec.decompose(x.view()).unwrap();
        let err = (got.as_array() - &to_array3(&c.result)).iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(err < 1e-12, "{} {}: {err}", c.filter, c.boundary);
    }
    let seed =
        BandSpec { bands: 4, filter: Filter::Box(3), boundary: Boundary::Zero }.decompose(x.view()).unwrap();
    let err = (seed.as_array() - &to_array3(&r.seed_np_convolve_same_box3_bands4))
        .iter()
        .fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(err < 1e-12, "seed code: {err}");
}

#[test]
fn a_prefix_does_not_look_ahead_and_batches_match_singles() {
    let (_, x) = real_signals().remove(0);
    let spec = BandSpec { bands: 4, filter: Filter::Gaussian(2.0), boundary: Boundary::Reflect };
    let a = spec.decompose_prefix(x.view(), 50).unwrap();
    let mut y = x.clone();
    y.slice_mut(ndarray::s![50.., ..]).fill(1e6);
    let b = spec.decompose_prefix(y.view(), 50).unwrap();
    assert_eq!(a, b);
    assert_eq!(a.frames(), 50);
    assert_eq!(
        spec.decompose_prefix(x.view(), x.nrows() + 1).unwrap_err(),
        BandError::PrefixTooLong { prefix: x.nrows() + 1, frames: x.nrows() }
    );
    let signals = real_signals();
    let views: Vec<_> = signals.iter().map(|(_, x)| x.view()).collect();
    let batch = spec.decompose_batch(&views).unwrap();
    for (v, b) in views.iter().zip(&batch) {
        assert_eq!(&spec.decompose(*v).unwrap(), b);
    }
}

#[test]
fn decompose_into_reuses_an_array_and_checks_its_shape() {
    let (_, x) = real_signals().remove(1);
    let spec = BandSpec { bands: 4, filter: Filter::Binomial(5), boundary: Boundary::Reflect };
    let mut out = Array3::from_elem((4, x.nrows(), x.ncols()), f64::NAN);
    spec.decompose_into(x.view(), &mut out).unwrap();
    assert_eq!(&out, spec.decompose(x.view()).unwrap().as_array());
    let mut wrong = Array3::zeros((3, x.nrows(), x.ncols()));
    assert!(matches!(spec.decompose_into(x.view(), &mut wrong), Err(BandError::InvalidSpec(_))));
}

#[test]
fn bad_input_is_an_error() {
    let spec = BandSpec::default();
    assert_eq!(
        spec.decompose(Array2::<f64>::zeros((0, 3)).view()).unwrap_err(),
        BandError::Empty { frames: 0, dims: 3 }
    );
    let mut x = Array2::<f64>::zeros((4, 2));
    x[[2, 1]] = f64::NAN;
    assert_eq!(spec.decompose(x.view()).unwrap_err(), BandError::NonFinite { frame: 2, dim: 1 });
    assert!(BandSpec { bands: 0, ..spec }.decompose(Array2::<f64>::zeros((4, 2)).view()).is_err());
    assert!(BandSpec { filter: Filter::Box(4), ..spec }.validate().is_err());
    assert!(BandSpec { filter: Filter::Gaussian(0.0), ..spec }.validate().is_err());
}

#[test]
fn energy_is_the_mean_square() {
    let x = Array2::from_shape_fn((200, 2), |(t, d)| ((t as f64) * 0.3 + d as f64).sin());
    let b = BandSpec::with_bands(3).decompose(x.view()).unwrap();
    let e = b.energy();
    let per = b.energy_per_dim();
    for i in 0..3 {
        let direct = b.band(i).iter().map(|v| v * v).sum::<f64>() / 400.0;
        assert!((e[i] - direct).abs() < 1e-15);
        assert!(((per[[i, 0]] + per[[i, 1]]) / 2.0 - direct).abs() < 1e-15);
    }
    // A slow sine lives in the base band.
    assert!(e[0] > 10.0 * (e[1] + e[2]));
}

/// Prints a notice that libtest does not capture (it captures only the `print!` family), so a skipped check is
/// visible in every test run.
pub fn notice(message: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "notice: {message}");
}
