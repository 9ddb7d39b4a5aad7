//! BVH: every shared sample and Bandai file parses; parse -> write -> parse keeps skeleton and values;
//! forward kinematics keeps bone lengths on every frame.

mod common;

use std::path::Path;

use mosyn_data::{Bvh, Precision, Take, parse_bvh, read_bvh, write_bvh};

fn round_trip(path: &Path, bvh: &Bvh) {
    let exact = parse_bvh(&write_bvh(bvh, Precision::Shortest)).unwrap();
    assert_eq!(&exact, bvh, "{}: shortest round trip", path.display());
    let six = parse_bvh(&write_bvh(bvh, Precision::Decimals(6))).unwrap();
    assert_eq!(six.skeleton.len(), bvh.skeleton.len());
    for (a, b) in six.skeleton.joints.iter().zip(&bvh.skeleton.joints) {
        assert_eq!((&a.name, a.parent, &a.channels), (&b.name, b.parent, &b.channels));
        assert!(a.offset.iter().zip(b.offset).all(|(x, y)| (x - y).abs() <= 5e-7));
    }
    let d = (&six.motion.values - &bvh.motion.values).iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(d <= 5.000_001e-7, "{}: 6-decimal round trip differs by {d}", path.display());
}

/// |pos_j - pos_parent| equals the length of the joint's local translation, on every frame.
fn check_bone_lengths(path: &Path, bvh: &Bvh) {
    let take = Take::from_bvh("t", bvh.clone());
    let pos = take.positions().unwrap();
    let starts = bvh.skeleton.channel_starts();
    for (j, joint) in bvh.skeleton.joints.iter().enumerate() {
        let Some(p) = joint.parent else { continue };
        for f in 0..bvh.motion.frames() {
            let mut local = joint.offset;
            if joint.has_position() {
                local = [0.0; 3];
                for (k, ch) in joint.channels.iter().enumerate() {
                    if !ch.is_rotation() {
                        local[ch.axis().index()] = bvh.motion.values[[f, starts[j] + k]];
                    }
                }
            }
            let want = local.iter().map(|v| v * v).sum::<f64>().sqrt();
            let got = (0..3).map(|c| (pos[[f, j, c]] - pos[[f, p, c]]).powi(2)).sum::<f64>().sqrt();
            assert!(
                (got - want).abs() <= 1e-9 * (1.0 + want),
                "{} joint {} frame {f}: {got} vs {want}",
                path.display(),
                joint.name
            );
        }
    }
}

#[test]
fn fixtures_parse_round_trip_and_keep_bone_lengths() {
    for path in common::files(&common::fixtures().join("bvh"), ".bvh") {
        let bvh = read_bvh(&path).unwrap();
        round_trip(&path, &bvh);
        check_bone_lengths(&path, &bvh);
    }
}

#[test]
fn every_cmu_bvh_sample() {
    let Some(dir) = common::shared("bvh-samples") else { return };
    let files = common::files(&dir, ".bvh");
    assert_eq!(files.len(), 3);
    let frames: Vec<usize> = files.iter().map(|p| read_bvh(p).unwrap().motion.frames()).collect();
    assert_eq!(frames, [343, 994, 1102]);
    for path in &files {
        let bvh = read_bvh(path).unwrap();
        assert_eq!((bvh.skeleton.len(), bvh.skeleton.channel_count()), (31, 96));
        assert_eq!(bvh.skeleton.joints[0].rotation_order().unwrap().to_string(), "ZYX");
        assert!((bvh.motion.fps() - 120.0).abs() < 0.01);
        round_trip(path, &bvh);
        check_bone_lengths(path, &bvh);
    }
}

#[test]
fn every_bandai_file() {
    let Some(dir) = common::shared("bandai-namco-1/data") else { return };
    let files = common::files(&dir, ".bvh");
    assert_eq!(files.len(), 174);
    let mut frames = 0;
    for (i, path) in files.iter().enumerate() {
        let bvh = read_bvh(path).unwrap();
        assert_eq!(bvh.skeleton.len(), 22, "{}", path.display());
        assert!(bvh.skeleton.joints.iter().all(|j| j.channels.len() == 6));
        assert_eq!(bvh.skeleton.joints[0].rotation_order().unwrap().to_string(), "ZXY");
        assert!((bvh.motion.fps() - 30.0).abs() < 0.01);
        frames += bvh.motion.frames();
        // Round trip and bone lengths on every 8th file (22 files): enough variety, quick in CI.
        if i % 8 == 0 {
            round_trip(path, &bvh);
            check_bone_lengths(path, &bvh);
        }
    }
    assert_eq!(frames, 31_914);
}
