//! Datasets on the embedded CMU set and on BVH folders: whole-take splits, constant dimensions dropped and put
//! back, statistics from training takes only, windows, and the way back to stored values.

mod common;

use mosyn_data::{
    Dataset, DatasetConfig, Layout, Representation, RootFrame, Split, load_collection, split_by_take,
};

fn cmu_dataset_with(repr: Representation, root: RootFrame) -> Dataset {
    let c = load_collection(&common::fixtures().join("cmu")).unwrap();
    Dataset::build(
        c,
        DatasetConfig { representation: repr, root, window: 50, stride: 25, ..DatasetConfig::default() },
    )
    .unwrap()
}

fn cmu_dataset(repr: Representation) -> Dataset {
    cmu_dataset_with(repr, RootFrame::Heading)
}

#[test]
fn splits_are_by_whole_take_and_deterministic() {
    let a = cmu_dataset(Representation::Euler);
    let b = cmu_dataset(Representation::Euler);
    let names = |d: &Dataset, s: Split| d.split(s).iter().map(|t| t.name.clone()).collect::<Vec<_>>();
    for s in [Split::Train, Split::Valid, Split::Test] {
        assert_eq!(names(&a, s), names(&b, s));
    }
    let train = names(&a, Split::Train);
    let valid = names(&a, Split::Valid);
    assert!(!valid.is_empty() && valid.iter().all(|v| !train.contains(v)));
    assert_eq!(train.len() + valid.len(), 72);
    assert_eq!(a.test.len(), 18 + 6);
    // Stratified by action: every action with two or more training takes is in both parts.
    let actions = |d: &Dataset, s: Split| {
        d.split(s).iter().map(|t| t.labels["action"].clone()).collect::<std::collections::BTreeSet<_>>()
    };
    let (tr, va) = (actions(&a, Split::Train), actions(&a, Split::Valid));
    assert_eq!(
        va,
        [
            "basketball",
            "basketball_signal",
            "directing_traffic",
            "jumping",
            "running",
            "soccer",
            "walking",
            "walking_extra"
        ]
        .map(String::from)
        .into_iter()
        .collect()
    );
    assert!(va.is_subset(&tr));
    // Independent of input order.
    let c = load_collection(&common::fixtures().join("cmu")).unwrap();
    let mut reversed = c.train.clone();
    reversed.reverse();
    let (_, held1) = split_by_take(c.train, 0.1, 9);
    let (_, held2) = split_by_take(reversed, 0.1, 9);
    let mut n1: Vec<_> = held1.iter().map(|t| &t.name).collect();
    let mut n2: Vec<_> = held2.iter().map(|t| &t.name).collect();
    n1.sort();
    n2.sort();
    assert_eq!(n1, n2);
}

