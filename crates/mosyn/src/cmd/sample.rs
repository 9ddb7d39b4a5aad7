//! `mosyn sample RUN_DIR --n N --frames F --out DIR`: unconditional samples as BVH (the training skeleton) and CSV
//! (stored values), with a PNG of their joint-angle traces.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use candle_core::Device;
use mosyn_data::{
    Dataset, Heading, Precision, Reference, Split, Take, write_bvh, write_bytes_atomic, write_csv,
};
use mosyn_elbo::{BandBatch, BandGaussians, ElboCtx, SeededRng};
use mosyn_eval::body::{BodyJoints, BodyScale, BodyStats, FALLEN_DEGREES};
use mosyn_train::{MotionStats, motion_stats, write_text_atomic};
use ndarray::{Array2, Array3};

use crate::animate::{Actor, View, animate};
use crate::model_kind::{Registered, with_model};
use crate::plot::{Figure, Panel, plot};
use crate::records::{BodyRecord, JointMotion, MotionKind, MotionRecord};
use crate::run::{DrawArgs, RunConfig};

/// Arguments of `sample`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The run folder.
    pub run: PathBuf,
    /// Number of samples.
    #[arg(long, default_value_t = 4)]
    pub n: usize,
    /// Frames per sample.
    #[arg(long, default_value_t = 150)]
    pub frames: usize,
    /// Write files (BVH, CSV, the plot) for the first this many samples only (default: all); the movement
    /// statistics in `motion_stats.json` are over all `--n`.
    #[arg(long)]
    pub write: Option<usize>,
    /// Also measure the last this many frames of every sample against test windows of that length
    /// (`motion_stats.json`'s `tail`): does the motion drift with time?
    #[arg(long)]
    pub tail: Option<usize>,
    /// Frames a model that feeds its draws back (the VRNN, STORN) draws and drops before each sample: a draw
    /// from nothing starts from a first frame with no past, whose Gaussians training made wide (a window's
    /// first frames have none of the take before them), and a fitted recursion carries that start for a
    /// hundred frames and more, while the data's windows are cut from the middle of takes (docs/training.md,
    /// "Innovations"). 0: none (the first frames are then the start, not what the model settles into). The
    /// latent ODE's samples are not burnt in.
    #[arg(long, default_value_t = DEFAULT_BURN_IN)]
    pub burn_in: usize,
    /// Also write an animated stick figure of every written sample (`sample_NNN.gif`, front and side views).
    #[arg(long)]
    pub gif: bool,
    /// Where the latents come from: the model's prior, or (`aggregate`) a Gaussian fitted to the encodings of
    /// the training windows, for a model with one latent per sequence (the latent ODE).
    #[arg(long, value_enum, default_value_t = Latents::Prior)]
    pub latents: Latents,
    /// Output, seed, noise, weights.
    #[command(flatten)]
    pub draw: DrawArgs,
}

/// `--latents`: what a sample's latents are drawn from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Latents {
    /// The prior the model was trained with.
    Prior,
    /// A full-covariance Gaussian per band with the moments of the training windows' posteriors (at most
    /// [`AGGREGATE_WINDOWS`] windows, evenly spread).
    Aggregate,
}

/// `--burn-in`'s default: 128 frames (4 s at 30 frames/s), after which a banded VRNN with its innovations
/// factor has settled (docs/training.md, "Innovations"); the draws of the other recurrent models settle sooner.
pub const DEFAULT_BURN_IN: usize = 128;

/// The most training windows encoded for `--latents aggregate`.
pub const AGGREGATE_WINDOWS: usize = 2048;

