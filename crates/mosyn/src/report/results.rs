//! `results.json`: an experiment's numbers per model x band count over seeds, built from the runs' typed
//! records; the markdown report and the figures read these types.

use std::collections::{BTreeMap, BTreeSet};

use anyhow::{Result, bail};
use mosyn_eval::body::BodyStats;
use mosyn_eval::protocol::Protocol;
use mosyn_experiment::{ExperimentRecord, ModelKind};
use mosyn_train::MotionStats;

use super::RunFiles;
use super::stat::{Stat, stats_of};
use crate::records::{BenchmarkRecord, BodyRecord, Method, MotionKind, MotionRecord};

/// Per-frame errors per action and their average over actions, each over seeds.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Prediction {
    /// `action ->` the error at every predicted frame.
    pub actions: BTreeMap<String, Vec<Stat>>,
    /// The average over actions at every predicted frame.
    pub average: Vec<Stat>,
}

impl Prediction {
    /// Per-action errors (`action -> per-frame errors`) of several seeds: per-action statistics and the
    /// average over actions (per frame).
    fn of(per_seed: &[BTreeMap<String, Vec<f64>>]) -> Prediction {
        let actions: Vec<String> = per_seed.first().map(|m| m.keys().cloned().collect()).unwrap_or_default();
        let by_action = actions
            .iter()
            .map(|a| {
                let v: Vec<Vec<f64>> = per_seed.iter().filter_map(|m| m.get(a).cloned()).collect();
                (a.clone(), stats_of(&v))
            })
            .collect();
        let averages: Vec<Vec<f64>> = per_seed
            .iter()
            .map(|m| {
                let n = m.values().map(Vec::len).min().unwrap_or(0);
                (0..n).map(|i| m.values().map(|e| e[i]).sum::<f64>() / m.len().max(1) as f64).collect()
            })
            .collect();
        Prediction { actions: by_action, average: stats_of(&averages) }
    }
}

/// The samples' value of a body statistic and the test windows', over seeds.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Compared {
    /// The samples'.
    pub sample: Option<Stat>,
    /// The test windows'.
    pub reference: Option<Stat>,
    /// The training windows' the runs learned from (`None` for runs measured before they were).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub training: Option<Stat>,
}

impl Compared {
    /// Both means, when both are there.
    pub fn means(&self) -> Option<(f64, f64)> {
        Some((self.sample.as_ref()?.mean, self.reference.as_ref()?.mean))
    }
}

/// What a viewer sees of the samples against the test windows (`mosyn_eval::body::BodyStats`).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct BodyCompared {
    /// Mean angle of the root-to-head axis from the vertical, degrees.
    pub lean_mean: Compared,
    /// Share of frames leaning past 45 degrees.
    pub fallen_share: Compared,
    /// Share of frames with a foot through the floor.
    pub below_floor_share: Compared,
    /// Planted feet's horizontal speed, body heights per second.
    pub foot_slide: Compared,
    /// Share of still frames.
    pub still_share: Compared,
    /// Share of frames with a limb bent past the training takes' bends.
    pub odd_bend_share: Compared,
    /// Where the samples' odd bends are: per joint whose bend it is, its share of frames over the seeds whose
    /// files name them (a seed without a joint's odd bends counts 0); empty for runs measured before it.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub odd_bends_by_joint: BTreeMap<String, Stat>,
    /// Acceleration energy over velocity energy.
    pub jitter: Compared,
    /// The same of the arms' joints alone.
    pub arm_jitter: Compared,
    /// The same of the legs' joints alone.
    pub leg_jitter: Compared,
}

/// Per key, the statistic of its values over `maps` (one per seed), a key missing from a map counting 0.
fn by_joint<'a>(maps: impl Iterator<Item = &'a BTreeMap<String, f64>>) -> BTreeMap<String, Stat> {
    let maps: Vec<&BTreeMap<String, f64>> = maps.collect();
    let keys: BTreeSet<&String> = maps.iter().flat_map(|m| m.keys()).collect();
    keys.into_iter()
        .filter_map(|k| {
            let v = maps.iter().map(|m| m.get(k).copied().unwrap_or(0.0)).collect();
            Some((k.clone(), Stat::of(v)?))
        })
        .collect()
}

