//! `mosyn render` end to end on the embedded walking take: the GIF decodes (with the `gif` crate) to the asked
//! frames at the asked delay, its frames are drawn and change while the body walks, a still take gives the same
//! picture in every frame, a matrix with a skeleton draws as its motion file does, and bad input gets one line
//! naming it with no GIF left behind.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn mosyn(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mosyn")).args(args).output().unwrap()
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("mosyn-render-cli-{}", std::process::id())).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn walking() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/cmu/test/walking/walking_1.txt.gz")
}

fn ok(out: &Output) -> String {
    assert!(out.status.success(), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout.clone()).unwrap()
}

/// A picture's palette indices and its delay.
type Picture = (Vec<u8>, u16);

/// The GIF's pictures as palette indices (each frame put over the picture before it, as a player shows it:
/// frames after the first hold only what changed), with their delays (hundredths of a second), and its size.
fn decode(path: &Path) -> (Vec<Picture>, (u16, u16)) {
    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::Indexed);
    let mut d = opts.read_info(std::fs::File::open(path).unwrap()).unwrap();
    let (w, h) = (d.width(), d.height());
    let mut canvas: Option<Vec<u8>> = None;
    let mut frames = Vec::new();
    while let Some(f) = d.read_next_frame().unwrap() {
        let pic = canvas.get_or_insert_with(|| {
            assert_eq!((f.width, f.height, f.transparent), (w, h, None), "the first frame is whole");
            f.buffer.to_vec()
        });
        for y in 0..usize::from(f.height) {
            for x in 0..usize::from(f.width) {
                let v = f.buffer[y * usize::from(f.width) + x];
                if Some(v) != f.transparent {
                    pic[(y + usize::from(f.top)) * usize::from(w) + x + usize::from(f.left)] = v;
                }
            }
        }
        frames.push((pic.clone(), f.delay));
    }
    (frames, (w, h))
}

/// The index of white in the palette (the background: the first pixel).
fn non_background(frame: &[u8]) -> usize {
    frame.iter().filter(|&&p| p != frame[0]).count()
}

/// Pixels below the title strip (28 rows: the title and the clock).
fn figure(frame: &[u8], width: u16) -> &[u8] {
    &frame[28 * usize::from(width)..]
}

#[test]
fn a_walking_take_renders_to_the_asked_frames_and_delay() {
    let d = dir("walk");
    let out = d.join("walk.gif");
    let text = ok(&mosyn(&[
        "render",
        s(&walking()),
        "--out",
        s(&out),
        "--fps",
        "25",
        "--start",
        "1",
        "--frames",
        "40",
    ]));
    assert!(text.contains("40 frames at 25 frames/s"), "{text}");
    let (frames, (w, h)) = decode(&out);
    assert_eq!(frames.len(), 40);
    assert!(frames.iter().all(|(_, delay)| *delay == 4), "25 frames/s is 4 hundredths a frame");
    assert_eq!((w, h), (600, 28 + 330), "two views of one take");
    for (f, _) in &frames {
        let drawn = non_background(figure(f, w));
        assert!(drawn > 1000, "a frame is nearly blank ({drawn} pixels drawn)");
    }
    let changed = frames.windows(2).filter(|p| figure(&p[0].0, w) != figure(&p[1].0, w)).count();
    assert_eq!(changed, 39, "every frame of a walk differs from the one before");

    // At its own frame rate (60 frames/s in the manifest), a GIF shows every second frame at 30 frames/s.
    let out = d.join("own.gif");
    ok(&mosyn(&["render", s(&walking()), "--out", s(&out), "--frames", "61", "--views", "side"]));
    let (frames, (w, _)) = decode(&out);
    assert_eq!((frames.len(), w), (31, 300), "61 frames at 60/s every second, one view");
    let total: u32 = frames.iter().map(|(_, d)| u32::from(*d)).sum();
    assert_eq!(total, 103, "delays add up to real time: 31 frames of 1/30 s");
    assert!(frames.iter().all(|(_, d)| *d == 3 || *d == 4));

    // Two takes side by side: a row each.
    let out = d.join("pair.gif");
    ok(&mosyn(&["render", s(&walking()), "--compare", s(&walking()), "--out", s(&out), "--frames", "10"]));
    assert_eq!(decode(&out).1, (600, 28 + 2 * 330));
}