/// The model's unconditional samples, their latents drawn as `latents` says.
fn generate<M: Registered>(
    model: &M,
    a: &Args,
    c: &RunConfig,
    data: &Dataset,
    fps: f64,
    ctx: &mut ElboCtx,
) -> Result<BandGaussians> {
    if a.latents == Latents::Prior {
        let burn = burn_in(a, c);
        return Ok(model.generate(a.n, a.frames + burn, fps, ctx)?.after(burn)?);
    }
    let all = crate::run::windows(data, Split::Train)?;
    if all.is_empty() {
        bail!("--latents aggregate: the training takes give no window of {} frames", data.config.window);
    }
    let step = all.len().div_ceil(AGGREGATE_WINDOWS);
    let views: Vec<_> = all.iter().step_by(step).map(|w| w.view()).collect();
    let batch = BandBatch::from_windows(&views, &c.bands, fps, c.dtype(), &Device::Cpu)?;
    model.generate_aggregate(a.n, a.frames, &batch, ctx)?.with_context(|| {
        format!(
            "--latents aggregate: the {} draws its latents frame by frame, not once per sequence",
            c.model()
        )
    })
}

/// The frames drawn and dropped before each sample: `--burn-in` for a model that feeds its draws back, else 0.
fn burn_in(a: &Args, c: &RunConfig) -> usize {
    if c.model().feeds_back_draws() && a.latents == Latents::Prior { a.burn_in } else { 0 }
}

/// `(N, F, D)` model-space frames of Gaussians: their means, or draws.
pub fn frames_of(g: &BandGaussians, noise: bool, rng: &mut SeededRng) -> Result<Vec<Array2<f64>>> {
    let x = if noise { g.sample(rng)? } else { g.combined()?.0 };
    let x = x.to_dtype(candle_core::DType::F64)?;
    let (n, f, d) = x.dims3()?;
    let v = x.flatten_all()?.to_vec1::<f64>()?;
    Ok((0..n)
        .map(|i| Array2::from_shape_vec((f, d), v[i * f * d..(i + 1) * f * d].to_vec()).expect("shape"))
        .collect())
}

/// Writes model-space frames as `<stem>.bvh` (when the layout has a skeleton) and `<stem>.csv`, hinge joints
/// kept to their axis (`Dataset::to_skeleton_take`); returns the representation columns (for plotting).
pub fn write_motion(
    dir: &Path,
    stem: &str,
    data: &Dataset,
    fps: f64,
    x: &Array2<f64>,
) -> Result<Array2<f64>> {
    let take = data.to_skeleton_take(stem, fps, x.view())?;
    write_csv(&dir.join(format!("{stem}.csv")), &take.layout.column_names(), take.values.view())?;
    if let Ok(bvh) = take.to_bvh() {
        write_bytes_atomic(
            &dir.join(format!("{stem}.bvh")),
            write_bvh(&bvh, Precision::Decimals(6)).as_bytes(),
        )?;
    }
    Ok(data.space.from_model(x.view())?)
}

/// The representation columns to plot: the three rotation columns that vary most in the training takes.
pub fn plot_channels(data: &Dataset) -> Vec<usize> {
    let s = &data.space;
    let mut by_std: Vec<(f64, usize)> = s
        .kept
        .iter()
        .zip(&s.std)
        .filter(|(c, _)| !s.names[**c].contains("position"))
        .map(|(&c, &sd)| (sd, c))
        .collect();
    by_std.sort_by(|a, b| b.0.total_cmp(&a.0));
    by_std.into_iter().take(3).map(|(_, c)| c).collect()
}