/// How one kind of generated frames moves against the test windows, over seeds.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Movement {
    /// What a viewer sees.
    pub body: BodyCompared,
    /// Frame-to-frame speed, the samples' over the test windows'.
    pub speed_ratio: Option<Stat>,
    /// Variance over time, the same ratio.
    pub variance_ratio: Option<Stat>,
    /// Every band's energy, the same ratio.
    pub band_energy_ratio: Vec<Stat>,
    /// Frames per block of `band_energy_by_block_ratio`.
    pub block: Option<usize>,
    /// `[block][band]`: the band energies' ratio in each block of frames since the sample began.
    pub band_energy_by_block_ratio: Vec<Vec<Stat>>,
    /// Speed, variance and band energies of the joints' root-relative positions, the same ratios (empty for
    /// runs measured before them).
    pub joints: Ratios,
    /// The same ratios of the runs' training windows over the test windows: what a model that moved like the
    /// data it learned from would read (empty for runs measured before them).
    pub joints_training: Ratios,
}

/// The samples' speed, variance and band energies over the test windows', over seeds.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Ratios {
    /// Frame-to-frame speed.
    pub speed: Option<Stat>,
    /// Variance over time.
    pub variance: Option<Stat>,
    /// Every band's energy.
    pub band_energy: Vec<Stat>,
}

impl Ratios {
    /// The ratios of each `(samples, test windows)` pair (one per seed).
    fn of(pairs: &[(&MotionStats, &MotionStats)]) -> Ratios {
        let ratio = |f: fn(&MotionStats) -> f64| Stat::of(pairs.iter().map(|(g, r)| f(g) / f(r)).collect());
        let energy: Vec<Vec<f64>> = pairs
            .iter()
            .map(|(g, r)| g.band_energy.iter().zip(&r.band_energy).map(|(g, r)| g / r).collect())
            .filter(|e: &Vec<f64>| !e.is_empty())
            .collect();
        Ratios { speed: ratio(|m| m.speed), variance: ratio(|m| m.variance), band_energy: stats_of(&energy) }
    }
}

impl Movement {
    /// The movement of `motions` (one record per seed) by their `kind` of frames.
    fn of(motions: &[&MotionRecord], kind: MotionKind) -> Movement {
        let pairs: Vec<(&MotionStats, &MotionStats)> =
            motions.iter().filter_map(|m| Some((m.of(kind)?, m.reference.as_ref()?))).collect();
        let model_space = Ratios::of(&pairs);
        let joint_pairs: Vec<(&MotionStats, &MotionStats)> = motions
            .iter()
            .filter_map(|m| m.body.as_ref()?.joints.as_ref())
            .map(|j| (j.of(kind), &j.reference))
            .collect();
        // `[block][band]` ratios over seeds (runs whose stats have no blocks, made before them, left out).
        let blocks: Vec<Vec<Vec<f64>>> = pairs
            .iter()
            .map(|(g, r)| {
                g.band_energy_by_block
                    .iter()
                    .zip(&r.band_energy_by_block)
                    .map(|(g, r)| g.iter().zip(r).map(|(g, r)| g / r).collect())
                    .collect()
            })
            .filter(|b: &Vec<Vec<f64>>| !b.is_empty())
            .collect();
        let n_blocks = blocks.iter().map(Vec::len).min().unwrap_or(0);
        let by_block = (0..n_blocks)
            .map(|b| stats_of(&blocks.iter().map(|s| s[b].clone()).collect::<Vec<_>>()))
            .collect();
        let training_pairs: Vec<(&MotionStats, &MotionStats)> = motions
            .iter()
            .filter_map(|m| m.body.as_ref()?.joints.as_ref())
            .filter_map(|j| Some((j.training.as_ref()?, &j.reference)))
            .collect();
        let bodies: Vec<&BodyRecord> = motions.iter().filter_map(|m| m.body.as_ref()).collect();
        // A figure over the runs' bodies (`None` where a file written before it lacks it).
        let body = |f: &dyn Fn(&BodyStats) -> Option<f64>| Compared {
            sample: Stat::of(bodies.iter().filter_map(|b| b.of(kind).and_then(f)).collect()),
            reference: Stat::of(bodies.iter().filter_map(|b| f(&b.reference)).collect()),
            training: Stat::of(bodies.iter().filter_map(|b| b.training.as_ref().and_then(f)).collect()),
        };
        Movement {
            body: BodyCompared {
                lean_mean: body(&|b| Some(b.lean_mean)),
                fallen_share: body(&|b| Some(b.fallen_share)),
                below_floor_share: body(&|b| Some(b.below_floor_share)),
                foot_slide: body(&|b| Some(b.foot_slide)),
                still_share: body(&|b| Some(b.still_share)),
                odd_bend_share: body(&|b| Some(b.odd_bend_share)),
                odd_bends_by_joint: by_joint(
                    bodies.iter().filter_map(|b| b.of(kind)?.odd_bends_by_joint.as_ref()),
                ),
                jitter: body(&|b| Some(b.jitter)),
                arm_jitter: body(&|b| b.arm_jitter),
                leg_jitter: body(&|b| b.leg_jitter),
            },
            speed_ratio: model_space.speed,
            variance_ratio: model_space.variance,
            band_energy_ratio: model_space.band_energy,
            block: motions.iter().find_map(|m| m.reference.as_ref().map(|r| r.block)),
            band_energy_by_block_ratio: by_block,
            joints: Ratios::of(&joint_pairs),
            joints_training: Ratios::of(&training_pairs),
        }
    }
}

