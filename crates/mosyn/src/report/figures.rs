//! The experiment's figures: prediction error against horizon, training curves per run, the band decomposition
//! of one test take, and stick figures (filmstrips and animations) of ground truth, predictions and unconditional samples. Each
//! returns the figures it wrote as `(caption, path relative to the experiment folder)`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use mosyn_data::{Split, Take};
use mosyn_train::MetricsLine;

use super::RunFiles;
use super::results::Results;
use super::stat::Stat;
use crate::animate::{Actor, View, animate};
use crate::plot::{Chart, Figure, Series, band_panels, curves, filmstrip, plot};
use crate::records::{PredictionRecord, read};
use crate::run::RunConfig;

/// Error against horizon at every predicted frame (40 ms apart in the protocol's labels: frame 24 is "1000 ms"):
/// the average over actions of each row's mean and best continuations, zero velocity and the linear reference.
pub fn error_vs_horizon(dir: &Path, res: &Results) -> Result<Vec<(String, String)>> {
    let frame_ms = 40.0;
    let line = |name: String, e: &[Stat]| -> Series {
        (name, e.iter().enumerate().map(|(i, s)| ((i + 1) as f64 * frame_ms, s.mean)).collect())
    };
    let zv = res.zero_velocity.as_ref().map(|z| &z.average[..]).unwrap_or_default();
    let mut series = vec![line("zero velocity".into(), zv)];
    if let Some(l) = &res.linear {
        series.push(line(format!("linear AR({})", l.lags), &l.errors.average));
    }
    let baselines = series.len();
    let mut best = Vec::new();
    for r in &res.rows {
        series.push(line(r.name(), &r.prediction.mean.average));
        best.push(line(r.name(), &r.prediction.best.average));
    }
    best.splice(0..0, series[..baselines].iter().cloned());
    let rel = "figures/error_vs_horizon.png";
    curves(
        &dir.join(rel),
        "CMU protocol: Euler-angle error against horizon (average over actions)",
        &[
            Chart {
                caption: "mean of the continuations".into(),
                x_desc: "ms".into(),
                y_desc: "error".into(),
                series,
            },
            Chart {
                caption: "best of the continuations".into(),
                x_desc: "ms".into(),
                y_desc: "error".into(),
                series: best,
            },
        ],
    )?;
    Ok(vec![("Prediction error against horizon".into(), rel.into())])
}

/// Training curves of every run: the training loss per logged step and the validation sequence ELBO per epoch.
pub fn training_curves(dir: &Path, runs: &[RunFiles]) -> Result<Vec<(String, String)>> {
    let mut out = Vec::new();
    for r in runs {
        let path = r.dir.join("metrics.jsonl");
        let Ok(text) = std::fs::read_to_string(&path) else { continue };
        let (mut loss, mut valid) = (Vec::new(), Vec::new());
        for (i, l) in text.lines().enumerate() {
            let line =
                MetricsLine::parse(l).with_context(|| format!("{}: line {}", path.display(), i + 1))?;
            match line {
                MetricsLine::Step(s) => loss.push((s.step as f64, s.loss)),
                MetricsLine::Epoch(e) => valid.extend(e.valid.map(|v| (e.step as f64, v.sequence_elbo))),
            }
        }
        let rel = format!("figures/curves_{}.png", r.id);
        curves(
            &dir.join(&rel),
            &format!("{}: training", r.id),
            &[
                Chart {
                    caption: "training loss (negative band ELBO with KL weight, nats per frame-dimension)"
                        .into(),
                    x_desc: "step".into(),
                    y_desc: "loss".into(),
                    series: vec![("loss".into(), loss)],
                },
                Chart {
                    caption: "validation sequence ELBO (nats per frame-dimension)".into(),
                    x_desc: "step".into(),
                    y_desc: "ELBO".into(),
                    series: vec![("validation".into(), valid)],
                },
            ],
        )?;
        out.push((format!("Training curves: {}", r.id), rel));
    }
    Ok(out)
}

/// The band decomposition of the first test take of a banded run (three most varying channels).
pub fn decomposition(dir: &Path, runs: &[RunFiles], data: Option<&Path>) -> Result<Vec<(String, String)>> {
    let Some(r) = runs.iter().filter(|r| r.bands > 1).max_by_key(|r| r.bands) else { return Ok(vec![]) };
    let c = RunConfig::load(&r.dir)?;
    let d = c.dataset(data)?;
    let Some(take) = d.split(Split::Test).iter().find(|t| t.name.contains("walking")).or(d.test.first())
    else {
        return Ok(vec![]);
    };
    // Frame 0 of every CMU file is a rest pose (`Dataset::rest_frames`): the figure starts after it.
    let x = take.x.slice(ndarray::s![d.rest_frames.min(take.x.nrows() - 1).., ..]);
    let bands = c.bands.decompose(x)?;
    // The channels that show a decomposition best: moving (variance over the take) and smooth (little of that
    // variance in frame-to-frame steps), so no capture glitch takes the panel.
    let var = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len().max(1) as f64;
        v.iter().map(|a| (a - m).powi(2)).sum::<f64>() / v.len().max(1) as f64
    };
    let mut score: Vec<(usize, f64)> = (0..x.ncols())
        .map(|j| {
            let col = x.column(j).to_vec();
            let steps: Vec<f64> = col.windows(2).map(|w| w[1] - w[0]).collect();
            let (v, dv) = (var(&col), var(&steps));
            (j, if v > 0.05 { v / (dv + 1e-9) } else { 0.0 })
        })
        .collect();
    score.sort_by(|a, b| b.1.total_cmp(&a.1));
    let channels: Vec<usize> = score.iter().take(3).map(|v| v.0).collect();
    // Model-space column j is feature `kept[j]`.
    let names: Vec<String> = d.space.kept.iter().map(|&f| d.space.names[f].clone()).collect();
    let rel = "figures/decomposition.png";
    let title = format!(
        "{} from frame 1 (model space): {} bands, {}, {} boundary",
        take.name, c.bands.bands, c.bands.filter, c.bands.boundary
    );
    let panels = band_panels(x, bands.as_array().view());
    plot(&dir.join(rel), &Figure { title, fps: take.fps, panels, channels: &channels, names: &names })?;
    Ok(vec![("The band decomposition of a test take".into(), rel.into())])
}