fn sample<M: Registered>(a: &Args, c: &RunConfig) -> Result<()> {
    let data = c.dataset(a.draw.data.as_deref())?;
    let (model, _) = c.load_model::<M>(&a.run, data.space.dims(), a.draw.last)?;
    let fps = data.train.first().map_or(1.0, |t| t.fps);
    let mut ctx = a.draw.ctx();
    let g = generate(&model, a, c, &data, fps, &mut ctx)?;
    std::fs::create_dir_all(&a.draw.out)
        .with_context(|| format!("{}: cannot create", a.draw.out.display()))?;
    let means = frames_of(&g, false, &mut ctx.rng)?;
    let draws = frames_of(&g, true, &mut ctx.rng)?;
    let xs = if a.draw.noise { &draws } else { &means };
    let mut reps = Vec::new();
    for (i, x) in xs.iter().enumerate().take(a.write.unwrap_or(a.n)) {
        let stem = format!("sample_{i:03}");
        reps.push(write_motion(&a.draw.out, &stem, &data, fps, x)?);
        if a.gif {
            let take = data.to_skeleton_take(&stem, fps, x.view())?;
            let actor = Actor::of_take(&take, format!("sample {i}"), data.heading)?;
            let title = format!("{} x {} bands: sample {i}", c.model(), c.bands.bands);
            animate(
                &a.draw.out.join(format!("{stem}.gif")),
                &title,
                &[actor],
                &[View::Front, View::Side],
                None,
            )?;
        }
    }
    // Does it move like the data? Compare with all test windows of the same length (half-overlapping), or the
    // training windows without test takes.
    let split = if data.test.is_empty() { Split::Train } else { Split::Test };
    let mut stats = measure(&data, c, (&means, &draws), split, a.draw.noise, fps)?;
    // Recorded where it made a difference: a banded model that feeds back its draws.
    let texture_means = c.has_texture_means(ctx.texture_means);
    let burnt = burn_in(a, c);
    if let Some(tail) = a.tail.filter(|&t| t >= 2 && t < a.frames) {
        let last = |xs: &[Array2<f64>]| -> Vec<Array2<f64>> {
            xs.iter().map(|x| x.slice(ndarray::s![a.frames - tail.., ..]).to_owned()).collect()
        };
        let mut t = measure(&data, c, (&last(&means), &last(&draws)), split, a.draw.noise, fps)?;
        t.frames = Some(tail);
        t.carry_limit = a.draw.carry_limit.0;
        t.texture_means = texture_means;
        t.burn_in = burnt;
        stats.tail = Some(Box::new(t));
    }
    stats.carry_limit = a.draw.carry_limit.0;
    stats.texture_means = texture_means;
    stats.burn_in = burnt;
    stats.latents = (a.latents == Latents::Aggregate).then(|| "aggregate".to_string());
    write_text_atomic(&a.draw.out.join("motion_stats.json"), &serde_json::to_string_pretty(&stats)?)?;
    let gen_stats = &stats.samples;
    let channels = plot_channels(&data);
    let panels = reps
        .iter()
        .enumerate()
        .map(|(i, r)| Panel { caption: format!("sample {i}"), data: r.view() })
        .collect();
    let title = format!("{} x {} bands: {} samples of {} frames", c.model(), c.bands.bands, a.n, a.frames);
    // `--write 0` measures without writing any sample, so there is nothing to plot.
    if !reps.is_empty() {
        plot(
            &a.draw.out.join("samples.png"),
            &Figure { title, fps, panels, channels: &channels, names: &data.space.names },
        )?;
    }
    let r = stats.reference.as_ref();
    let ratio = |of: fn(&MotionStats) -> f64| {
        r.map_or(String::new(), |r| format!(" ({:.2}x the {split:?} takes)", of(gen_stats) / of(r)))
    };
    let lean = match stats.body.as_ref().and_then(|b| Some((b.samples.as_ref()?, &b.reference))) {
        Some((g, r)) => format!(
            "; lean {:.1} deg (the {split:?} takes' {:.1}), {:.1}% of frames past {FALLEN_DEGREES} deg ({:.1}%)",
            g.lean_mean,
            r.lean_mean,
            100.0 * g.fallen_share,
            100.0 * r.fallen_share
        ),
        None => String::new(),
    };
    let kind = if stats.noise { MotionKind::Draws } else { MotionKind::Means };
    let joints = match stats.body.as_ref().and_then(|b| b.joints.as_ref()) {
        Some(j) => format!(
            "; the joints' positions: speed {:.2}x, variance {:.2}x the {split:?} windows'",
            j.of(kind).speed / j.reference.speed,
            j.of(kind).variance / j.reference.variance
        ),
        None => String::new(),
    };
    let energy = match r {
        Some(r) => {
            let parts: Vec<String> = gen_stats
                .band_energy
                .iter()
                .zip(&r.band_energy)
                .map(|(g, r)| format!("{:.2}x", g / r))
                .collect();
            format!("; band energy {} of the {split:?} windows'", parts.join(", "))
        }
        None => String::new(),
    };
    crate::emit(&format!(
        "{} samples of {} frames ({} written to {}); speed {:.4}{}, variance {:.4}{}{energy} (normalised units){lean}{joints}\n",
        a.n,
        a.frames,
        reps.len(),
        a.draw.out.display(),
        gen_stats.speed,
        ratio(|m| m.speed),
        gen_stats.variance,
        ratio(|m| m.variance)
    ))
}