#[test]
fn constant_dimensions_are_dropped_and_statistics_come_from_training_windows() {
    // The stored root: model columns are the stored ones.
    let d = cmu_dataset_with(Representation::Expmap, RootFrame::World);
    let space = &d.space;
    assert_eq!(space.names.len(), 117);
    // The joints the skeleton file lists as constant in all training frames are dropped.
    for j in [1usize, 6, 7, 12, 19, 20, 26, 28, 29, 35, 37] {
        for k in 0..3 {
            assert!(!space.kept.contains(&(3 + 3 * j + k)), "joint {j} should be constant");
        }
    }
    // The statistics are those of the training windows, each converted on its own (what the model is given).
    let windows: Vec<_> =
        d.windows(Split::Train).into_iter().map(|w| d.window(Split::Train, w).unwrap()).collect();
    let frames: usize = windows.iter().map(|x| x.nrows()).sum();
    for k in 0..space.dims() {
        let mean: f64 = windows.iter().flat_map(|x| x.column(k).to_vec()).sum::<f64>() / frames as f64;
        let var: f64 =
            windows.iter().flat_map(|x| x.column(k).to_vec()).map(|v| (v - mean).powi(2)).sum::<f64>()
                / frames as f64;
        assert!(mean.abs() < 1e-9, "dim {k}: mean {mean}");
        assert!((var - 1.0).abs() < 1e-9, "dim {k}: var {var}");
    }
    // The 1-DOF joints' conversion noise (~1e-7 rad, ranges 2-4e-6) in the axes they do not turn about is
    // dropped as constant, not normalised into a white-noise dimension.
    for name in ["ltibia.expmap_z", "rtibia.expmap_z", "ltoes.expmap_z", "rtoes.expmap_z", "lradius.expmap_x"]
    {
        let c = space.names.iter().position(|n| n == name).expect(name);
        assert!(!space.kept.contains(&c), "{name} is recording noise and should be dropped");
    }
    assert_eq!(space.dims(), 70);
    // The heading frame: 7 root features for the stored 6, of which the tilt's part along the vertical (y) is 0.
    let h = cmu_dataset_with(Representation::Expmap, RootFrame::Heading);
    assert_eq!(h.space.names.len(), 118);
    assert_eq!(h.heading.map(|h| h.up), Some(mosyn_data::Vertical::Y_UP));
    let tilt_y = h.space.names.iter().position(|n| n == "root.tilt_y").unwrap();
    assert!(!h.space.kept.contains(&tilt_y), "the tilt has no part along the vertical");
    assert_eq!(h.space.dims(), 70);
    // Validation and test takes are not part of the fit: their statistics differ.
    let test_frames: usize = d.test.iter().map(|t| t.x.nrows()).sum();
    let test_mean: f64 = d.test.iter().flat_map(|t| t.x.column(0).to_vec()).sum::<f64>() / test_frames as f64;
    assert!(test_mean.abs() > 1e-6);
}

#[test]
fn windows_and_the_way_back() {
    let c = load_collection(&common::fixtures().join("cmu")).unwrap();
    let original = c.test.iter().find(|t| t.name == "walking/walking_1").unwrap().clone();
    let d = cmu_dataset(Representation::Euler);
    let w = d.windows(Split::Train);
    let expect: usize =
        d.train.iter().map(|t| if t.x.nrows() >= 50 { (t.x.nrows() - 50) / 25 + 1 } else { 0 }).sum();
    assert_eq!(w.len(), expect);
    assert_eq!(d.window(Split::Train, w[3]).unwrap().dim(), (50, d.space.dims()));
    // Model space -> stored expmap: the same world positions (constant joints put back), from the first frame
    // the dataset keeps.
    let skip = d.config.skip_frames;
    let original =
        mosyn_data::Take { values: original.values.slice(ndarray::s![skip.., ..]).to_owned(), ..original };
    let i = d.test.iter().position(|t| t.name == "walking/walking_1").unwrap();
    let pa = original.positions().unwrap();
    let moved = |decode: &dyn Fn(ndarray::ArrayView2<'_, f64>) -> mosyn_data::Result<mosyn_data::Take>| {
        let back = decode(d.test[i].x.view()).unwrap();
        assert!(matches!(back.layout, Layout::Expmap(_)));
        (&pa - &back.positions().unwrap()).iter().fold(0.0f64, |m, v| m.max(v.abs()))
    };
    // The heading frame's root integrates its steps and turns from the take's anchor.
    let anchor = d.anchor(&original).unwrap().expect("the heading frame");
    let exact = moved(&|x| d.to_take_from("w", 60.0, x, &anchor));
    assert!(exact < 1e-6, "positions moved by {exact}");
    // The rows' 6 significant digits leave each hinge's axis ~1e-6 rad off the fitted one; keeping the
    // rotations to the axis moves positions by no more than that.
    let projected = moved(&|x| {
        let mut t = d.to_take_from("w", 60.0, x, &anchor)?;
        d.hinges.project(&mut t.values);
        Ok(t)
    });
    assert!(projected < 2e-3, "positions moved by {projected} with the hinges kept to their axes");
}

