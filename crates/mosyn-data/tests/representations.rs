//! Representations on real takes: Euler unwrapping removes every jump > π, expmaps and quaternions are
//! continuous, and encode -> decode gives back the same rotations (same world positions).

mod common;

use std::path::PathBuf;

use mosyn_data::{Heading, Layout, Reference, Representation, Take, decode, encode, feature_names};
use ndarray::Array2;

fn takes() -> Vec<Take> {
    let mut paths: Vec<PathBuf> = common::files(&common::fixtures().join("bvh"), ".bvh");
    paths.push(common::fixtures().join("cmu/test/walking/walking_1.txt.gz"));
    paths.push(common::fixtures().join("cmu/test/washwindow/washwindow_1.txt.gz"));
    if let Some(d) = common::shared("bandai-namco-1/data") {
        // Takes whose angles cross ±180 degrees.
        for name in [
            "dataset-1_dash_angry_001.bvh",
            "dataset-1_kick_normal_001.bvh",
            "dataset-1_walk-back_giant_001.bvh",
        ] {
            paths.push(d.join(name));
        }
    }
    paths.iter().map(|p| Take::read(p, None).unwrap()).collect()
}

fn max_step(x: &Array2<f64>, cols: &[usize]) -> f64 {
    let mut worst = 0.0f64;
    for &c in cols {
        for f in 1..x.nrows() {
            worst = worst.max((x[[f, c]] - x[[f - 1, c]]).abs());
        }
    }
    worst
}

fn max_position_error(a: &Take, values: Array2<f64>) -> f64 {
    let b = Take { values, ..a.clone() };
    let (pa, pb) = (a.positions().unwrap(), b.positions().unwrap());
    (&pa - &pb).iter().fold(0.0f64, |m, v| m.max(v.abs()))
}

#[test]
fn euler_has_no_jump_over_pi_and_decodes_to_the_same_rotations() {
    let mut raw_jumps = 0;
    for take in takes() {
        let x = encode(&take.layout, take.values.view(), Representation::Euler).unwrap();
        let names = feature_names(&take.layout, Representation::Euler).unwrap();
        let rot: Vec<usize> = (0..names.len())
            .filter(|&c| {
                names[c].contains("rotation") || names[c].contains(".euler_") || names[c].contains("expmap")
            })
            .collect();
        assert!(!rot.is_empty());
        assert!(max_step(&x, &rot) <= std::f64::consts::PI, "{}: jump {}", take.name, max_step(&x, &rot));
        if matches!(take.layout, Layout::Bvh(_)) {
            let stored_rad = take.values.mapv(f64::to_radians);
            let stored_rot: Vec<usize> =
                (0..names.len()).filter(|&c| take.layout.column_names()[c].contains("rotation")).collect();
            if max_step(&stored_rad, &stored_rot) > std::f64::consts::PI {
                raw_jumps += 1;
            }
        }
        let back = decode(&take.layout, x.view(), Representation::Euler).unwrap();
        let err = max_position_error(&take, back);
        assert!(err < 1e-6, "{}: positions moved by {err}", take.name);
    }
    if common::shared("bandai-namco-1/data").is_some() {
        assert!(raw_jumps >= 1, "the chosen Bandai takes wrap at ±180 degrees as stored");
    }
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt()
}

/// Each frame's expmap is the one of its equivalents `u (θ + 2πn)` nearest the previous frame.
fn assert_nearest_expmaps(name: &str, x: &Array2<f64>, first: usize) {
    for f in 1..x.nrows() {
        let r: Vec<f64> = (0..3).map(|k| x[[f, first + k]]).collect();
        let prev: Vec<f64> = (0..3).map(|k| x[[f - 1, first + k]]).collect();
        let theta = dist(&r, &[0.0; 3]);
        if theta < 1e-9 {
            continue;
        }
        for n in [-2.0, -1.0, 1.0, 2.0] {
            let alt: Vec<f64> = r.iter().map(|v| v / theta * (theta + n * std::f64::consts::TAU)).collect();
            assert!(dist(&r, &prev) <= dist(&alt, &prev) + 1e-12, "{name}: frame {f} columns {first}..");
        }
    }
}

#[test]
fn expmap_and_quaternion_are_continuous_and_invertible() {
    for take in takes() {
        for repr in [Representation::Expmap, Representation::Quaternion] {
            let x = encode(&take.layout, take.values.view(), repr).unwrap();
            let names = feature_names(&take.layout, repr).unwrap();
            assert_eq!(names.len(), x.ncols());
            for (c, n) in names.iter().enumerate() {
                if n.ends_with(".expmap_x") {
                    assert_nearest_expmaps(&take.name, &x, c);
                }
                if n.ends_with(".quat_w") {
                    for f in 1..x.nrows() {
                        let dot: f64 = (0..4).map(|k| x[[f, c + k]] * x[[f - 1, c + k]]).sum();
                        assert!(dot >= 0.0, "{}: quaternion sign flips at frame {f}", take.name);
                    }
                }
            }
            let back = decode(&take.layout, x.view(), repr).unwrap();
            let err = max_position_error(&take, back);
            assert!(err < 1e-6, "{} {repr}: positions moved by {err}", take.name);
        }
        let stored = encode(&take.layout, take.values.view(), Representation::Stored).unwrap();
        assert_eq!(stored, take.values);
    }
}

