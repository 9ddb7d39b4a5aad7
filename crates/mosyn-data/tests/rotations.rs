//! Rotation conversions: round trips on random rotations (f64 and f32), agreement with scipy, the benchmark's
//! conventions against a numpy transcription, and gimbal lock.

mod common;

use mosyn_data::rotation::*;
use rand::{Rng, SeedableRng, rngs::StdRng};

fn max_diff(a: &Mat3<f64>, b: &Mat3<f64>) -> f64 {
    (0..3).flat_map(|r| (0..3).map(move |c| (a[r][c] - b[r][c]).abs())).fold(0.0, f64::max)
}

fn random_rotation(rng: &mut StdRng) -> Mat3<f64> {
    // Uniform on SO(3): a random unit quaternion.
    loop {
        let q = Quat {
            w: rng.random_range(-1.0..1.0),
            x: rng.random_range(-1.0..1.0),
            y: rng.random_range(-1.0..1.0),
            z: rng.random_range(-1.0..1.0),
        };
        let n = q.norm();
        if n > 0.1 && n < 1.0 {
            return q.normalized().to_matrix();
        }
    }
}

#[test]
fn euler_round_trips_in_every_order() {
    let mut rng = StdRng::seed_from_u64(1);
    for _ in 0..20_000 {
        let m = random_rotation(&mut rng);
        for order in EulerOrder::ALL {
            let e = matrix_to_euler(order, &m);
            assert!(e[1].abs() <= std::f64::consts::FRAC_PI_2 + 1e-15);
            let back = euler_to_matrix(order, e);
            assert!(max_diff(&m, &back) < 1e-9, "{order}: {e:?}");
        }
    }
}

#[test]
fn gimbal_lock_is_exact_in_every_order() {
    use std::f64::consts::FRAC_PI_2;
    let mut rng = StdRng::seed_from_u64(2);
    for order in EulerOrder::ALL {
        for &b in &[FRAC_PI_2, -FRAC_PI_2, FRAC_PI_2 - 1e-9, -FRAC_PI_2 + 1e-12] {
            for _ in 0..200 {
                let e = [rng.random_range(-3.0..3.0), b, rng.random_range(-3.0..3.0)];
                let m = euler_to_matrix(order, e);
                let back = euler_to_matrix(order, matrix_to_euler(order, &m));
                assert!(max_diff(&m, &back) < 1e-9, "{order} {e:?}");
            }
        }
    }
}

#[test]
fn quaternion_and_expmap_round_trips() {
    let mut rng = StdRng::seed_from_u64(3);
    for _ in 0..20_000 {
        let m = random_rotation(&mut rng);
        let q = Quat::from_matrix(&m);
        assert!((q.norm() - 1.0).abs() < 1e-12 && q.w >= 0.0);
        assert!(max_diff(&m, &q.to_matrix()) < 1e-9);
        let r = matrix_to_expmap(&m);
        assert!(max_diff(&m, &expmap_to_matrix(r)) < 1e-9);
        let q2 = expmap_to_quat(r);
        assert!(max_diff(&m, &q2.to_matrix()) < 1e-9);
        let r2 = quat_to_expmap(q2);
        assert!(r.iter().zip(r2).all(|(a, b)| (a - b).abs() < 1e-9));
        for order in EulerOrder::ALL {
            let e = quat_to_euler(order, q);
            assert!(max_diff(&m, &euler_to_quat(order, e).to_matrix()) < 1e-9);
            assert!(
                max_diff(&m, &expmap_to_matrix(euler_to_expmap(order, expmap_to_euler(order, r)))) < 1e-9
            );
        }
    }
    // Tiny and near-π angles.
    for &t in &[0.0, 1e-12, 1e-6, 1e-4, 0.5, std::f64::consts::PI - 1e-9] {
        let r = [t * 0.6, -t * 0.8, 0.0];
        let m = expmap_to_matrix(r);
        assert!(max_diff(&m, &expmap_to_matrix(matrix_to_expmap(&m))) < 1e-9, "{t}");
        assert!(max_diff(&m, &expmap_to_quat(r).to_matrix()) < 1e-12, "{t}");
    }
}