#[test]
fn hinge_joints_are_found_and_decoded_poses_keep_to_their_axes() {
    let d = cmu_dataset(Representation::Euler);
    let stored = d.layout.column_names();
    let names: Vec<String> = d.hinges.joints.iter().map(|(c, _)| stored[*c].clone()).collect();
    let want = [
        "ltibia", "ltoes", "rtibia", "rtoes", "lwrist", "lradius", "lfingers", "rwrist", "rradius",
        "rfingers",
    ];
    let mut got: Vec<&str> = names.iter().map(|n| n.split('.').next().unwrap()).collect();
    let mut want = want.to_vec();
    got.sort();
    want.sort();
    assert_eq!(got, want, "hinge joints of the CMU skeleton");
    // A real test take in model space, moved off the data by a perturbation of every Euler angle (what a
    // model's errors do): decoded, every hinge joint's expmap is parallel to its axis.
    let i = d.test.iter().position(|t| t.name == "walking/walking_1").unwrap();
    let x = &d.test[i].x
        + &ndarray::Array2::from_shape_fn(d.test[i].x.dim(), |(f, k)| 0.3 * ((f * 7 + k * 13) as f64).sin());
    let off_axis = |values: &ndarray::Array2<f64>| -> f64 {
        let mut worst = 0.0f64;
        for &(c, a) in &d.hinges.joints {
            for r in values.rows() {
                let v = [r[c], r[c + 1], r[c + 2]];
                let along = v[0] * a[0] + v[1] * a[1] + v[2] * a[2];
                let off = (0..3).map(|j| (v[j] - along * a[j]).powi(2)).sum::<f64>().sqrt();
                worst = worst.max(off);
            }
        }
        worst
    };
    let back = d.to_skeleton_take("w", 60.0, x.view()).unwrap();
    assert!(off_axis(&back.values) < 1e-12, "off-axis {}", off_axis(&back.values));
    // The model's output as it is (`to_take`, what the benchmark scores) turns them off their axes.
    let raw = d.to_take("w", 60.0, x.view()).unwrap();
    assert!(off_axis(&raw.values) > 0.05, "off-axis {}", off_axis(&raw.values));
}

#[test]
fn bvh_folders_with_labels() {
    let c = load_collection(&common::fixtures().join("bvh")).unwrap_err();
    // Two different skeletons in one folder are refused with both names.
    assert!(c.to_string().contains("bandai_walk") || c.to_string().contains("cmu_02"), "{c}");
    let Some(dir) = common::shared("bandai-namco-1") else { return };
    let c = load_collection(&dir).unwrap();
    assert_eq!(c.train.len(), 174);
    let bow = c.train.iter().find(|t| t.name == "dataset-1_bow_active_001").unwrap();
    assert_eq!(bow.labels["content"], "bow");
    assert_eq!(bow.labels["style"], "active");
    let d = Dataset::build(
        c,
        DatasetConfig { downsample: 2, window: 32, stride: 16, ..DatasetConfig::default() },
    )
    .unwrap();
    assert!((d.train[0].fps - 15.0).abs() < 1e-4, "{}", d.train[0].fps);
    assert_eq!(d.train.len() + d.valid.len() + d.test.len(), 174);
    // Non-root position channels equal the constant OFFSET: dropped as constant.
    assert!(d.space.dims() < 132);
    assert!(!d.windows(Split::Test).is_empty());
}

#[test]
fn config_is_validated_before_use() {
    let c = load_collection(&common::fixtures().join("cmu")).unwrap();
    for bad in [
        DatasetConfig { downsample: 0, ..DatasetConfig::default() },
        DatasetConfig { window: 0, ..DatasetConfig::default() },
        DatasetConfig { valid_fraction: 1.5, ..DatasetConfig::default() },
        DatasetConfig { constant_tolerance: f64::NAN, ..DatasetConfig::default() },
    ] {
        assert!(Dataset::build(c.clone(), bad).is_err());
    }
}

