//! Expmap rows: the whole shared CMU subset and the embedded copy parse; the embedded copy is the source
//! downsampled by 2 at 6 significant digits; FK keeps bone lengths; expmap -> BVH keeps world positions.

mod common;

use mosyn_data::{ExpmapSkeleton, Layout, Take, load_collection, read_expmap_text};

#[test]
fn the_shared_cmu_subset_parses_and_the_fixture_is_it_downsampled() {
    let Some(src) = common::shared("cmu-mocap-subset") else { return };
    let fixture = common::fixtures().join("cmu");
    let mut files = common::files(&src.join("train"), ".txt");
    files.extend(common::files(&src.join("test"), ".txt"));
    assert_eq!(files.len(), 96);
    let mut frames = 0;
    for path in &files {
        let full = read_expmap_text(path).unwrap();
        assert_eq!(full.ncols(), 117, "{}", path.display());
        frames += full.nrows();
        let rel = path.strip_prefix(&src).unwrap();
        let small = read_expmap_text(&fixture.join(format!("{}.gz", rel.display()))).unwrap();
        assert_eq!(small.nrows(), full.nrows().div_ceil(2), "{}", rel.display());
        for (f, row) in small.rows().into_iter().enumerate() {
            for (c, &v) in row.iter().enumerate() {
                let want = full[[2 * f, c]];
                assert!(
                    (v - want).abs() <= 5e-6 * want.abs() + 1e-300,
                    "{} frame {f} col {c}: {v} vs {want}",
                    rel.display()
                );
            }
        }
    }
    assert_eq!(frames, 67_870);
}

#[test]
fn embedded_collection_has_the_benchmark_layout() {
    let c = load_collection(&common::fixtures().join("cmu")).unwrap();
    assert_eq!(c.train.len() + c.test.len(), 96);
    assert!(c.train.iter().chain(&c.test).all(|t| t.fps == 60.0));
    let actions = c.actions();
    // Absent in the published files: washwindow has no training take; basketball_signal and directing_traffic no test take.
    assert_eq!(actions["washwindow"], (0, 1));
    assert_eq!(actions["basketball_signal"], (5, 0));
    assert_eq!(actions["directing_traffic"], (2, 0));
    assert_eq!(actions["walking_extra"].1, 18);
    assert_eq!(c.frames(), 33_959);
}

#[test]
fn fk_keeps_bone_lengths_and_bvh_conversion_keeps_positions() {
    let skel = ExpmapSkeleton::cmu();
    let offsets = skel.offsets.as_ref().unwrap();
    for name in
        ["test/walking/walking_1.txt.gz", "test/jumping/jumping_1.txt.gz", "train/soccer/soccer_1.txt.gz"]
    {
        let take = Take::read(&common::fixtures().join("cmu").join(name), None).unwrap();
        assert!(matches!(take.layout, Layout::Expmap(_)));
        let pos = take.positions().unwrap();
        for f in 0..take.frames() {
            for j in 1..skel.len() {
                let p = skel.parents[j].unwrap();
                let got = (0..3).map(|c| (pos[[f, j, c]] - pos[[f, p, c]]).powi(2)).sum::<f64>().sqrt();
                let want = offsets[j].iter().map(|v| v * v).sum::<f64>().sqrt();
                assert!((got - want).abs() < 1e-9 * (1.0 + want), "{name} frame {f} joint {j}");
            }
        }
        let bvh_take = Take::from_bvh("b", take.to_bvh().unwrap());
        assert_eq!(bvh_take.frames(), take.frames());
        let bpos = bvh_take.positions().unwrap();
        let Layout::Bvh(bskel) = &bvh_take.layout else { unreachable!() };
        let mut worst = 0.0f64;
        for (bj, joint) in bskel.joints.iter().enumerate() {
            let j = skel.joint_names.iter().position(|n| *n == joint.name).unwrap();
            for f in 0..take.frames() {
                for c in 0..3 {
                    worst = worst.max((bpos[[f, bj, c]] - pos[[f, j, c]]).abs());
                }
            }
        }
        assert!(worst < 1e-8, "{name}: BVH positions differ by {worst}");
    }
}

/// The root's position is put in the offsets' units (the CMU offsets are the published bone vectors times 70):
/// in the walking test take the body covers ground at a walker's pace and, at each frame, the stiller foot
/// (the one on the ground) barely moves in the world. With the rows' root positions as they are, the body
/// would walk on the spot and the planted foot slide backwards at walking speed.
#[test]
fn a_walk_covers_ground_and_its_planted_foot_stays_put() {
    let path = common::fixtures().join("cmu/test/walking/walking_1.txt.gz");
    let take = Take::read(&path, None).unwrap();
    let p = take.positions().unwrap(); // (T, J, 3), +Y up
    let names = take.layout.joint_names();
    let joint = |n: &str| names.iter().position(|m| m == n).unwrap();
    let (head, lfoot, rfoot) = (joint("head"), joint("lfoot"), joint("rfoot"));
    let t = p.dim().0;
    let mut height: Vec<f64> =
        (1..t).map(|f| p[[f, head, 1]] - p[[f, lfoot, 1]].min(p[[f, rfoot, 1]])).collect();
    height.sort_by(f64::total_cmp);
    let body = height[height.len() / 2];
    let horizontal = |a: usize, b: usize, j: usize| {
        ((p[[b, j, 0]] - p[[a, j, 0]]).powi(2) + (p[[b, j, 2]] - p[[a, j, 2]]).powi(2)).sqrt()
    };
    // Frame 0 is a rest pose.
    let seconds = (t - 2) as f64 / take.fps;
    let pace = horizontal(1, t - 1, joint("root")) / seconds / body;
    assert!((0.5..1.2).contains(&pace), "the walker covers {pace:.3} body heights per second");
    let mut planted: Vec<f64> = (1..t - 1)
        .map(|f| horizontal(f, f + 1, lfoot).min(horizontal(f, f + 1, rfoot)) * take.fps / body)
        .collect();
    planted.sort_by(f64::total_cmp);
    let median = planted[planted.len() / 2];
    assert!(median < 0.2 * pace, "the planted foot moves at {median:.3} body heights per second");
}