/// Both kinds of generated frames of one sample length.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Kinds {
    /// The means of every frame's Gaussian.
    pub means: Movement,
    /// The ancestral draws.
    pub draws: Movement,
}

impl Kinds {
    fn of(motions: &[&MotionRecord]) -> Kinds {
        Kinds {
            means: Movement::of(motions, MotionKind::Means),
            draws: Movement::of(motions, MotionKind::Draws),
        }
    }
}

/// The sample lengths an experiment measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Length {
    /// `samples/`: the experiment's sample length.
    Medium,
    /// `samples_long/`: long samples, whole.
    Long,
    /// The long samples' last frames.
    LongTail,
    /// `samples_short/`: the training windows' length.
    Short,
}

/// Generated frames at every sample length.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Generation {
    /// `samples/`.
    pub medium: Kinds,
    /// `samples_long/`, whole.
    pub long: Kinds,
    /// `samples_long/`, their last frames.
    pub long_tail: Kinds,
    /// `samples_short/`.
    pub short: Kinds,
}

impl Generation {
    /// One length's.
    pub fn at(&self, length: Length) -> &Kinds {
        match length {
            Length::Medium => &self.medium,
            Length::Long => &self.long,
            Length::LongTail => &self.long_tail,
            Length::Short => &self.short,
        }
    }
}

/// The test likelihoods over seeds.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct TestStats {
    /// Sequence ELBO (Eq. 4), nats per frame-dimension.
    pub sequence_elbo: Option<Stat>,
    /// The IWAE bound.
    pub iwae: Option<Stat>,
    /// Band ELBO.
    pub band_elbo: Option<Stat>,
    /// KL per band, nats per window.
    pub band_kl: Vec<Stat>,
    /// Active latent units per band.
    pub active_units: Vec<Stat>,
    /// Latent units per band.
    pub latent_units: Option<usize>,
    /// The per-dimension Gaussian baseline.
    pub gaussian_baseline: Option<Stat>,
}

/// The CMU protocol's errors of the mean and best continuations.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct PredictionStats {
    /// Continuations per window.
    pub samples: Option<usize>,
    /// Of their mean.
    pub mean: Prediction,
    /// Of the best one per window.
    pub best: Prediction,
}

/// Diversity and accuracy of the continuations, averaged over actions, over seeds.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct StochasticStats {
    /// APD.
    pub apd: Option<Stat>,
    /// ADE.
    pub ade: Option<Stat>,
    /// FDE.
    pub fde: Option<Stat>,
    /// MMADE.
    pub mmade: Option<Stat>,
    /// MMFDE.
    pub mmfde: Option<Stat>,
    /// Pseudo ground truths per window.
    pub pseudo_per_window: Option<Stat>,
}

/// Every metric of one model x band count over its seeds.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Row {
    /// The model.
    pub model: ModelKind,
    /// Band count.
    pub bands: usize,
    /// The seeds.
    pub seeds: Vec<u64>,
    /// The runs' ids.
    pub runs: Vec<String>,
    /// Test likelihoods.
    pub test: TestStats,
    /// Prediction errors.
    pub prediction: PredictionStats,
    /// NPSS of the mean prediction, averaged over actions.
    pub npss: Option<Stat>,
    /// MPJPE of the mean prediction.
    pub mpjpe: Prediction,
    /// Diversity and accuracy of the continuations.
    pub stochastic: StochasticStats,
    /// Unconditional samples.
    pub generation: Generation,
    /// Training wall time, seconds.
    pub train_seconds: Option<Stat>,
}