/// `skip_frames` drops the first frames of every take before anything else: the CMU files' rest-pose frame 0
/// (frame 0 to 1 is a jump of over a radian; frames 1 to 2 are not) is gone from every split. The dataset
/// finds that shared pose itself (`rest_frames`), and none once it is skipped.
#[test]
fn skip_frames_drops_the_rest_pose() {
    let c = load_collection(&common::fixtures().join("cmu")).unwrap();
    let walking = c.test.iter().find(|t| t.name == "walking/walking_1").unwrap().clone();
    let v = &walking.values;
    let jump = |a: usize, b: usize| (3..v.ncols()).map(|j| (v[[b, j]] - v[[a, j]]).abs()).fold(0.0, f64::max);
    assert!(jump(0, 1) > 1.0 && jump(1, 2) < 0.2, "{} {}", jump(0, 1), jump(1, 2));
    let cfg = |skip| DatasetConfig {
        skip_frames: skip,
        downsample: 1,
        window: 16,
        stride: 16,
        ..DatasetConfig::default()
    };
    let (a, b) = (
        Dataset::build(load_collection(&common::fixtures().join("cmu")).unwrap(), cfg(0)).unwrap(),
        Dataset::build(c, cfg(1)).unwrap(),
    );
    for (x, y) in a.test.iter().zip(&b.test) {
        assert_eq!(x.x.nrows(), y.x.nrows() + 1, "{}", x.name);
    }
    assert_eq!((a.rest_frames, b.rest_frames), (1, 0));
    // A take given on its own (a context to continue) starts on the rest pose when its first pose is it.
    let moved =
        mosyn_data::Take { values: walking.values.slice(ndarray::s![1.., ..]).to_owned(), ..walking.clone() };
    assert_eq!((a.rest_frames_of(&walking).unwrap(), a.rest_frames_of(&moved).unwrap()), (1, 0));
    assert_eq!(b.rest_frames_of(&walking).unwrap(), 0);
}

/// The CMU subset's files share their first pose; after it, or with one take, there is none.
#[test]
fn the_cmu_files_start_with_one_rest_pose() {
    use mosyn_data::Take;
    use mosyn_data::rest_pose::shared_rest_frames;
    use ndarray::s;
    let c = load_collection(&common::fixtures().join("cmu")).unwrap();
    let (a, b) = (&c.test[0], &c.test[1]);
    assert_eq!(shared_rest_frames(&[a, b]).unwrap(), 1);
    assert_eq!(shared_rest_frames(&[a]).unwrap(), 0, "one take shows nothing shared");
    let after = |t: &Take| Take { values: t.values.slice(s![1.., ..]).to_owned(), ..t.clone() };
    let (a1, b1) = (after(a), after(b));
    assert_eq!(shared_rest_frames(&[&a1, &b1]).unwrap(), 0, "frame 1 is motion");
    assert_eq!(shared_rest_frames(&[a, &b1]).unwrap(), 0);
}