#[test]
fn a_still_take_gives_the_same_picture_in_every_frame() {
    let d = dir("still");
    let text = String::from_utf8(gunzip(&walking()).expect("the fixture decompresses")).unwrap();
    let row = text.lines().nth(5).unwrap();
    let still = d.join("still.txt");
    std::fs::write(&still, format!("{row}\n").repeat(30)).unwrap();
    let out = d.join("still.gif");
    ok(&mosyn(&["render", s(&still), "--out", s(&out), "--fps", "25"]));
    let (frames, (w, _)) = decode(&out);
    assert_eq!(frames.len(), 30);
    assert!(non_background(figure(&frames[0].0, w)) > 1000);
    assert!(frames.iter().all(|(f, _)| figure(f, w) == figure(&frames[0].0, w)), "a still take moved");
}

/// The fixture through `gzip -dc` (the test crate has no gzip decoder of its own).
fn gunzip(p: &Path) -> Option<Vec<u8>> {
    let out = Command::new("gzip").arg("-dc").arg(p).output().ok()?;
    out.status.success().then_some(out.stdout)
}

#[test]
fn a_matrix_with_its_skeleton_draws_as_its_motion_file() {
    let d = dir("matrix");
    let (csv, npy) = (d.join("walk.csv"), d.join("walk.npy"));
    ok(&mosyn(&["convert", s(&walking()), "--to", "positions", "--out", s(&csv)]));
    ok(&mosyn(&["convert", s(&walking()), "--to", "positions", "--out", s(&npy)]));
    let render = |input: &Path, out: &Path, extra: &[&str]| {
        let mut a = vec!["render", s(input), "--out", s(out), "--frames", "12", "--title", "walk"];
        a.extend(["--labels", "walking", "--fps", "30"]);
        a.extend(extra);
        ok(&mosyn(&a));
        decode(out).0
    };
    let want = render(&walking(), &d.join("a.gif"), &[]);
    assert_eq!(render(&csv, &d.join("b.gif"), &["--skeleton", s(&walking())]), want);
    assert_eq!(render(&npy, &d.join("c.gif"), &["--skeleton", s(&walking())]), want);
    let e = mosyn(&["render", s(&csv), "--out", s(&d.join("d.gif"))]);
    let err = String::from_utf8_lossy(&e.stderr);
    assert!(!e.status.success() && err.contains("walk.csv") && err.contains("--skeleton"), "{err}");
}

#[test]
fn bad_input_gets_one_line_and_no_gif() {
    let d = dir("bad");
    let out = d.join("x.gif");
    let bad_bvh = d.join("bad.bvh");
    std::fs::write(&bad_bvh, "HIERARCHY\nROOT Hips\n{\n").unwrap();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec![s(&walking()).into(), "--views".into(), "front,top".into()],
            "invalid value 'top' for '--views",
        ),
        (vec![s(&walking()).into(), "--views".into(), "side,side".into()], "named twice"),
        (vec![s(&bad_bvh).into()], "bad.bvh"),
        (vec![s(&d.join("missing.bvh")).into()], "missing.bvh"),
        (vec![s(&walking()).into(), "--compare".into(), s(&bad_bvh).into()], "bad.bvh"),
        (vec![s(&walking()).into(), "--fps".into(), "0".into()], "--fps"),
        (vec![s(&walking()).into(), "--start".into(), "5000".into()], "--start 5000"),
    ];
    for (args, needle) in cases {
        let mut a = vec!["render".to_string()];
        a.extend(args);
        a.extend(["--out".to_string(), s(&out).to_string()]);
        let o = Command::new(env!("CARGO_BIN_EXE_mosyn")).args(&a).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{a:?} succeeded");
        assert_eq!(err.trim().lines().count(), 1, "{a:?}: {err}");
        assert!(err.contains(needle), "{a:?}: {err}");
        assert!(std::fs::read_dir(&d).unwrap().all(|e| {
            let n = e.unwrap().file_name();
            !n.to_string_lossy().ends_with(".gif")
        }));
    }
    let o = mosyn(&["render", s(&walking()), "--out", s(&d.join("x.png"))]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("must be a .gif"));
}