/// The largest difference between two takes' root rotations (as matrices) and root positions.
fn root_error(a: &Take, b: &Array2<f64>) -> (f64, f64) {
    let pa = a.positions().unwrap();
    let pb = Take { values: b.clone(), ..a.clone() }.positions().unwrap();
    let rel = |p: &ndarray::Array3<f64>, f: usize, j: usize| [0, 1, 2].map(|c| p[[f, j, c]] - p[[f, 0, c]]);
    let (mut pos, mut dir) = (0.0f64, 0.0f64);
    for f in 0..pa.dim().0 {
        for j in 0..pa.dim().1 {
            for c in 0..3 {
                pos = pos.max((pa[[f, j, c]] - pb[[f, j, c]]).abs());
            }
            let (ra, rb) = (rel(&pa, f, j), rel(&pb, f, j));
            dir = dir.max(dist(&ra, &rb));
        }
    }
    (pos, dir)
}

#[test]
fn the_heading_frame_decodes_real_takes_exactly() {
    let cases = takes().into_iter().flat_map(|t| {
        [
            (Reference::Root, false, false),
            (Reference::Lowest, false, false),
            (Reference::Lowest, true, false),
            (Reference::Lowest, true, true),
            (Reference::Root, false, true),
        ]
        .map(|(point, level, compand)| (t.clone(), point, level, compand))
    });
    for (take, height, level, compand) in cases {
        let heading =
            Heading::fit(&take.layout, &[&take], height).unwrap().levelled(level).companded(compand);
        for repr in [
            Representation::Euler,
            Representation::Expmap,
            Representation::Quaternion,
            Representation::Stored,
        ] {
            assert_eq!(
                heading.up,
                mosyn_data::Vertical::Y_UP,
                "{}: every take here is recorded Y-up",
                take.name
            );
            let (x, anchor) = heading.encode(&take.layout, take.values.view(), repr).unwrap();
            let names = heading.feature_names(&take.layout, repr).unwrap();
            assert_eq!(names.len(), x.ncols());
            let back = heading.decode(&take.layout, x.view(), repr, &anchor).unwrap();
            assert_eq!(
                anchor.floor == 0.0,
                !level,
                "{}: the floor is in the anchor when levelled",
                take.name
            );
            // Every joint where it was: the root's integrated place and turn, and each joint's pose around it.
            let (pos, rel) = root_error(&take, &back);
            let scale = take.positions().unwrap().iter().fold(0.0f64, |m, v| m.max(v.abs()));
            assert!(pos < 1e-9 * scale.max(1.0), "{} {repr}: positions moved by {pos}", take.name);
            assert!(rel < 1e-9 * scale.max(1.0), "{} {repr}: the pose moved by {rel}", take.name);
            // Height, tilt and turn are bounded; the tilt has no part along the vertical.
            let u = heading.up.axis.index();
            let r0 = names.iter().position(|n| n.starts_with("root.")).unwrap();
            let tilt_u = x.column(r0 + 3 + u).iter().fold(0.0f64, |m, v| m.max(v.abs()));
            assert!(tilt_u < 1e-9, "{}: tilt along up {tilt_u}", take.name);
            let r0 = names.iter().position(|n| n.starts_with("root.")).unwrap();
            assert!(x.column(r0 + 6).iter().all(|t| t.abs() <= std::f64::consts::PI));
        }
    }
}

/// A levelled floor puts every take's median lowest point at height 0 (the CMU takes were captured at floors
/// from -79 to +124 mm under one skeleton), in the height feature and in a sequence decoded from the origin,
/// and moves nothing else: the features other than the height are those of the stored floor.
#[test]
fn a_levelled_floor_stands_every_take_at_zero() {
    let mut floors = Vec::new();
    for take in takes() {
        let stored = Heading::fit(&take.layout, &[&take], Reference::Lowest).unwrap();
        let level = stored.levelled(true);
        let floor = level.floor(&take.layout, take.values.view()).unwrap();
        floors.push(floor);
        let (xs, _) = stored.encode(&take.layout, take.values.view(), Representation::Euler).unwrap();
        let (xl, anchor) = level.encode(&take.layout, take.values.view(), Representation::Euler).unwrap();
        assert_eq!(anchor.floor, floor);
        let names = level.feature_names(&take.layout, Representation::Euler).unwrap();
        let h = names.iter().position(|n| n.starts_with("root.lowest_")).unwrap() + 2;
        for c in 0..xs.ncols() {
            let shift = if c == h { floor } else { 0.0 };
            for t in 0..xs.nrows() {
                assert!(
                    (xs[[t, c]] - shift - xl[[t, c]]).abs() < 1e-9,
                    "{}: feature {c} frame {t}",
                    take.name
                );
            }
        }
        let mut hs: Vec<f64> = xl.column(h).to_vec();
        hs.sort_by(f64::total_cmp);
        assert!(hs[hs.len() / 2].abs() < 1e-9, "{}: median height {}", take.name, hs[hs.len() / 2]);
        let origin = mosyn_data::Anchor::origin();
        let back = Take {
            values: level.decode(&take.layout, xl.view(), Representation::Euler, &origin).unwrap(),
            ..take.clone()
        };
        let low = lowest(&take, &back.values, level.joint);
        let mut ys: Vec<f64> = low.iter().map(|l| l[0]).collect();
        ys.sort_by(f64::total_cmp);
        let scale = take.layout.position_scale();
        assert!(
            ys[ys.len() / 2].abs() < 1e-9 * scale.max(1.0),
            "{}: decoded floor {}",
            take.name,
            ys[ys.len() / 2]
        );
    }
    let spread = floors.iter().fold(f64::NEG_INFINITY, |m, &f| m.max(f))
        - floors.iter().fold(f64::INFINITY, |m, &f| m.min(f));
    assert!(spread > 0.0, "the takes here were captured at one floor: {floors:?}");
}