/// Windows are converted on their own, as `prepare` converts a context the benchmark gives: a training window
/// is `prepare` of the same frames, its Euler angles start in their principal range, and the whole-take
/// conversion (what configurations written before the choice keep) has windows that start whole turns away.
#[test]
fn windows_are_converted_on_their_own() {
    use mosyn_data::Take;
    use ndarray::s;
    let d = cmu_dataset(Representation::Euler);
    let c = load_collection(&common::fixtures().join("cmu")).unwrap();
    let whole = Dataset::build(
        c,
        DatasetConfig { encode_windows: false, window: 50, stride: 25, ..DatasetConfig::default() },
    )
    .unwrap();
    assert!(d.config.encode_windows, "the default converts windows on their own");
    // A configuration written before the choice (and before the heading root) reads as it was trained.
    let mut old = serde_json::to_value(DatasetConfig::default()).unwrap();
    let m = old.as_object_mut().unwrap();
    m.remove("encode_windows");
    m.remove("root");
    let old: DatasetConfig = serde_json::from_value(old).unwrap();
    assert!(!old.encode_windows);
    assert_eq!(old.root, RootFrame::World);
    let euler: Vec<usize> = d
        .space
        .kept_names()
        .iter()
        .enumerate()
        .filter(|(_, n)| n.contains(".euler_"))
        .map(|(i, _)| i)
        .collect();
    assert!(!euler.is_empty());
    let first_angle = |ds: &Dataset, w| -> f64 {
        let f = ds.space.from_model(ds.window(Split::Train, w).unwrap().view()).unwrap();
        let kept = &ds.space.kept;
        euler.iter().map(|&i| f[[0, kept[i]]].abs()).fold(0.0, f64::max)
    };
    let windows = d.windows(Split::Train);
    assert_eq!(windows, whole.windows(Split::Train));
    let (mut own_max, mut whole_max) = (0.0f64, 0.0f64);
    for (i, &w) in windows.iter().enumerate() {
        own_max = own_max.max(first_angle(&d, w));
        whole_max = whole_max.max(first_angle(&whole, w));
        if i % 20 == 0 {
            let t = &d.train[w.take];
            let take = Take {
                name: t.name.clone(),
                labels: t.labels.clone(),
                fps: t.fps,
                layout: d.layout.clone(),
                values: t.values.slice(s![w.start..w.start + 50, ..]).to_owned(),
            };
            assert_eq!(
                d.prepare(&take).unwrap(),
                d.window(Split::Train, w).unwrap(),
                "{} from {}",
                t.name,
                w.start
            );
        }
    }
    assert!(own_max <= std::f64::consts::PI + 1e-9, "a window starts at {own_max} rad");
    assert!(
        whole_max > 2.0 * std::f64::consts::PI,
        "the whole takes reach {whole_max} rad at a window start"
    );
    // The statistics follow: the right upper arm's spread is a fraction of the whole takes'.
    let std_of = |ds: &Dataset, name: &str| {
        ds.space.std[ds.space.kept.iter().position(|&k| ds.space.names[k] == name).unwrap()]
    };
    let (a, b) = (std_of(&d, "rhumerus.euler_1"), std_of(&whole, "rhumerus.euler_1"));
    assert!(a < 0.5 * b, "rhumerus.euler_1 std {a} against the whole takes' {b}");
}