/// Windows of `frames` frames (half-overlapping) of a split's takes, in model space, from the first frame after
/// the takes' shared rest pose ([`Dataset::rest_frames`]): a calibration pose is not how the data moves.
fn reference_windows(data: &Dataset, split: Split, frames: usize) -> Result<Vec<Array2<f64>>> {
    let stride = (frames / 2).max(1);
    let first = data.rest_frames;
    data.split(split)
        .iter()
        .enumerate()
        .flat_map(|(i, t)| {
            let n = t.x.nrows();
            (first..n.saturating_sub(frames - 1)).step_by(stride).map(move |s| data.span(split, i, s, frames))
        })
        .collect::<mosyn_data::Result<_>>()
        .map_err(Into::into)
}

/// Model-space sequences as the files get them (hinge joints kept to their axis).
fn skeleton_takes(data: &Dataset, fps: f64, xs: &[Array2<f64>]) -> Result<Vec<Take>> {
    Ok(xs
        .iter()
        .map(|x| data.to_skeleton_take("measure", fps, x.view()))
        .collect::<mosyn_data::Result<_>>()?)
}

/// World positions of takes, or `None` for a layout without forward kinematics.
fn positions(takes: &[Take]) -> Option<Vec<Array3<f64>>> {
    takes.iter().map(|t| t.positions().ok()).collect()
}

fn views(p: &[Array3<f64>]) -> Vec<ndarray::ArrayView3<'_, f64>> {
    p.iter().map(|p| p.view()).collect()
}

