//! `mosyn predict RUN_DIR --input FILE --context C --horizon H --samples N --out DIR`: continuations of the first
//! C frames of a take (after the run's downsampling), as BVH and CSV, with a PNG against the true continuation.

use std::path::PathBuf;

use anyhow::{Context, Result};
use candle_core::Device;
use mosyn_data::Take;
use mosyn_elbo::BandBatch;
use ndarray::{Axis, concatenate, s};

use crate::animate::{Actor, View, animate};
use crate::cmd::sample::{frames_of, plot_channels, write_motion};
use crate::model_kind::{Registered, with_model};
use crate::plot::{Figure, Panel, plot};
use crate::run::{DrawArgs, RunConfig};

/// Arguments of `predict`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The run folder.
    pub run: PathBuf,
    /// A take in the run's format (BVH with its skeleton, or expmap rows).
    #[arg(long)]
    pub input: PathBuf,
    /// Context frames (after downsampling).
    #[arg(long, default_value_t = 50)]
    pub context: usize,
    /// Frames to predict.
    #[arg(long, default_value_t = 25)]
    pub horizon: usize,
    /// Continuations per context.
    #[arg(long, default_value_t = 4)]
    pub samples: usize,
    /// First context frame (after downsampling). Default: the first frame after the rest pose when the take
    /// starts with the one every take of the run's data starts with (the CMU files' frame 0), else 0.
    #[arg(long)]
    pub start: Option<usize>,
    /// Also write an animated stick figure of every prediction beside the ground truth, in step
    /// (`prediction_NNN.gif`).
    #[arg(long)]
    pub gif: bool,
    /// Output, seed, noise, weights.
    #[command(flatten)]
    pub draw: DrawArgs,
}

fn predict<M: Registered>(a: &Args, c: &RunConfig) -> Result<()> {
    let data = c.dataset(a.draw.data.as_deref())?;
    let (model, _) = c.load_model::<M>(&a.run, data.space.dims(), a.draw.last)?;
    let take = Take::read(&a.input, None)?;
    let x = data.prepare(&take).with_context(|| a.input.display().to_string())?;
    let fps = take.fps / c.dataset.downsample as f64;
    let start = match a.start {
        Some(s) => s,
        None => data.rest_frames_of(&take).with_context(|| a.input.display().to_string())?,
    };
    anyhow::ensure!(
        start + a.context <= x.nrows() && a.context > 0,
        "{}: {} frames after downsampling, context {} from frame {} does not fit",
        a.input.display(),
        x.nrows(),
        a.context,
        start
    );
    let ctx_frames = x.slice(s![start..start + a.context, ..]);
    let batch = BandBatch::from_windows(&[ctx_frames], &c.bands, fps, c.dtype(), &Device::Cpu)?;
    let mut ctx = a.draw.ctx();
    let g = model.predict(&batch, a.horizon, a.samples, &mut ctx)?;
    std::fs::create_dir_all(&a.draw.out)
        .with_context(|| format!("{}: cannot create", a.draw.out.display()))?;
    let mut panels_data = Vec::new();
    let truth_end = (start + a.context + a.horizon).min(x.nrows());
    let truth = x.slice(s![start..truth_end, ..]).to_owned();
    panels_data.push((
        "ground truth (context + continuation)".to_string(),
        write_motion(&a.draw.out, "ground_truth", &data, fps, &truth)?,
    ));
    let actor = |x: &ndarray::Array2<f64>, label: String, after: &str| -> Result<Actor> {
        let take = data.to_skeleton_take(&label, fps, x.view())?;
        let mut actor = Actor::of_take(&take, label, data.heading)?;
        actor.after = Some((a.context, after.to_string()));
        Ok(actor)
    };
    let truth_actor = if a.gif { Some(actor(&truth, "ground truth".into(), "what followed")?) } else { None };
    for (i, cont) in frames_of(&g, a.draw.noise, &mut ctx.rng)?.iter().enumerate() {
        let full = concatenate(Axis(0), &[ctx_frames, cont.view()])?;
        let stem = format!("prediction_{i:03}");
        panels_data.push((
            format!("prediction {i} (context + {} predicted frames)", a.horizon),
            write_motion(&a.draw.out, &stem, &data, fps, &full)?,
        ));
        if let Some(truth) = &truth_actor {
            let title = format!("{}: {} x {} bands, prediction {i}", take.name, c.model(), c.bands.bands);
            let actors = [truth.clone(), actor(&full, format!("prediction {i}"), "predicted")?];
            animate(
                &a.draw.out.join(format!("{stem}.gif")),
                &title,
                &actors,
                &[View::Front, View::Side],
                None,
            )?;
        }
    }
    // What the files are, for the report's animations.
    let record = crate::records::PredictionRecord {
        input: a.input.clone(),
        take: take.name.clone(),
        context: a.context,
        horizon: a.horizon,
        samples: a.samples,
        start,
        fps,
    };
    mosyn_data::write_bytes_atomic(
        &a.draw.out.join("prediction.json"),
        serde_json::to_string_pretty(&record)?.as_bytes(),
    )?;
    let channels = plot_channels(&data);
    let panels = panels_data.iter().map(|(cap, d)| Panel { caption: cap.clone(), data: d.view() }).collect();
    let title = format!("{}: {} context + {} predicted frames", take.name, a.context, a.horizon);
    plot(
        &a.draw.out.join("predictions.png"),
        &Figure { title, fps, panels, channels: &channels, names: &data.space.names },
    )?;
    crate::emit(&format!(
        "{} predictions of {} frames written to {}\n",
        a.samples,
        a.horizon,
        a.draw.out.display()
    ))
}

/// Runs prediction.
pub fn run(a: &Args) -> Result<()> {
    let c = RunConfig::load(&a.run)?;
    with_model!(c.model(), M => predict::<M>(a, &c))
}
