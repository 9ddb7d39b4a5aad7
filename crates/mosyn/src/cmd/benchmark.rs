//! `mosyn benchmark [RUN] [--data DIR] [--windows N] [--samples N] --out results.json`: the CMU motion-prediction
//! protocol (`mosyn-eval`). Per test action, the Euler-angle error at the published horizons of the
//! zero-velocity baseline, of the linear reference (`mosyn_eval::linear`, fitted to the data folder's training
//! takes; left out without them) and, with a run, of its mean prediction (the average of `--samples` continuations)
//! and of its best continuation of `--samples` (per window, the one with the least mean error), and the
//! stochastic metrics APD, ADE and FDE of those continuations; NPSS and MPJPE (mm, root-relative, after forward
//! kinematics) of the mean prediction and of the baselines; MMADE / MMFDE against the futures of the test windows
//! (all actions) whose last context frame is within `--mm-threshold` of a window's. A run trained at a lower frame rate (the default
//! `--downsample 2`, 30 frames/s) sees every 2nd context frame and its continuations are interpolated to 60.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{Context, Result, ensure};
use candle_core::Device;
use mosyn_data::{Manifest, Take};
use mosyn_elbo::{BandBatch, ElboCtx};
use mosyn_eval::baseline::zero_velocity;
use mosyn_eval::linear::{LinearFit, LinearReference};
use mosyn_eval::mpjpe::{mpjpe, root_relative_positions};
use mosyn_eval::npss::Npss;
use mosyn_eval::protocol::{
    ActionWindows, Protocol, REPORTED_FRAMES, REPORTED_MS, TestSet, euler_rows, frame_errors, mean_error,
    varying_dims,
};
use mosyn_eval::rate::{coarse_horizon, interpolate, subsample_context};
use mosyn_eval::stochastic::{Stochastic, apd, best_of, frame_distances, multimodal, pseudo_ground_truths};
use ndarray::{Array2, s};

use crate::model_kind::{Registered, with_model};
use crate::records::{ActionWindowsRecord, BenchmarkRecord, Method, Multimodal, NpssMpjpe};
use crate::run::{RunConfig, data_dir};

/// Arguments of `benchmark`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A run folder to evaluate (without one: the zero-velocity baseline only).
    pub run: Option<PathBuf>,
    /// Data folder in the CMU layout (default: the embedded set).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Windows per action (8 published; more gives steadier numbers).
    #[arg(long, default_value_t = 8)]
    pub windows: usize,
    /// Continuations per window for the mean and best-of-N predictions.
    #[arg(long, default_value_t = 16)]
    pub samples: usize,
    /// Seed of the continuations.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Pseudo ground truths for MMADE / MMFDE: the futures of all test windows whose last context frame is within
    /// this distance (the protocol's Euler space) of a window's. 1.0 finds 1-7 per window on the published 8
    /// windows per action (0.5: mostly the window alone).
    #[arg(long, default_value_t = 1.0)]
    pub mm_threshold: f64,
    /// Use the last checkpoint's weights instead of the best validation weights.
    #[arg(long)]
    pub last: bool,
    /// The VRNN's and STORN's base band carries at most this much of its previous frame while they predict (a
    /// number in (0, 1], or `off`; as in `mosyn sample`).
    #[arg(long, default_value_t = crate::run::CarryLimit::DEFAULT)]
    pub carry_limit: crate::run::CarryLimit,
    /// Draw the banded VRNN's and STORN's texture bands too (as in `mosyn sample`).
    #[arg(long)]
    pub texture_noise: bool,
    /// Where to write the JSON results.
    #[arg(long)]
    pub out: PathBuf,
}

/// Per-frame mean errors (`horizon` values) of each method for one action.
type Errors = BTreeMap<String, Vec<f64>>;

/// NPSS and per-frame MPJPE of one method over an action's windows.
#[derive(Debug, Clone, Default)]
struct Extras {
    npss: Npss,
    mpjpe: Vec<f64>,
    windows: usize,
}