impl Row {
    /// `model k=K`.
    pub fn name(&self) -> String {
        format!("{} k={}", self.model, self.bands)
    }

    /// The frames its samples are judged by at `length`: the draws for the VRNN and STORN (what they fed
    /// back), the means for the latent ODE (its draws add independent noise to every frame).
    pub fn judged(&self, length: Length) -> &Movement {
        let k = self.generation.at(length);
        if self.model.feeds_back_draws() { &k.draws } else { &k.means }
    }

    fn of(model: ModelKind, bands: usize, runs: &[&RunFiles]) -> Row {
        let evals: Vec<_> = runs.iter().filter_map(|r| r.eval.as_ref()).collect();
        let test = |f: fn(&mosyn_train::EvalReport) -> Option<f64>| {
            Stat::of(evals.iter().filter_map(|e| f(&e.test)).collect())
        };
        let benches: Vec<&BenchmarkRecord> = runs.iter().filter_map(|r| r.benchmark.as_ref()).collect();
        let mean_pred: Vec<_> = benches.iter().map(|b| b.errors_of(Method::is_mean)).collect();
        let best_pred: Vec<_> = benches.iter().map(|b| b.errors_of(Method::is_best)).collect();
        // Per seed, the mean over actions of one number of each action.
        let over_actions = |f: &dyn Fn(&BenchmarkRecord) -> Vec<f64>| -> Option<Stat> {
            Stat::of(
                benches
                    .iter()
                    .filter_map(|b| {
                        let v = f(b);
                        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
                    })
                    .collect(),
            )
        };
        let stochastic = |f: fn(&mosyn_eval::stochastic::Stochastic) -> f64| {
            over_actions(&|b: &BenchmarkRecord| b.stochastic.values().map(f).collect())
        };
        let multimodal = |f: fn(&crate::records::Multimodal) -> f64| {
            over_actions(&|b: &BenchmarkRecord| b.multimodal.values().map(f).collect())
        };
        let motions = |f: fn(&RunFiles) -> Option<&MotionRecord>| -> Vec<&MotionRecord> {
            runs.iter().filter_map(|r| f(r)).collect()
        };
        let long = motions(|r| r.motion_long.as_ref());
        let long_tail: Vec<&MotionRecord> = long.iter().filter_map(|m| m.tail.as_deref()).collect();
        let extras: Vec<_> = benches.iter().map(|b| b.npss_mpjpe_of(Method::is_mean)).collect();
        let npss: Vec<f64> = extras
            .iter()
            .filter(|e| !e.is_empty())
            .map(|e| e.values().map(|x| x.npss).sum::<f64>() / e.len() as f64)
            .collect();
        let mpjpe: Vec<BTreeMap<String, Vec<f64>>> =
            extras.iter().map(|e| e.iter().map(|(a, x)| (a.clone(), x.mpjpe.clone())).collect()).collect();
        Row {
            model,
            bands,
            seeds: runs.iter().map(|r| r.seed).collect(),
            runs: runs.iter().map(|r| r.id.clone()).collect(),
            test: TestStats {
                sequence_elbo: test(|t| Some(t.sequence_elbo)),
                iwae: test(|t| t.iwae),
                band_elbo: test(|t| Some(t.band_elbo)),
                band_kl: stats_of(&evals.iter().map(|e| e.test.band_kl.clone()).collect::<Vec<_>>()),
                active_units: stats_of(
                    &evals
                        .iter()
                        .map(|e| e.test.active_units.iter().flatten().map(|&u| u as f64).collect::<Vec<_>>())
                        .collect::<Vec<_>>(),
                ),
                latent_units: evals.iter().find_map(|e| e.test.latent_units),
                gaussian_baseline: Stat::of(evals.iter().filter_map(|e| e.gaussian_baseline).collect()),
            },
            prediction: PredictionStats {
                samples: benches.first().and_then(|b| b.samples()),
                mean: Prediction::of(&mean_pred),
                best: Prediction::of(&best_pred),
            },
            npss: Stat::of(npss),
            mpjpe: Prediction::of(&mpjpe),
            stochastic: StochasticStats {
                apd: stochastic(|s| s.apd),
                ade: stochastic(|s| s.ade),
                fde: stochastic(|s| s.fde),
                mmade: multimodal(|m| m.mmade),
                mmfde: multimodal(|m| m.mmfde),
                pseudo_per_window: multimodal(|m| m.pseudo_per_window),
            },
            generation: Generation {
                medium: Kinds::of(&motions(|r| r.motion.as_ref())),
                long: Kinds::of(&long),
                long_tail: Kinds::of(&long_tail),
                short: Kinds::of(&motions(|r| r.motion_short.as_ref())),
            },
            train_seconds: Stat::of(runs.iter().filter_map(|r| Some(r.summary.as_ref()?.seconds)).collect()),
        }
    }
}

