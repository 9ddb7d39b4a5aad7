//! `mosyn render INPUT --out OUT.gif [--compare OTHER] [--views front,side] [--fps F]`: an animated stick
//! figure of a take, or of two side by side in step.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use mosyn_data::{Heading, Layout, Reference, Take, read_csv, read_matrix};
use ndarray::{Array2, s};

use crate::animate::{Actor, View, animate};
use crate::run::RunConfig;

/// Arguments of `render`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The take: `.bvh`, expmap rows (`.txt`, `.txt.gz`), or a `.csv` / `.npy` matrix (a sample's CSV, `mosyn
    /// convert` output: stored values or joint positions) with `--run` or `--skeleton` for its skeleton.
    pub input: PathBuf,
    /// The GIF to write.
    #[arg(long)]
    pub out: PathBuf,
    /// A second take played beside the first, in step (a prediction and its ground truth, a sample and a test
    /// take); the same kinds of file as INPUT.
    #[arg(long)]
    pub compare: Option<PathBuf>,
    /// Camera views, comma-separated, each at most once.
    #[arg(long, value_delimiter = ',', default_value = "front,side")]
    pub views: Vec<View>,
    /// Frames per second of the takes (default: each file's own; a GIF shows at most 50 frames per second, so
    /// faster takes play every n-th frame in real time).
    #[arg(long)]
    pub fps: Option<f64>,
    /// The run whose skeleton and frame rate a `.csv` / `.npy` take has.
    #[arg(long)]
    pub run: Option<PathBuf>,
    /// A motion file whose skeleton a `.csv` / `.npy` take has (instead of `--run`).
    #[arg(long, conflicts_with = "run")]
    pub skeleton: Option<PathBuf>,
    /// The data folder of `--run`, if not the run's own.
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// First frame of the takes to show.
    #[arg(long, default_value_t = 0)]
    pub start: usize,
    /// Frames to show from `--start` (default: to the end).
    #[arg(long)]
    pub frames: Option<usize>,
    /// The rows' labels (default: the file names), INPUT's then OTHER's.
    #[arg(long, num_args = 1..=2)]
    pub labels: Vec<String>,
    /// A title on top (default: the file names).
    #[arg(long)]
    pub title: Option<String>,
}

/// A skeleton for matrices: a layout, its frame rate and the body's vertical and root.
struct Skeleton {
    layout: Layout,
    fps: f64,
    heading: Option<Heading>,
}

impl Skeleton {
    fn of(a: &Args) -> Result<Option<Skeleton>> {
        if let Some(run) = &a.run {
            let c = RunConfig::load(run)?;
            let data = c.dataset(a.data.as_deref())?;
            let fps = data.train.first().map_or(1.0, |t| t.fps);
            return Ok(Some(Skeleton { layout: data.layout.clone(), fps, heading: data.heading }));
        }
        if let Some(file) = &a.skeleton {
            let take = Take::read(file, None)?;
            if matches!(take.layout, Layout::Plain { .. }) {
                bail!("{}: a plain matrix has no skeleton", file.display());
            }
            let heading = Heading::fit(&take.layout, &[&take], Reference::Root).ok();
            return Ok(Some(Skeleton { layout: take.layout, fps: take.fps, heading }));
        }
        Ok(None)
    }
}