impl Extras {
    /// Adds one window: `truth` (`(context + horizon) x W` stored rows, `truth_euler` its Euler rows) against
    /// the predicted stored rows `pred` (`horizon x W`, `pred_euler` its Euler rows).
    fn add(
        &mut self,
        layout: &mosyn_data::Layout,
        (truth, truth_euler): (&Array2<f64>, &Array2<f64>),
        (pred, pred_euler): (&Array2<f64>, &Array2<f64>),
        context: usize,
    ) -> Result<()> {
        let used = varying_dims(truth_euler.view());
        self.npss.add(pred_euler.view(), truth_euler.slice(s![context.., ..]), &used);
        let a = root_relative_positions(layout, pred.view())?;
        let b = root_relative_positions(layout, truth.slice(s![context.., ..]))?;
        let e = mpjpe(a.view(), b.view());
        if self.mpjpe.is_empty() {
            self.mpjpe = vec![0.0; e.len()];
        }
        self.mpjpe.iter_mut().zip(e).for_each(|(acc, v)| *acc += v);
        self.windows += 1;
        Ok(())
    }

    fn record(&self) -> NpssMpjpe {
        let n = self.windows.max(1) as f64;
        NpssMpjpe { npss: self.npss.value(), mpjpe: self.mpjpe.iter().map(|v| v / n).collect() }
    }
}

/// Every test window of every action, read and converted once: each action's source take (layout and rate),
/// each window's Euler rows (`(context + horizon) x W`), and the pool of pseudo ground truths for MMADE /
/// MMFDE, flat over all windows.
struct Truth {
    sources: Vec<Take>,
    eulers: Vec<Vec<Array2<f64>>>,
    /// The last context frame of every window, flat.
    lasts: Vec<ndarray::Array1<f64>>,
    /// `(action, window)` of each flat index.
    flat: Vec<(usize, usize)>,
    /// Flat index of each action's first window.
    first: Vec<usize>,
}

impl Truth {
    fn new(set: &TestSet, p: &Protocol) -> Result<Truth> {
        let mut t = Truth {
            sources: Vec::new(),
            eulers: Vec::new(),
            lasts: Vec::new(),
            flat: Vec::new(),
            first: Vec::new(),
        };
        for (i, aw) in set.actions.iter().enumerate() {
            t.sources.push(Take::read(&aw.path, None)?);
            t.first.push(t.lasts.len());
            let eulers: Vec<Array2<f64>> = aw
                .windows
                .iter()
                .map(|w| euler_rows(w.view()).with_context(|| aw.path.display().to_string()))
                .collect::<Result<_>>()?;
            for (w, e) in eulers.iter().enumerate() {
                t.lasts.push(e.row(p.context - 1).to_owned());
                t.flat.push((i, w));
            }
            t.eulers.push(eulers);
        }
        Ok(t)
    }

    /// The future (`horizon x W` Euler rows) of flat window `j`.
    fn future(&self, j: usize, context: usize) -> ndarray::ArrayView2<'_, f64> {
        let (a, w) = self.flat[j];
        self.eulers[a][w].slice(s![context.., ..])
    }
}

/// What one action's windows give a run: mean and best-of-N per-frame errors, the stochastic and multimodal
/// metrics, NPSS and MPJPE.
type ActionScores = (Vec<f64>, Vec<f64>, (Stochastic, Multimodal), Extras);