/// `hinge_angles`: every hinge joint is one column, its angle about its axis; a take encodes and decodes to its
/// rotations kept to the hinges' axes (the stored rows differ from them by their 6 digits' rounding), any model
/// values decode onto the axes, and the mirrored training takes' hinges turn about the same axes.
#[test]
fn hinge_angles_give_each_hinge_joint_one_column() {
    let c = load_collection(&common::fixtures().join("cmu")).unwrap();
    let config =
        DatasetConfig { downsample: 2, window: 32, stride: 8, mirror: true, ..DatasetConfig::default() };
    let plain = Dataset::build(c.clone(), config.clone()).unwrap();
    let d = Dataset::build(c.clone(), DatasetConfig { hinge_angles: true, ..config }).unwrap();
    assert_eq!(d.hinges, plain.hinges);
    let hinge_names: Vec<&String> = d.space.names.iter().filter(|n| n.ends_with(".hinge")).collect();
    assert_eq!(hinge_names.len(), 10, "{hinge_names:?}");
    assert!(
        hinge_names.iter().any(|n| *n == "lradius.hinge")
            && !d.space.names.iter().any(|n| n.starts_with("lradius.euler"))
    );
    assert_eq!(d.space.names.len(), plain.space.names.len() - 2 * 10);
    // Every other column is kept as without the angles; a hinge's Euler angles about axes it hardly turns about
    // were constant and dropped already (the CMU hinges' axes are near a coordinate axis).
    let stored = d.layout.column_names();
    let prefixes: Vec<String> =
        d.hinges.joints.iter().map(|(c, _)| format!("{}.", stored[*c].split('.').next().unwrap())).collect();
    let kept = |ds: &Dataset| {
        ds.space.kept_names().into_iter().filter(|n| prefixes.iter().any(|p| n.starts_with(p))).count()
    };
    assert_eq!(d.space.dims() - kept(&d), plain.space.dims() - kept(&plain));
    assert_eq!((kept(&d), kept(&plain)), (10, 22));
    // A real test take there and back: its rotations, each hinge kept to its axis.
    let original = c.test.iter().find(|t| t.name == "walking/walking_1").unwrap();
    let stored = original.downsample(2).unwrap();
    let anchor = d.anchor(original).unwrap().expect("the heading frame");
    let back = d.to_take_from("w", 30.0, d.prepare(original).unwrap().view(), &anchor).unwrap();
    let mut kept = stored.values.clone();
    d.hinges.project(&mut kept);
    let rotations = |v: &ndarray::Array2<f64>| v.slice(ndarray::s![.., 3..]).to_owned();
    let err = (&rotations(&back.values) - &rotations(&kept)).iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(err < 1e-9, "rotations moved by {err}");
    let moved = (&back.positions().unwrap() - &stored.positions().unwrap())
        .iter()
        .fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(moved < 5e-3, "positions moved by {moved} mm: the projection of the rows' rounding");
    // Model values anywhere decode onto the axes.
    let i = d.test.iter().position(|t| t.name == "walking/walking_1").unwrap();
    let x = &d.test[i].x
        + &ndarray::Array2::from_shape_fn(d.test[i].x.dim(), |(f, k)| 0.3 * ((f * 7 + k * 13) as f64).sin());
    let off_axis = |values: &ndarray::Array2<f64>, min_angle: f64| -> f64 {
        let mut worst = 0.0f64;
        for &(c, a) in &d.hinges.joints {
            for r in values.rows() {
                let v = [r[c], r[c + 1], r[c + 2]];
                let along = v[0] * a[0] + v[1] * a[1] + v[2] * a[2];
                if along.abs() < min_angle {
                    continue;
                }
                let off = (0..3).map(|j| (v[j] - along * a[j]).powi(2)).sum::<f64>().sqrt();
                worst = worst.max(off / along.abs());
            }
        }
        worst
    };
    let raw = d.to_take("w", 30.0, x.view()).unwrap();
    assert!(off_axis(&raw.values, 0.0) < 1e-12, "off-axis {}", off_axis(&raw.values, 0.0));
    // The mirror images of the training takes bend their hinges about the same axes (the CMU skeleton's halves
    // mirror each other), so their angles lose nothing either.
    let n = d.train.len() / 2;
    let worst = d.train[n..].iter().map(|t| off_axis(&t.values, 0.05)).fold(0.0f64, f64::max);
    assert!(worst < 1e-4, "the mirrored takes' hinges leave their axes by {worst}");
    // Configurations written before the choice read without it, and it is written only when on.
    let text = serde_json::to_string(&plain.config).unwrap();
    assert!(!text.contains("hinge_angles"));
    assert!(serde_json::to_string(&d.config).unwrap().contains("\"hinge_angles\":true"));
}