/// The linear reference predictor's scores (`mosyn_eval::linear`), from the first run's benchmark.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LinearBaseline {
    /// Its lags.
    pub lags: usize,
    /// Its errors.
    pub errors: Prediction,
    /// Its NPSS, averaged over actions.
    pub npss: Option<f64>,
    /// Its MPJPE.
    pub mpjpe: Prediction,
}

/// A baseline's errors, NPSS averaged over actions and MPJPE in `b`, the first method `pick` accepts.
fn baseline_of(
    b: &BenchmarkRecord,
    pick: impl Fn(Method) -> bool + Copy,
) -> (Prediction, Option<f64>, Prediction) {
    let extras = b.npss_mpjpe_of(pick);
    let npss =
        (!extras.is_empty()).then(|| extras.values().map(|x| x.npss).sum::<f64>() / extras.len() as f64);
    let mpjpe = Prediction::of(&[extras.iter().map(|(a, x)| (a.clone(), x.mpjpe.clone())).collect()]);
    (Prediction::of(&[b.errors_of(pick)]), npss, mpjpe)
}

/// The results of an experiment.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Results {
    /// The experiment's record.
    pub experiment: ExperimentRecord,
    /// The data checksums the runs' configs name.
    pub data_checksums: BTreeSet<String>,
    /// What the models model: the rotation representation, the root frame and the floor of each run's dataset.
    pub model_spaces: BTreeSet<String>,
    /// The models whose runs also trained on the training takes' mirror images (`mosyn train --mirror`).
    pub mirrored: BTreeSet<String>,
    /// How the runs' training takes were cut and what their recurrent decoders' means start from, each once: a
    /// model's name, its training takes' cut at root jumps, and its autoregression or learned carry
    /// (docs/training.md), e.g. `vrnn: training takes cut at root jumps over 1000 deg/s, autoregression 8, level
    /// bound 3`.
    #[serde(skip_serializing_if = "BTreeSet::is_empty")]
    pub options: BTreeSet<String>,
    /// The models (by name) some of whose runs' base band starts from a fitted autoregression, which the carry
    /// limit does not touch.
    #[serde(skip_serializing_if = "BTreeSet::is_empty")]
    pub autoregressive: BTreeSet<String>,
    /// The reported horizons' indices into the per-frame errors.
    pub reported_frames: Vec<usize>,
    /// Their labels, milliseconds.
    pub reported_ms: Vec<u32>,
    /// The benchmark's protocol.
    pub protocol: Option<Protocol>,
    /// Actions without a test file.
    pub absent_actions: Vec<String>,
    /// The pseudo ground truths' threshold.
    pub mm_threshold: Option<f64>,
    /// The recurrent models' carry limit while generating, as the first recurrent run's samples recorded it.
    pub carry_limit: Option<f64>,
    /// Whether the banded recurrent runs generated with their texture bands at their means.
    pub texture_means: bool,
    /// The burn-in of the recurrent runs' samples (frames drawn and dropped first), as the first recurrent
    /// run's samples recorded it (0: none, or records from before it).
    pub burn_in: usize,
    /// The frame of the test takes every run's sample records measured from (`None` for records written
    /// before it was recorded, measured from frame 0), each value once.
    pub reference_from: Vec<Option<usize>>,
    /// The models (by name, each once) some of whose runs' samples drew their latents from the training
    /// windows' aggregate posterior (`mosyn sample --latents aggregate`) instead of the prior.
    pub aggregate_latents: Vec<String>,
    /// Zero velocity's errors.
    pub zero_velocity: Option<Prediction>,
    /// Zero velocity's NPSS, averaged over actions.
    pub zero_velocity_npss: Option<f64>,
    /// Zero velocity's MPJPE.
    pub zero_velocity_mpjpe: Option<Prediction>,
    /// The linear reference's (`mosyn benchmark`'s `linear AR(P)`; `None` for benchmarks without it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub linear: Option<LinearBaseline>,
    /// One row per model x band count (by model name, then band count).
    pub rows: Vec<Row>,
}