/// Per frame, the lowest joint at or below `root` (the takes here are Y-up): its vertical coordinate, and its
/// horizontal step from the frame before (x, z; zero in the first frame), from stored values through forward
/// kinematics.
fn lowest(take: &Take, values: &Array2<f64>, root: usize) -> Vec<[f64; 3]> {
    let parents = take.layout.parents().unwrap();
    let mut below = vec![false; parents.len()];
    for j in 0..parents.len() {
        below[j] = j == root || parents[j].is_some_and(|p| below[p]);
    }
    let p = Take { values: values.clone(), ..take.clone() }.positions().unwrap();
    (0..p.dim().0)
        .map(|f| {
            let j =
                (0..p.dim().1).filter(|&j| below[j]).min_by(|&a, &b| p[[f, a, 1]].total_cmp(&p[[f, b, 1]]));
            let j = j.unwrap();
            let g = f.saturating_sub(1);
            [p[[f, j, 1]], p[[f, j, 0]] - p[[g, j, 0]], p[[f, j, 2]] - p[[g, j, 2]]]
        })
        .collect()
}

/// Every frame's features with the pose (joint rotations and the root's tilt) of the frame half the take away;
/// the root's height, steps and turn kept.
fn swap_poses(x: &Array2<f64>, r0: usize) -> Array2<f64> {
    let frames = x.nrows();
    let mut out = x.clone();
    for t in 0..frames {
        let other = (t + frames / 2) % frames;
        for c in (0..x.ncols()).filter(|&c| c < r0 || c >= r0 + 7 || (r0 + 3..r0 + 6).contains(&c)) {
            out[[t, c]] = x[[other, c]];
        }
    }
    out
}

/// The largest difference between two takes' lowest points: (height, horizontal step).
fn lowest_error(a: &[[f64; 3]], b: &[[f64; 3]]) -> (f64, f64) {
    a.iter().zip(b).skip(1).fold((0.0f64, 0.0f64), |(h, s), (p, q)| {
        (h.max((p[0] - q[0]).abs()), s.max((p[1] - q[1]).abs()).max((p[2] - q[2]).abs()))
    })
}

#[test]
fn with_the_lowest_point_modelled_any_pose_stands_on_the_same_floor_and_keeps_its_planted_foot() {
    for take in takes() {
        let repr = Representation::Euler;
        let scale = take.positions().unwrap().iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let mut moved = Vec::new();
        for point in [Reference::Lowest, Reference::Root] {
            let heading = Heading::fit(&take.layout, &[&take], point).unwrap();
            let (x, anchor) = heading.encode(&take.layout, take.values.view(), repr).unwrap();
            let names = heading.feature_names(&take.layout, repr).unwrap();
            let r0 = names.iter().position(|n| n.starts_with("root.")).unwrap();
            let expect = if point == Reference::Lowest { "root.lowest" } else { "root.heading_velocity" };
            assert!(names[r0].starts_with(expect), "{}", names[r0]);
            // Every frame gets another frame's pose: the body crouches, stretches or lifts a foot.
            let back = heading.decode(&take.layout, swap_poses(&x, r0).view(), repr, &anchor).unwrap();
            let (was, now) =
                (lowest(&take, &take.values, heading.joint), lowest(&take, &back, heading.joint));
            moved.push(lowest_error(&was, &now));
        }
        // The modelled lowest point keeps its height and steps whatever the pose; the root's own does not.
        let ((h, s), (root_h, root_s)) = (moved[0], moved[1]);
        assert!(h < 1e-9 * scale && s < 1e-9 * scale, "{}: the lowest point moved by {h} / {s}", take.name);
        assert!(
            root_h > 1e-3 * scale,
            "{}: the root's height kept the lowest point within {root_h}",
            take.name
        );
        assert!(
            root_s > 1e-4 * scale,
            "{}: the root's steps kept the lowest point's within {root_s}",
            take.name
        );
    }
}