/// The movement statistics of the means and the draws (all of one length) against the split's windows of
/// that length, and what a viewer sees of their bodies (`body`, when the layout has a head and feet).
fn measure(
    data: &Dataset,
    c: &RunConfig,
    (means, draws): (&[Array2<f64>], &[Array2<f64>]),
    split: Split,
    noise: bool,
    fps: f64,
) -> Result<MotionRecord> {
    let frames = means.first().map_or(0, |x| x.nrows());
    let reference = reference_windows(data, split, frames)?;
    // Energies also by blocks of the training windows' length: a drift grows over them, a start-up shows in the
    // first.
    let block = c.dataset.window;
    let stats = |seqs: &[Array2<f64>]| motion_stats(seqs, &c.bands, block);
    let (mean_stats, draw_stats) = (stats(means)?, stats(draws)?);
    let ref_stats = if reference.is_empty() { None } else { Some(stats(&reference)?) };
    let ref_takes = skeleton_takes(data, fps, &reference)?;
    let body = match positions(&ref_takes) {
        Some(ref_pos) if !ref_pos.is_empty() => {
            let heading = match &data.heading {
                Some(h) => *h,
                None => Heading::fit(&data.layout, &ref_takes.iter().collect::<Vec<_>>(), Reference::Root)
                    .unwrap_or(Heading {
                        up: mosyn_data::Vertical::Y_UP,
                        joint: 0,
                        point: Reference::Root,
                        level: false,
                        compand_steps: false,
                    }),
            };
            let names = data.layout.joint_names();
            let parents = data.layout.parents().unwrap_or_default();
            match BodyJoints::from_names(&names, parents, heading.joint, heading.up) {
                Some(joints) => {
                    // How far joints bend: over the takes the run learned from, with their mirror images
                    // when it trained on them. A mirrored take is a recorded pose of the other side (the CMU
                    // soccer takes swing the left arm across the body to 151 degrees at the shoulder, the right
                    // one to 122), which a model trained on it draws on both sides.
                    let train: Vec<Array2<f64>> = data.train.iter().map(|t| t.x.clone()).collect();
                    let poses = positions(&skeleton_takes(data, fps, &train)?).unwrap_or_default();
                    let scale = BodyScale::of(&joints, &views(&ref_pos), &views(&poses));
                    let pos = |xs: &[Array2<f64>]| -> Result<Option<Vec<Array3<f64>>>> {
                        Ok(positions(&skeleton_takes(data, fps, xs)?))
                    };
                    let (m_pos, d_pos) = (pos(means)?, pos(draws)?);
                    let body = |p: &Option<Vec<Array3<f64>>>| {
                        p.as_ref().map(|p| BodyStats::of(&joints, &scale, &views(p), fps))
                    };
                    let (m, d) = (body(&m_pos), body(&d_pos));
                    let reference = BodyStats::of(&joints, &scale, &views(&ref_pos), fps);
                    // What the model learned from, measured alike: the training takes' windows of this length
                    // (after any cut, with the mirror images it trained on).
                    let train_pos = match split {
                        Split::Test => pos(&reference_windows(data, Split::Train, frames)?)?
                            .filter(|p: &Vec<Array3<f64>>| !p.is_empty()),
                        _ => None,
                    };
                    let training = body(&train_pos);
                    // The joints' own movement, in body heights (what a viewer sees move), about each
                    // sequence's mean pose: the skeleton's shape, which every body has, would otherwise fill the
                    // base band's energy.
                    let relative = |p: &[Array3<f64>]| -> Vec<Array2<f64>> {
                        p.iter()
                            .map(|p| {
                                let r = joints.root_relative(&p.view(), scale.height);
                                let mean = r.mean_axis(ndarray::Axis(0)).expect("frames");
                                r - &mean
                            })
                            .collect()
                    };
                    let joint_motion = match (&m_pos, &d_pos) {
                        (Some(mp), Some(dp)) => Some(JointMotion {
                            means: stats(&relative(mp))?,
                            draws: stats(&relative(dp))?,
                            reference: stats(&relative(&ref_pos))?,
                            training: train_pos.as_ref().map(|p| stats(&relative(p))).transpose()?,
                        }),
                        _ => None,
                    };
                    Some(BodyRecord {
                        up: heading.up.to_string(),
                        samples: if noise { d.clone() } else { m.clone() },
                        means: m,
                        draws: d,
                        reference,
                        training,
                        scale,
                        joints: joint_motion,
                    })
                }
                None => None,
            }
        }
        _ => None,
    };
    // `samples` are the frames written; `means` and `draws` both kinds, for the report.
    Ok(MotionRecord {
        samples: if noise { draw_stats.clone() } else { mean_stats.clone() },
        means: Some(mean_stats),
        draws: Some(draw_stats),
        reference: ref_stats,
        noise,
        body,
        tail: None,
        frames: None,
        carry_limit: None,
        texture_means: false,
        burn_in: 0,
        reference_from: Some(data.rest_frames),
        latents: None,
    })
}

/// Runs sampling.
pub fn run(a: &Args) -> Result<()> {
    let c = RunConfig::load(&a.run)?;
    with_model!(c.model(), M => sample::<M>(a, &c))
}

#[cfg(test)]
mod tests {
    use super::*;
    use mosyn_data::{DatasetConfig, load_collection};

    /// The test windows that samples are measured against start after the CMU files' shared rest pose: no
    /// window holds the jump from it to the first recorded frame.
    #[test]
    fn reference_windows_start_after_the_rest_pose() {
        let Some(root) = mosyn_data::paths::embedded_cmu() else { return };
        let config = DatasetConfig { downsample: 2, window: 32, stride: 8, ..DatasetConfig::default() };
        let data = Dataset::build(load_collection(&root).unwrap(), config).unwrap();
        assert_eq!(data.rest_frames, 1);
        let windows = reference_windows(&data, Split::Test, 32).unwrap();
        assert_eq!(windows[0], data.span(Split::Test, 0, 1, 32).unwrap());
        let expected: usize =
            data.test.iter().map(|t| (t.x.nrows() - 1).saturating_sub(31).div_ceil(16)).sum();
        assert_eq!(windows.len(), expected, "half-overlapping windows from frame 1 of every test take");
    }
}