/// `mirror` adds every training take's mirror image (and so twice the training windows) and nothing else: the
/// held-out takes, the root's frame, the hinge axes and the normalisation (so the model space) are those of the
/// recorded takes; the mirrored take's windows decode to its mirrored rows. A layout it cannot mirror is refused
/// in one line.
#[test]
fn mirrored_training_takes() {
    let c = load_collection(&common::fixtures().join("cmu")).unwrap();
    let config = DatasetConfig { downsample: 2, window: 32, stride: 8, ..DatasetConfig::default() };
    let plain = Dataset::build(c.clone(), config.clone()).unwrap();
    let mirrored = Dataset::build(c, DatasetConfig { mirror: true, ..config }).unwrap();
    let n = plain.train.len();
    assert_eq!(mirrored.train.len(), 2 * n);
    assert_eq!(mirrored.windows(Split::Train).len(), 2 * plain.windows(Split::Train).len());
    for (a, b) in mirrored.train[n..].iter().zip(&plain.train) {
        assert_eq!(a.name, format!("{}~mirrored", b.name));
        assert_eq!(a.labels, b.labels);
    }
    for s in [Split::Valid, Split::Test] {
        assert_eq!(mirrored.split(s).len(), plain.split(s).len());
        assert!(mirrored.split(s).iter().all(|t| !t.name.ends_with("~mirrored")));
    }
    assert_eq!(mirrored.heading, plain.heading);
    assert_eq!(mirrored.hinges, plain.hinges);
    assert_eq!(mirrored.space, plain.space);
    assert!(
        mirrored.train[..n].iter().all(|t| !t.mirrored) && mirrored.train[n..].iter().all(|t| t.mirrored)
    );
    assert_eq!(mirrored.recorded_windows(Split::Train), plain.windows(Split::Train));
    // A mirrored window goes back to its rows through the model space.
    let m = mosyn_data::Mirror::of(&mirrored.layout).unwrap();
    let rows = m.rows(plain.train[0].values.slice(ndarray::s![..32, ..])).unwrap();
    let x = mirrored.span(Split::Train, n, 0, 32).unwrap();
    let back = mirrored.to_take("w", 30.0, x.view()).unwrap();
    let pos = |v: &ndarray::Array2<f64>| mirrored.layout.positions(v.view()).unwrap();
    let (a, b) = (pos(&back.values), pos(&rows));
    // The decoded window starts at heading 0 on the level floor: compare what no rigid motion changes, the
    // distance of every joint from every other in every frame (the recorded rows' differ: the skeleton is not
    // exactly symmetric).
    let apart = |a: &ndarray::Array3<f64>, b: &ndarray::Array3<f64>| {
        let (frames, joints, _) = a.dim();
        let mut err = 0.0f64;
        for f in 0..frames {
            for i in 0..joints {
                for j in 0..i {
                    let d = |p: &ndarray::Array3<f64>| {
                        (0..3).map(|c| (p[[f, i, c]] - p[[f, j, c]]).powi(2)).sum::<f64>().sqrt()
                    };
                    err = err.max((d(a) - d(b)).abs());
                }
            }
        }
        err
    };
    let err = apart(&a, &b);
    let recorded = apart(&pos(&plain.train[0].values.slice(ndarray::s![..32, ..]).to_owned()), &b);
    assert!(recorded > 1.0, "{recorded}");
    assert!(err < 1e-6, "{err}");
    let Some(dir) = common::shared("bandai-namco-1") else { return };
    let bvh =
        DatasetConfig { mirror: true, downsample: 2, window: 32, stride: 16, ..DatasetConfig::default() };
    let e = Dataset::build(load_collection(&dir).unwrap(), bvh).unwrap_err().to_string();
    assert!(e.contains("cannot mirror the BVH skeleton") && !e.contains('\n'), "{e}");
}