/// The results of an experiment: its record, the zero-velocity errors, one row per model x band count. Fails,
/// naming what is missing, when a run lacks its evaluation, benchmark or summary, or a headline number of a
/// seed.
pub fn results(exp: &ExperimentRecord, runs: &[RunFiles]) -> Result<Results> {
    let mut missing = Vec::new();
    for r in runs {
        for (name, there) in [
            ("eval.json", r.eval.is_some()),
            ("benchmark.json", r.benchmark.is_some()),
            ("summary.json", r.summary.is_some()),
        ] {
            if !there {
                missing.push(format!("{}/{name}", r.dir.display()));
            }
        }
    }
    if !missing.is_empty() {
        bail!("the experiment is incomplete; missing: {}", missing.join(", "));
    }
    let mut groups: BTreeMap<(&str, usize), (ModelKind, Vec<&RunFiles>)> = BTreeMap::new();
    for r in runs {
        groups.entry((r.model.name(), r.bands)).or_insert_with(|| (r.model, Vec::new())).1.push(r);
    }
    let rows: Vec<Row> = groups.iter().map(|((_, k), (m, rs))| Row::of(*m, *k, rs)).collect();
    let first = runs.first().and_then(|r| r.benchmark.as_ref());
    let zv = first.map(|b| baseline_of(b, |m| m == Method::ZeroVelocity));
    let linear = first.and_then(|b| {
        let lags = b.errors.values().flat_map(|m| m.keys()).find_map(|k| match Method::parse(k) {
            Some(Method::Linear { lags }) => Some(lags),
            _ => None,
        })?;
        let (errors, npss, mpjpe) = baseline_of(b, |m| matches!(m, Method::Linear { .. }));
        Some(LinearBaseline { lags, errors, npss, mpjpe })
    });
    let res = Results {
        experiment: exp.clone(),
        data_checksums: runs.iter().filter_map(|r| Some(r.config.as_ref()?.data_checksum.clone())).collect(),
        model_spaces: runs
            .iter()
            .filter_map(|r| {
                let d = &r.config.as_ref()?.dataset;
                Some(
                    match d.root {
                        mosyn_data::RootFrame::World => format!("{}, root frame world", d.representation),
                        root => format!(
                            "{}, root frame {root}, floor {}{}",
                            d.representation,
                            d.floor,
                            if d.compand_steps { ", steps companded" } else { "" }
                        ),
                    } + if d.hinge_angles { ", hinge angles" } else { "" },
                )
            })
            .collect(),
        mirrored: runs
            .iter()
            .filter(|r| r.config.as_ref().is_some_and(|c| c.dataset.mirror))
            .map(|r| r.model.name().to_string())
            .collect(),
        options: runs
            .iter()
            .filter_map(|r| {
                let c = r.config.as_ref()?;
                let m = c.model_config.to_json();
                let field = |k: &str| m.get(k).and_then(serde_json::Value::as_f64).filter(|v| *v > 0.0);
                let mut parts = Vec::new();
                if let Some(deg) = c.dataset.cut_root_jumps {
                    parts.push(format!("training takes cut at root jumps over {deg} deg/s"));
                }
                if let Some(p) = field("autoregression") {
                    parts.push(format!("autoregression {p}"));
                }
                if let (Some(q), Some(_)) = (field("innovation_lags"), field("autoregression")) {
                    parts.push(format!("its innovations' autoregression {q} (with bands)"));
                }
                if let Some(l) = field("level_bound") {
                    parts.push(format!("level bound {l}"));
                }
                if let Some(l) = field("level") {
                    parts.push(format!("level {l} (the earlier form)"));
                }
                if m.get("noise_correlation").and_then(serde_json::Value::as_bool) == Some(true) {
                    parts.push("the base band's noise correlated across its channels".into());
                }
                if m.get("variance_cap").and_then(serde_json::Value::as_bool) == Some(true) {
                    parts
                        .push("draws at most as variable as the heads make an average training frame".into());
                }
                let carried = m.get("carry").and_then(serde_json::Value::as_bool) == Some(true);
                if r.model.feeds_back_draws() && field("autoregression").is_none() && carried {
                    parts.push("learned carry".into());
                }
                (!parts.is_empty()).then(|| format!("{}: {}", r.model.name(), parts.join(", ")))
            })
            .collect(),
        autoregressive: runs
            .iter()
            .filter(|r| {
                let m = r.config.as_ref().map(|c| c.model_config.to_json());
                m.and_then(|m| m.get("autoregression")?.as_f64()).is_some_and(|p| p > 0.0)
            })
            .map(|r| r.model.name().to_string())
            .collect(),
        reported_frames: first.map(|b| b.reported_frames.clone()).unwrap_or_default(),
        reported_ms: first.map(|b| b.reported_ms.clone()).unwrap_or_default(),
        protocol: first.map(|b| b.protocol.clone()),
        absent_actions: first.map(|b| b.absent.clone()).unwrap_or_default(),
        mm_threshold: first.map(|b| b.mm_threshold),
        carry_limit: runs
            .iter()
            .filter(|r| r.model.feeds_back_draws())
            .find_map(|r| r.motion.as_ref()?.carry_limit),
        texture_means: runs.iter().any(|r| r.motion.as_ref().is_some_and(|m| m.texture_means)),
        burn_in: runs
            .iter()
            .filter(|r| r.model.feeds_back_draws())
            .find_map(|r| r.motion.as_ref().map(|m| m.burn_in))
            .unwrap_or(0),
        reference_from: runs
            .iter()
            .filter_map(|r| Some(r.motion.as_ref()?.reference_from))
            .collect::<BTreeSet<_>>()
            .into_iter()
            .collect(),
        aggregate_latents: runs
            .iter()
            .filter(|r| r.motion.as_ref().is_some_and(|m| m.latents.as_deref() == Some("aggregate")))
            .map(|r| r.model.name().to_string())
            .collect::<BTreeSet<_>>()
            .into_iter()
            .collect(),
        zero_velocity: zv.as_ref().map(|z| z.0.clone()),
        zero_velocity_npss: zv.as_ref().and_then(|z| z.1),
        zero_velocity_mpjpe: zv.map(|z| z.2),
        linear,
        rows,
    };
    // Every headline number must be there for every seed.
    let mut bad = Vec::new();
    for (r, (_, rs)) in res.rows.iter().zip(groups.values()) {
        let n = rs.len();
        for (key, s) in [
            ("test.sequence_elbo", &r.test.sequence_elbo),
            ("test.band_elbo", &r.test.band_elbo),
            ("stochastic.apd", &r.stochastic.apd),
            ("stochastic.ade", &r.stochastic.ade),
            ("stochastic.fde", &r.stochastic.fde),
            ("npss", &r.npss),
        ] {
            let got = s.as_ref().map_or(0, |s| s.values.len());
            if got != n {
                bad.push(format!("{} with {} bands: {key} has {got} of {n} values", r.model, r.bands));
            }
        }
        for (key, p) in [
            ("prediction.mean", &r.prediction.mean),
            ("prediction.best", &r.prediction.best),
            ("mpjpe", &r.mpjpe),
        ] {
            if p.average.is_empty() {
                bad.push(format!("{} with {} bands: no {key} average", r.model, r.bands));
            }
        }
        let non_finite = [&r.test.sequence_elbo, &r.test.band_elbo, &r.test.iwae, &r.npss]
            .into_iter()
            .flatten()
            .chain(r.prediction.mean.average.iter())
            .any(|s| s.values.iter().any(|v| !v.is_finite()));
        if non_finite {
            bad.push(format!("{} with {} bands: a headline number is not finite", r.model, r.bands));
        }
    }
    if !bad.is_empty() {
        bail!("results not finite or missing: {}", bad.join("; "));
    }
    Ok(res)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn averages_over_actions_then_seeds() {
        let seed =
            |a: f64| BTreeMap::from([("a".to_string(), vec![a, 1.0]), ("b".to_string(), vec![3.0, 1.0])]);
        let p = Prediction::of(&[seed(1.0), seed(3.0)]);
        assert_eq!(p.average[0].values, [2.0, 3.0]);
        assert_eq!(p.actions["a"][0].mean, 2.0);
    }
}