/// The prediction folders of a run the experiment writes (`predict`: the walking test take; `predict_<action>`:
/// another action's), in that order.
fn prediction_dirs(run: &Path) -> Vec<PathBuf> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(run)
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("predict_"))
                && p.join("prediction.json").is_file()
        })
        .collect();
    dirs.sort();
    if run.join("predict").is_dir() {
        dirs.insert(0, run.join("predict"));
    }
    dirs
}

/// Stick figures of the first seed's runs: a filmstrip of the walking prediction's ground truth and first
/// continuation and of the first unconditional sample, then animations (GIF) of that sample and of every
/// prediction folder's first continuation beside its ground truth, in step.
pub fn stick_figures(dir: &Path, runs: &[RunFiles]) -> Result<Vec<(String, String)>> {
    let first_seed = runs.iter().map(|r| r.seed).min();
    let mut out = Vec::new();
    for r in runs.iter().filter(|r| Some(r.seed) == first_seed) {
        let mut strips = Vec::new();
        let mut skeleton = None;
        for (caption, file) in [
            ("ground truth (context, then the predicted span)", "predict/ground_truth.bvh"),
            ("prediction: context, then continuation 1", "predict/prediction_000.bvh"),
            ("unconditional sample 1", "samples/sample_000.bvh"),
        ] {
            let path = r.dir.join(file);
            if !path.is_file() {
                continue;
            }
            let take = Take::read(&path, None)?;
            skeleton = skeleton.or_else(|| take.layout.parents());
            strips.push((caption.to_string(), take.positions()?));
        }
        let Some(par) = skeleton else { continue };
        if strips.is_empty() {
            continue;
        }
        let rel = format!("figures/filmstrip_{}.png", r.id);
        filmstrip(&dir.join(&rel), &format!("{}: poses evenly spaced in time", r.id), &strips, &par, 8)?;
        out.push((format!("Stick figures: {}", r.id), rel));
        out.extend(animations(dir, r)?);
        let traces = r.dir.join("predict/predictions.png");
        if traces.is_file() {
            let rel = format!("runs/{}/predict/predictions.png", r.id);
            out.push((format!("Joint-angle traces, ground truth and continuations: {}", r.id), rel));
        }
    }
    Ok(out)
}

/// A run's animations: its first unconditional sample, and each prediction folder's first continuation beside
/// the ground truth (both start with the same context frames; the label turns to "predicted" where the model
/// takes over).
fn animations(dir: &Path, r: &RunFiles) -> Result<Vec<(String, String)>> {
    let views = [View::Front, View::Side];
    let mut out = Vec::new();
    let sample = r.dir.join("samples/sample_000.bvh");
    if sample.is_file() {
        let take = Take::read(&sample, None)?;
        let rel = format!("figures/sample_{}.gif", r.id);
        let actor = Actor::of_take(&take, "sample 1 (means)", None)?;
        animate(&dir.join(&rel), &format!("{}: an unconditional sample", r.id), &[actor], &views, None)?;
        out.push((format!("Animated: an unconditional sample of {}", r.id), rel));
    }
    for p in prediction_dirs(&r.dir) {
        let (truth, pred) = (p.join("ground_truth.bvh"), p.join("prediction_000.bvh"));
        if !(truth.is_file() && pred.is_file()) {
            continue;
        }
        let record: Option<PredictionRecord> = read(&p.join("prediction.json"))?;
        let context = record.as_ref().map(|r| r.context);
        let name = record.map_or_else(|| "a test take".into(), |r| r.take);
        let mut actors = Vec::new();
        for (file, label, after) in
            [(&truth, "ground truth", "what followed"), (&pred, "prediction 1", "predicted")]
        {
            let mut a = Actor::of_take(&Take::read(file, None)?, label, None)?;
            a.after = context.map(|c| (c, after.to_string()));
            actors.push(a);
        }
        let tag = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let rel = format!("figures/{tag}_{}.gif", r.id);
        animate(
            &dir.join(&rel),
            &format!("{}: {name}, prediction 1 and the truth", r.id),
            &actors,
            &views,
            None,
        )?;
        out.push((format!("Animated: {name} predicted by {} beside the ground truth", r.id), rel));
    }
    Ok(out)
}