/// `cut_root_jumps` cuts a training take where its root turns faster than the limit from one
/// frame to the next: on the CMU set no training piece turns faster, the takes that flip their root
/// (`directing_traffic_1`, `walking_22`) come in named pieces, only frames between two jumps are lost, and the
/// training windows' root turning loses most of its spread, which the flips made. Validation and test takes,
/// the model space and the rest of what is fitted are as without the cut. Configurations written before it read
/// as off.
#[test]
fn training_takes_are_cut_where_the_root_jumps() {
    use mosyn_data::rotation::{expmap_to_matrix, mat_mul, transpose};
    let c = load_collection(&common::fixtures().join("cmu")).unwrap();
    let config = DatasetConfig { downsample: 2, window: 32, stride: 8, ..DatasetConfig::default() };
    assert_eq!(config.cut_root_jumps, None, "off by default");
    let whole = Dataset::build(c.clone(), config.clone()).unwrap();
    let rate = Some(mosyn_data::ROOT_JUMP_DEGREES_PER_SECOND);
    let cut = Dataset::build(c, DatasetConfig { cut_root_jumps: rate, ..config }).unwrap();
    assert_eq!((&cut.space, &cut.heading, &cut.hinges), (&whole.space, &whole.heading, &whole.hinges));
    assert_eq!((&cut.valid, &cut.test), (&whole.valid, &whole.test));
    let turns = |v: &ndarray::Array2<f64>| -> Vec<f64> {
        let r: Vec<_> = v.rows().into_iter().map(|row| expmap_to_matrix([row[3], row[4], row[5]])).collect();
        r.windows(2)
            .map(|w| {
                let m = mat_mul(&transpose(&w[0]), &w[1]);
                ((m[0][0] + m[1][1] + m[2][2] - 1.0) / 2.0).clamp(-1.0, 1.0).acos().to_degrees()
            })
            .collect()
    };
    let limit = mosyn_data::ROOT_JUMP_DEGREES_PER_SECOND / 30.0;
    for t in &cut.train {
        let worst = turns(&t.values).into_iter().fold(0.0, f64::max);
        assert!(worst <= limit, "{}: {worst} degrees in a frame", t.name);
    }
    // Every frame is kept but the ones between two jumps.
    let frames = |d: &Dataset| d.train.iter().map(|t| t.values.nrows()).sum::<usize>();
    let (kept, all) = (frames(&cut), frames(&whole));
    assert!(kept <= all && all - kept <= 30, "{kept} of {all} frames");
    for flipped in ["directing_traffic/directing_traffic_1", "walking_extra/walking_22"] {
        let before = whole.train.iter().find(|t| t.name == flipped).unwrap();
        assert!(turns(&before.values).iter().any(|&a| a > 80.0), "{flipped} flips its root");
        assert!(cut.train.iter().any(|t| t.name.starts_with(&format!("{flipped}@"))), "{flipped} is cut");
    }
    // The heading's turn per frame in the training windows (radians): its spread was the flips'.
    let turning = |d: &Dataset| {
        let c = d.space.names.iter().position(|n| n == "root.turn").unwrap();
        let (mut sum, mut n, mut largest) = (0.0, 0.0, 0.0f64);
        for w in d.windows(Split::Train) {
            let x = d.space.from_model(d.window(Split::Train, w).unwrap().view()).unwrap();
            for v in x.column(c).iter().skip(1) {
                (sum, n, largest) = (sum + v * v, n + 1.0, largest.max(v.abs()));
            }
        }
        ((sum / n).sqrt(), largest.to_degrees())
    };
    let ((rms_cut, most_cut), (rms_whole, most_whole)) = (turning(&cut), turning(&whole));
    assert!(rms_cut < 0.5 * rms_whole, "root.turn RMS {rms_cut} against {rms_whole}");
    assert!(most_cut <= limit + 1e-9 && most_whole > 80.0, "{most_cut} / {most_whole} degrees a frame");
    // Configurations written before the choice read as takes as recorded; it is written only when set.
    let set = serde_json::to_string(&cut.config).unwrap();
    assert!(set.contains("\"cut_root_jumps\":1000.0"), "{set}");
    let old: DatasetConfig = serde_json::from_str(&set.replace(",\"cut_root_jumps\":1000.0", "")).unwrap();
    assert_eq!(old.cut_root_jumps, None);
    assert!(!serde_json::to_string(&old).unwrap().contains("cut_root_jumps"));
    for bad in [0.0, -5.0, f64::NAN] {
        let e =
            DatasetConfig { cut_root_jumps: Some(bad), ..DatasetConfig::default() }.validate().unwrap_err();
        assert!(e.to_string().contains("cut_root_jumps"), "{e}");
    }
}
