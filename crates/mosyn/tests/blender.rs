//! BVH that mosyn writes opens in Blender (headless, its own importer), and Blender's joint positions agree
//! with mosyn's forward kinematics. Skipped, with a notice, where `blender` is not installed.
#![allow(clippy::print_stderr)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use mosyn_data::{Layout, Take};

#[derive(serde::Deserialize)]
struct BlenderPositions {
    bones: Vec<String>,
    frames: BTreeMap<String, BTreeMap<String, [f64; 3]>>,
}

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn blender_positions(bvh: &Path, frames: &[usize]) -> Option<BlenderPositions> {
    let out = bvh.with_extension("blender.json");
    let script = workspace().join("scripts/blender_check.py");
    let mut cmd = Command::new("blender");
    cmd.args(["-b", "--factory-startup", "--python"]).arg(&script).arg("--").arg(bvh).arg(&out);
    cmd.args(frames.iter().map(ToString::to_string));
    let status = match cmd.output() {
        Ok(o) => o.status,
        Err(_) => {
            notice("blender is not installed; skipping the Blender import check");
            return None;
        }
    };
    assert!(status.success(), "blender failed on {}", bvh.display());
    Some(serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap())
}

/// Writes `input` as BVH with the mosyn binary, opens it in Blender, and compares every bone head.
fn check(input: &Path, name: &str, frames: &[usize]) {
    let dir = std::env::temp_dir().join(format!("mosyn-blender-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bvh = dir.join(format!("{name}.bvh"));
    let st = Command::new(env!("CARGO_BIN_EXE_mosyn"))
        .args(["convert"])
        .arg(input)
        .args(["--to", "bvh", "--out"])
        .arg(&bvh)
        .status()
        .unwrap();
    assert!(st.success());
    let Some(bl) = blender_positions(&bvh, frames) else { return };
    let take = Take::read(&bvh, None).unwrap();
    let Layout::Bvh(skel) = &take.layout else { unreachable!() };
    assert_eq!(bl.bones.len(), skel.len(), "{name}: Blender made one bone per joint");
    let ours = take.positions().unwrap();
    let scale = ours.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    let mut worst = 0.0f64;
    for (f, bones) in &bl.frames {
        let f: usize = f.parse().unwrap();
        for (bone, p) in bones {
            let j = skel
                .joint_index(bone)
                .unwrap_or_else(|| panic!("{name}: Blender bone {bone} is not a joint"));
            for c in 0..3 {
                worst = worst.max((ours[[f, j, c]] - p[c]).abs());
            }
        }
    }
    // Blender stores float32: agreement to ~1e-7 of the coordinate scale.
    assert!(worst <= 1e-6 * scale, "{name}: Blender and mosyn differ by {worst} (scale {scale})");
    eprintln!(
        "{name}: {} bones x {} frames agree with Blender to {worst:.2e} (coordinates up to {scale:.0})",
        bl.bones.len(),
        bl.frames.len()
    );
}

#[test]
fn written_bvh_opens_in_blender_with_the_same_joint_positions() {
    let fx = mosyn_data::paths::fixtures_dir().unwrap();
    check(&fx.join("cmu/test/walking/walking_1.txt.gz"), "cmu_walking_from_expmap", &[0, 45, 90, 179]);
    check(&fx.join("bvh/bandai_walk_normal_001_first60.bvh"), "bandai_walk_rewritten", &[0, 30, 59]);
    check(&fx.join("bvh/cmu_02_01_first120.bvh"), "cmu_bvh_rewritten", &[0, 60, 119]);
}

/// Prints a notice that libtest does not capture (it captures only the `print!` family), so a skipped check is
/// visible in every test run.
pub fn notice(message: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "notice: {message}");
}