#[test]
fn f32_round_trips() {
    let mut rng = StdRng::seed_from_u64(4);
    for _ in 0..5_000 {
        let m64 = random_rotation(&mut rng);
        let m: Mat3<f32> = m64.map(|row| row.map(|v| v as f32));
        for order in EulerOrder::ALL {
            let back = euler_to_matrix(order, matrix_to_euler(order, &m));
            let d =
                (0..3).flat_map(|r| (0..3).map(move |c| (m[r][c] - back[r][c]).abs())).fold(0.0f32, f32::max);
            assert!(d < 1e-5, "{order} {d}");
        }
        let back = expmap_to_matrix(matrix_to_expmap(&m));
        let d = (0..3).flat_map(|r| (0..3).map(move |c| (m[r][c] - back[r][c]).abs())).fold(0.0f32, f32::max);
        assert!(d < 1e-5);
    }
}

#[derive(serde::Deserialize)]
struct RotCase {
    order: String,
    angles: [f64; 3],
    matrix: Mat3<f64>,
    quat_wxyz: [f64; 4],
    expmap: [f64; 3],
}

#[derive(serde::Deserialize)]
struct RotFile {
    cases: Vec<RotCase>,
}

#[test]
fn euler_orders_match_scipy_intrinsic() {
    let text = std::fs::read_to_string(common::fixtures().join("reference/rotations.json")).unwrap();
    let f: RotFile = serde_json::from_str(&text).unwrap();
    assert_eq!(f.cases.len(), 36);
    for c in f.cases {
        let order: EulerOrder = c.order.parse().unwrap();
        let m = euler_to_matrix(order, c.angles);
        assert!(max_diff(&m, &c.matrix) < 1e-12, "{}", c.order);
        let q = Quat::from_matrix(&m);
        let sign = if c.quat_wxyz[0] < 0.0 { -1.0 } else { 1.0 };
        assert!(q.to_array().iter().zip(c.quat_wxyz).all(|(a, b)| (a - sign * b).abs() < 1e-12));
        let r = matrix_to_expmap(&m);
        assert!(r.iter().zip(c.expmap).all(|(a, b)| (a - b).abs() < 1e-9), "{r:?} {:?}", c.expmap);
    }
}

#[derive(serde::Deserialize)]
struct BenchFrame {
    row: Vec<f64>,
    euler: Vec<f64>,
}

#[derive(serde::Deserialize)]
struct Gimbal {
    matrix: Mat3<f64>,
    euler: [f64; 3],
}

#[derive(serde::Deserialize)]
struct BenchFile {
    frames: Vec<BenchFrame>,
    gimbal: Vec<Gimbal>,
}

#[test]
fn benchmark_conventions_match_the_published_code() {
    let text = std::fs::read_to_string(common::fixtures().join("reference/benchmark.json")).unwrap();
    let f: BenchFile = serde_json::from_str(&text).unwrap();
    for fr in &f.frames {
        for j in 0..38 {
            let r = [fr.row[3 + 3 * j], fr.row[4 + 3 * j], fr.row[5 + 3 * j]];
            let e = benchmark_expmap_to_euler(r);
            for k in 0..3 {
                assert!((e[k] - fr.euler[3 * j + k]).abs() < 1e-12, "joint {j}: {e:?}");
            }
            // The inverse gives the rotation back, up to the published matrix's own float32-epsilon error
            // (it is not exactly orthogonal).
            let m = expmap2rotmat(r);
            assert!(max_diff(&m, &benchmark_euler_to_matrix(e)) < 1e-6);
        }
    }
    for g in &f.gimbal {
        assert_eq!(rotmat2euler(&g.matrix), g.euler);
    }
}

#[test]
fn benchmark_expmap2rotmat_is_rodrigues() {
    let mut rng = StdRng::seed_from_u64(5);
    for _ in 0..1000 {
        let r = [rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0)];
        // The float32-epsilon in the published axis normalisation costs ~1e-7 relative.
        assert!(max_diff(&expmap2rotmat(r), &expmap_to_matrix(r)) < 1e-6);
    }
}