/// NPSS and MPJPE of a baseline (`predict`: context rows to `horizon` predicted rows) on action `i`'s windows.
fn baseline_extras(
    aw: &ActionWindows,
    p: &Protocol,
    truth: &Truth,
    i: usize,
    predict: impl Fn(ndarray::ArrayView2<'_, f64>) -> Array2<f64>,
) -> Result<Extras> {
    let mut x = Extras::default();
    for (w, e) in aw.windows.iter().zip(&truth.eulers[i]) {
        let pred = predict(w.slice(s![..p.context, ..]));
        x.add(&truth.sources[i].layout, (w, e), (&pred, &euler_rows(pred.view())?), p.context)?;
    }
    Ok(x)
}

/// The protocol for a data folder: files already downsampled by 2 (the embedded set's manifest says so) are
/// read as they are.
fn protocol(a: &Args, dir: &std::path::Path) -> Result<Protocol> {
    let manifest = dir.join("manifest.json");
    let stored = if manifest.is_file() { Manifest::read(&manifest)?.downsampled_by } else { 1 };
    ensure!(
        stored <= 2,
        "{}: downsampled by {stored}, the protocol needs every 2nd frame",
        manifest.display()
    );
    Ok(Protocol { windows: a.windows.max(1), downsample: 2 / stored, ..Protocol::default() })
}

/// The run's mean and best-of-N continuation errors for one action's windows. A run at `q` times fewer frames
/// per second than the protocol sees every `q`-th context frame and its continuations are interpolated back to
/// the protocol's rate (`mosyn_eval::rate`).
fn model_errors<M: Registered>(
    a: &Args,
    c: &RunConfig,
    (p, q): (&Protocol, usize),
    (i, aw, truth): (usize, &ActionWindows, &Truth),
    model: &M,
    data: &mosyn_data::Dataset,
) -> Result<ActionScores> {
    let source = &truth.sources[i];
    let fps = source.fps / p.downsample as f64;
    let prepared: Vec<Array2<f64>> = aw
        .windows
        .iter()
        .map(|w| {
            let take = Take { values: w.clone(), fps, ..source.clone() };
            data.prepare(&take).with_context(|| aw.path.display().to_string())
        })
        .collect::<Result<_>>()?;
    let contexts: Vec<Array2<f64>> =
        prepared.iter().map(|x| subsample_context(x.slice(s![..p.context, ..]), q)).collect();
    let views: Vec<_> = contexts.iter().map(|x| x.view()).collect();
    let batch = BandBatch::from_windows(&views, &c.bands, fps / q as f64, c.dtype(), &Device::Cpu)?;
    let mut ctx =
        ElboCtx { carry_limit: a.carry_limit.0, texture_means: !a.texture_noise, ..ElboCtx::eval(a.seed) };
    let n = a.samples.max(1);
    let g = model.predict(&batch, coarse_horizon(p.horizon, q), n, &mut ctx)?;
    let (mean, _) = g.combined()?; // (windows n, coarse horizon, D)
    let mean = mean.to_dtype(candle_core::DType::F64)?.to_vec3::<f64>()?;
    let rows =
        |x: &Array2<f64>| -> Result<Array2<f64>> { Ok(data.to_take("prediction", fps, x.view())?.values) };
    let (mut avg, mut best) = (vec![0.0; p.horizon], vec![0.0; p.horizon]);
    let mut st = Stochastic { apd: 0.0, ade: 0.0, fde: 0.0 };
    let mut extras = Extras::default();
    let mut mm = Multimodal::default();
    for (w, window) in aw.windows.iter().enumerate() {
        // Each continuation at the protocol's rate, in model space.
        let last = prepared[w].row(p.context - 1).to_vec();
        let draws: Vec<Array2<f64>> = mean[w * n..(w + 1) * n]
            .iter()
            .map(|d| {
                let flat: Vec<f64> = d.iter().flatten().copied().collect();
                let coarse = Array2::from_shape_vec((d.len(), last.len()), flat)?;
                Ok(interpolate(&last, coarse.view(), q, p.horizon))
            })
            .collect::<Result<_>>()?;
        // The mean prediction: the average continuation in model space.
        let m = draws.iter().fold(Array2::zeros(draws[0].dim()), |acc, d| acc + d) / n as f64;
        // Every continuation converted once to the protocol's space (the benchmark's Euler values, the
        // dimensions it scores), for its errors and for APD / ADE / FDE.
        let window_truth = &truth.eulers[i][w];
        let used = varying_dims(window_truth.view());
        let mean_rows = rows(&m)?;
        let mean_euler = euler_rows(mean_rows.view())?;
        let e = frame_errors(mean_euler.view(), window_truth.view(), p.context, &used);
        extras.add(&source.layout, (window, window_truth), (&mean_rows, &mean_euler), p.context)?;
        let eulers: Vec<Array2<f64>> =
            draws.iter().map(|d| Ok(euler_rows(rows(d)?.view())?)).collect::<Result<_>>()?;
        let views: Vec<_> = eulers.iter().map(|e| e.view()).collect();
        // Each continuation's distance at every frame, once: the best of N, ADE and FDE all come from it.
        let dist = frame_distances(&views, window_truth.slice(s![p.context.., ..]), &used);
        let (b, ade, fde) = best_of(&dist);
        let nw = aw.windows.len() as f64;
        st = Stochastic {
            apd: st.apd + apd(&views, &used) / nw,
            ade: st.ade + ade / nw,
            fde: st.fde + fde / nw,
        };
        let pseudo = pseudo_ground_truths(&truth.lasts, truth.first[i] + w, &used, a.mm_threshold);
        let futures: Vec<_> = pseudo.iter().map(|&j| truth.future(j, p.context)).collect();
        let (mmade, mmfde) = multimodal(&views, &futures, &used);
        mm.mmade += mmade / nw;
        mm.mmfde += mmfde / nw;
        mm.pseudo_per_window += pseudo.len() as f64 / nw;
        let best_e = &dist[b];
        for t in 0..p.horizon {
            avg[t] += e[t] / nw;
            best[t] += best_e.get(t).copied().unwrap_or(0.0) / nw;
        }
    }
    Ok((avg, best, (st, mm), extras))
}

fn with_run<M: Registered>(
    (stoch, multi): (&mut BTreeMap<String, Stochastic>, &mut BTreeMap<String, Multimodal>),
    extras: &mut BTreeMap<String, BTreeMap<String, Extras>>,
    a: &Args,
    c: &RunConfig,
    p: &Protocol,
    (set, truth): (&TestSet, &Truth),
    out: &mut BTreeMap<String, Errors>,
) -> Result<()> {
    let q = c.dataset.downsample / p.downsample.max(1);
    ensure!(
        q >= 1 && q * p.downsample == c.dataset.downsample,
        "the run keeps every {} frame(s) of its data, the protocol every {} of these files: train with --downsample {} or a multiple of it",
        c.dataset.downsample,
        p.downsample,
        p.downsample
    );
    let mut data = c.dataset(a.data.as_deref())?;
    let run = a.run.as_ref().expect("run");
    let (model, _) = c.load_model::<M>(run, data.space.dims(), a.last)?;
    data.config.downsample = 1; // the protocol's windows are already at the run's rate
    for (i, aw) in set.actions.iter().enumerate() {
        let (mean, best, (st, mm), x) = model_errors(a, c, (p, q), (i, aw, truth), &model, &data)?;
        stoch.insert(aw.action.clone(), st);
        multi.insert(aw.action.clone(), mm);
        extras
            .entry(aw.action.clone())
            .or_default()
            .insert(Method::Mean { model: c.model(), samples: a.samples }.key(), x);
        let e = out.entry(aw.action.clone()).or_default();
        e.insert(Method::Mean { model: c.model(), samples: a.samples }.key(), mean);
        e.insert(Method::Best { model: c.model(), samples: a.samples }.key(), best);
    }
    Ok(())
}

/// Runs the benchmark.
pub fn run(a: &Args) -> Result<()> {
    let dir = data_dir(a.data.as_deref())?;
    let p = protocol(a, &dir)?;
    let set = p.test_set(&dir)?;
    let mut errors: BTreeMap<String, Errors> = BTreeMap::new();
    let mut extras: BTreeMap<String, BTreeMap<String, Extras>> = BTreeMap::new();
    let truth = Truth::new(&set, &p)?;
    let linear = LinearReference::fit_folder(&dir, p.downsample, LinearFit::default())
        .with_context(|| format!("{}: the training takes", dir.join("train").display()))?;
    for (i, aw) in set.actions.iter().enumerate() {
        let methods = std::iter::once(Method::ZeroVelocity)
            .chain(linear.as_ref().map(|l| Method::Linear { lags: l.lags() }));
        for method in methods {
            let predict = |ctx: ndarray::ArrayView2<'_, f64>| match (&linear, method) {
                (Some(l), Method::Linear { .. }) => l.predict(ctx, p.horizon),
                _ => zero_velocity(ctx, p.horizon),
            };
            let e = mean_error(aw, &p, predict)?;
            errors.entry(aw.action.clone()).or_default().insert(method.key(), e);
            let x =
                baseline_extras(aw, &p, &truth, i, predict).with_context(|| aw.path.display().to_string())?;
            extras.entry(aw.action.clone()).or_default().insert(method.key(), x);
        }
    }
    let mut stoch: BTreeMap<String, Stochastic> = BTreeMap::new();
    let mut multi: BTreeMap<String, Multimodal> = BTreeMap::new();
    let run_config = match &a.run {
        Some(r) => {
            let c = RunConfig::load(r)?;
            with_model!(c.model(), M => with_run::<M>((&mut stoch, &mut multi), &mut extras, a, &c, &p, (&set, &truth), &mut errors))?;
            Some(c)
        }
        None => None,
    };
    let mut text = format!(
        "CMU motion-prediction protocol: {} windows per action, {} context + {} predicted frames; Euler-angle error at {}\n",
        p.windows,
        p.context,
        p.horizon,
        REPORTED_MS.map(|m| format!("{m} ms")).join(", ")
    );
    for (action, methods) in &errors {
        for (method, e) in methods {
            let at: Vec<String> = REPORTED_FRAMES.iter().map(|&f| format!("{:.3}", e[f])).collect();
            text.push_str(&format!("{action:<12} {method:<28} {}\n", at.join("  ")));
        }
    }
    for (action, m) in &stoch {
        text.push_str(&format!(
            "{action:<12} {} samples: APD {:.3}, ADE {:.3}, FDE {:.3}\n",
            a.samples, m.apd, m.ade, m.fde
        ));
    }
    for (action, m) in &multi {
        text.push_str(&format!(
            "{action:<12} {} samples: MMADE {:.3}, MMFDE {:.3} ({:.1} pseudo ground truths per window within {})\n",
            a.samples, m.mmade, m.mmfde, m.pseudo_per_window, a.mm_threshold
        ));
    }
    for (action, methods) in &extras {
        for (method, x) in methods {
            let n = x.windows.max(1) as f64;
            let at: Vec<String> = REPORTED_FRAMES
                .iter()
                .map(|&f| format!("{:.1}", x.mpjpe.get(f).copied().unwrap_or(0.0) / n))
                .collect();
            text.push_str(&format!(
                "{action:<12} {method:<28} NPSS {:.3}; MPJPE (mm) {}\n",
                x.npss.value(),
                at.join("  ")
            ));
        }
    }
    for action in &set.absent {
        text.push_str(&format!("{action:<12} absent (no test file)\n"));
    }
    let record = BenchmarkRecord {
        protocol: p,
        data: dir,
        run: a.run.clone(),
        model: run_config.as_ref().map(|c| c.model()),
        reported_frames: REPORTED_FRAMES.to_vec(),
        reported_ms: REPORTED_MS.to_vec(),
        windows: set
            .actions
            .iter()
            .map(|aw| {
                (aw.action.clone(), ActionWindowsRecord { frames: aw.frames, starts: aw.starts.clone() })
            })
            .collect(),
        absent: set.absent.clone(),
        errors,
        stochastic: stoch,
        multimodal: multi,
        mm_threshold: a.mm_threshold,
        carry_limit: a.carry_limit.0,
        texture_means: run_config.as_ref().is_some_and(|c| c.has_texture_means(!a.texture_noise)),
        npss_mpjpe: extras
            .iter()
            .map(|(a, m)| (a.clone(), m.iter().map(|(k, x)| (k.clone(), x.record())).collect()))
            .collect(),
    };
    mosyn_train::write_text_atomic(&a.out, &serde_json::to_string_pretty(&record)?)?;
    crate::emit(&text)
}
