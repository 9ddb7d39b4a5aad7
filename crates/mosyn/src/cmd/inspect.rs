//! `mosyn inspect FILE`.

use std::path::PathBuf;

use std::fmt::Write as _;

use anyhow::Result;
use mosyn_data::{Layout, Take};

/// Arguments of `inspect`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A .bvh, expmap .txt / .txt.gz, or .npy (frames x dims) file.
    pub file: PathBuf,
}

fn range(take: &Take, cols: impl Iterator<Item = usize>) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for c in cols {
        for &v in take.values.column(c) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    (lo, hi)
}

/// `writeln!` into a `String` (which cannot fail).
macro_rules! outln {
    ($out:expr) => { $out.push('\n') };
    ($out:expr, $($arg:tt)*) => { writeln!($out, $($arg)*).expect("writing to a String") };
}

/// Prints the summary.
pub fn run(a: &Args) -> Result<()> {
    let take = crate::input::read_take(&a.file)?;
    let mut out = String::new();
    let frames = take.frames();
    outln!(out, "file        {}", a.file.display());
    outln!(out, "format      {}", take.layout.describe());
    outln!(out, "frames      {frames}");
    outln!(
        out,
        "frame rate  {:.3} frames/s (frame time {:.6} s, duration {:.2} s)",
        take.fps,
        1.0 / take.fps,
        frames as f64 / take.fps
    );
    let names = take.layout.column_names();
    match &take.layout {
        Layout::Bvh(s) => {
            let starts = s.channel_starts();
            let mut pos = Vec::new();
            for (j, joint) in s.joints.iter().enumerate() {
                pos.extend(
                    (0..joint.channels.len())
                        .filter(|&k| !joint.channels[k].is_rotation())
                        .map(|k| starts[j] + k),
                );
            }
            let rot: Vec<usize> = (0..take.values.ncols()).filter(|c| !pos.contains(c)).collect();
            let (plo, phi) = range(&take, pos.iter().copied());
            let (rlo, rhi) = range(&take, rot.iter().copied());
            outln!(
                out,
                "joints      {} ({} with End Sites)",
                s.len(),
                s.joints.iter().filter(|j| j.end_site.is_some()).count()
            );
            outln!(
                out,
                "channels    {} ({} position, {} rotation)",
                take.values.ncols(),
                pos.len(),
                rot.len()
            );
            if !pos.is_empty() {
                outln!(out, "positions   {plo:.4} .. {phi:.4} (file units)");
            }
            if !rot.is_empty() {
                outln!(out, "rotations   {rlo:.4} .. {rhi:.4} degrees");
            }
            outln!(out);
            outln!(out, "{:<4} {:<24} {:<8} {:<62} range", "#", "joint", "parent", "channels");
            for (j, joint) in s.joints.iter().enumerate() {
                let parent = joint.parent.map_or("-".to_string(), |p| p.to_string());
                let chans = joint.channels.iter().map(ToString::to_string).collect::<Vec<_>>().join(" ");
                let (lo, hi) = range(&take, starts[j]..starts[j] + joint.channels.len());
                let r = if joint.channels.is_empty() { String::new() } else { format!("{lo:.3} .. {hi:.3}") };
                outln!(out, "{j:<4} {:<24} {parent:<8} {chans:<62} {r}", joint.name);
            }
        }
        Layout::Expmap(s) => {
            let (plo, phi) = range(&take, 0..3);
            let (rlo, rhi) = range(&take, 3..take.values.ncols());
            outln!(out, "joints      {} ({})", s.len(), s.name);
            outln!(out, "channels    {} (3 root position + {} x 3 expmap)", take.values.ncols(), s.len());
            outln!(out, "positions   {plo:.4} .. {phi:.4}");
            outln!(out, "rotations   {rlo:.4} .. {rhi:.4} radians (expmap components)");
            outln!(out);
            outln!(out, "{:<4} {:<16} {:<8} range", "#", "joint", "parent");
            for j in 0..s.len() {
                let parent = s.parents[j].map_or("-".to_string(), |p| p.to_string());
                let (lo, hi) = range(&take, 3 + 3 * j..6 + 3 * j);
                let constant = if lo == hi { "  (constant)" } else { "" };
                outln!(out, "{j:<4} {:<16} {parent:<8} {lo:.4} .. {hi:.4}{constant}", s.joint_names[j]);
            }
        }
        Layout::Plain { dims } => {
            outln!(out, "channels    {dims}");
            outln!(out);
            for (c, name) in names.iter().enumerate().take(*dims) {
                let (lo, hi) = range(&take, c..c + 1);
                outln!(out, "{name:<8} {lo:.6} .. {hi:.6}");
            }
        }
    }
    crate::emit(&out)
}