/// The actor of one file: motion files as they are; matrices through the skeleton, as its stored values or as
/// joint positions (`joint.x, joint.y, joint.z` for every joint, `mosyn convert --to positions`).
fn actor(path: &Path, label: String, skeleton: Option<&Skeleton>) -> Result<Actor> {
    let name = path.to_string_lossy().to_ascii_lowercase();
    let matrix: Option<(Option<Vec<String>>, Array2<f64>)> = if name.ends_with(".csv") {
        let (h, v) = read_csv(path)?;
        Some((Some(h), v))
    } else if name.ends_with(".npy") {
        Some((None, read_matrix(path)?))
    } else {
        None
    };
    let Some((header, values)) = matrix else {
        let take = Take::read(path, None)?;
        if matches!(take.layout, Layout::Plain { .. }) {
            bail!("{}: a plain matrix has no skeleton to draw", path.display());
        }
        return Actor::of_take(&take, label, None).with_context(|| path.display().to_string());
    };
    let Some(sk) = skeleton else {
        bail!("{}: a matrix needs --run RUN or --skeleton FILE for its skeleton", path.display());
    };
    let joints = sk.layout.joint_names();
    let position_names: Vec<String> =
        joints.iter().flat_map(|n| ["x", "y", "z"].map(|a| format!("{n}.{a}"))).collect();
    let as_values = match &header {
        Some(h) if *h == sk.layout.column_names() => true,
        Some(h) if *h == position_names => false,
        Some(_) => bail!(
            "{}: the header is neither the skeleton's {} columns nor its {} joint positions",
            path.display(),
            sk.layout.width(),
            joints.len()
        ),
        None if values.ncols() == sk.layout.width() => true,
        None if values.ncols() == 3 * joints.len() => false,
        None => bail!(
            "{}: {} columns, but the skeleton has {} values or {} position columns per frame",
            path.display(),
            values.ncols(),
            sk.layout.width(),
            3 * joints.len()
        ),
    };
    let take = Take {
        name: label.clone(),
        labels: Default::default(),
        fps: sk.fps,
        layout: sk.layout.clone(),
        values: if as_values { values.clone() } else { Array2::zeros((values.nrows(), sk.layout.width())) },
    };
    let positions = if as_values {
        take.positions().with_context(|| path.display().to_string())?
    } else {
        let t = values.nrows();
        values.into_shape_with_order((t, joints.len(), 3)).context("positions")?
    };
    Ok(Actor::of_positions(&take, positions, label, sk.heading))
}

/// Frames `start .. start + frames` of an actor.
fn cut(mut a: Actor, start: usize, frames: Option<usize>, path: &Path) -> Result<Actor> {
    let n = a.positions.dim().0;
    if start >= n {
        bail!("{}: --start {start} is past its {n} frames", path.display());
    }
    let end = frames.map_or(n, |f| (start + f).min(n));
    if end <= start {
        bail!("--frames must be at least 1");
    }
    a.positions = a.positions.slice(s![start..end, .., ..]).to_owned();
    Ok(a)
}

fn file_label(p: &Path) -> String {
    p.file_name().map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into_owned())
}

/// Checks that `out` is a GIF in an existing folder, before any work.
pub fn check_gif_out(out: &Path) -> Result<()> {
    let ext = out.extension().map(|e| e.to_string_lossy().to_ascii_lowercase());
    if ext.as_deref() != Some("gif") {
        bail!("{}: the output must be a .gif", out.display());
    }
    crate::input::check_out_dir(out)
}

/// Runs the render.
pub fn run(a: &Args) -> Result<()> {
    check_gif_out(&a.out)?;
    let views = &a.views;
    if let Some(v) = views.iter().enumerate().find_map(|(i, v)| views[..i].contains(v).then_some(v)) {
        anyhow::bail!("--views: view '{}' is named twice", v.name());
    }
    if let Some(f) = a.fps.filter(|f| !(f.is_finite() && *f > 0.0)) {
        bail!("--fps must be a positive number of frames per second, got {f}");
    }
    let skeleton = Skeleton::of(a)?;
    let mut files = vec![&a.input];
    files.extend(a.compare.as_ref());
    let mut actors = Vec::new();
    for (i, f) in files.iter().enumerate() {
        let label = a.labels.get(i).cloned().unwrap_or_else(|| file_label(f));
        actors.push(cut(actor(f, label, skeleton.as_ref())?, a.start, a.frames, f)?);
    }
    let title = a
        .title
        .clone()
        .unwrap_or_else(|| files.iter().map(|f| file_label(f)).collect::<Vec<_>>().join(" | "));
    let t = std::time::Instant::now();
    let anim = animate(&a.out, &title, &actors, views, a.fps)?;
    crate::emit(&format!(
        "{}: {} frames at {} frames/s, {}x{} pixels, rendered in {:.2} s\n",
        a.out.display(),
        anim.frames,
        crate::animate::rate_text(anim.fps),
        anim.size.0,
        anim.size.1,
        t.elapsed().as_secs_f64()
    ))
}
