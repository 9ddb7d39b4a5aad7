//! `report.md` from an experiment's results: tables per metric (zero velocity, then every model x band count,
//! mean ± std over seeds), observations computed from the numbers, figures, and the exact commands with their
//! wall times.

use std::fmt::Write as _;

use super::results::{Length, Movement, Results, Row};
use super::stat::{Stat, show};

/// The reported horizons' indices into the 25 per-frame errors, and their labels in ms.
fn horizons(res: &Results) -> (&[usize], &[u32]) {
    (&res.reported_frames, &res.reported_ms)
}

/// A table of errors at the reported horizons: the baselines' (each a label and its errors), then every row's that
/// `pick` gives.
fn error_table(
    out: &mut String,
    res: &Results,
    pick: impl Fn(&Row) -> Option<&Vec<Stat>>,
    baselines: &[(String, Option<&Vec<Stat>>)],
) {
    let (frames, ms) = horizons(res);
    let head: Vec<String> = ms.iter().map(|m| format!("{m} ms")).collect();
    let _ = writeln!(out, "| method | {} |", head.join(" | "));
    let _ = writeln!(out, "|---|{}", "---:|".repeat(ms.len()));
    let line = |label: String, e: &[Stat]| -> String {
        let cells: Vec<String> = frames.iter().map(|&f| show(e.get(f), 3)).collect();
        format!("| {label} | {} |", cells.join(" | "))
    };
    for (label, e) in baselines {
        if let Some(e) = e {
            let _ = writeln!(out, "{}", line(label.clone(), e));
        }
    }
    for row in &res.rows {
        if let Some(e) = pick(row) {
            let _ = writeln!(out, "{}", line(row.name(), e));
        }
    }
    out.push('\n');
}

/// The linear reference's label in the tables.
fn linear_label(lags: usize) -> String {
    format!("linear reference AR({lags})")
}

/// A row's averaged mean-prediction error at reported horizon index `frame`.
fn avg_stat(row: &Row, frame: usize) -> Option<&Stat> {
    row.prediction.mean.average.get(frame)
}

/// `y ± s vs x ± s`.
fn pair(y: &Stat, x: &Stat) -> String {
    format!("{:.3} ± {:.3} vs {:.3} ± {:.3}", y.mean, y.std, x.mean, x.std)
}

/// Whether `y` differs from `x` beyond the larger of their seeds' spreads, and which way.
fn against(y: &Stat, x: &Stat, higher_is_better: bool) -> String {
    let d = y.mean - x.mean;
    if d.abs() <= x.std.max(y.std) {
        "within the seeds' spread".to_string()
    } else if (d > 0.0) == higher_is_better {
        format!("better by {:.3}", d.abs())
    } else {
        format!("worse by {:.3}", d.abs())
    }
}

/// Observations computed from the numbers: what beat what, and what did not.
fn observations(res: &Results) -> Vec<String> {
    let rows = &res.rows;
    let mut obs = Vec::new();
    let elbo = |r: &Row| r.test.sequence_elbo.clone();
    if let Some(best) = rows.iter().filter(|r| elbo(r).is_some()).max_by(|a, b| {
        elbo(a).map(|s| s.mean).unwrap_or(f64::MIN).total_cmp(&elbo(b).map(|s| s.mean).unwrap_or(f64::MIN))
    }) {
        let base = best.test.gaussian_baseline.as_ref().map_or(String::new(), |g| {
            format!(" (the per-dimension Gaussian of the training frames scores {:.3})", g.mean)
        });
        obs.push(format!(
            "Highest test sequence ELBO: {} ({} nats per frame-dimension){base}.",
            best.name(),
            show(best.test.sequence_elbo.as_ref(), 3)
        ));
    }
    // Bands or not, per model.
    let (frames, ms) = horizons(res);
    let mut models: Vec<_> = rows.iter().map(|r| r.model).collect();
    models.dedup();
    for m in models {
        let of = |k: usize| rows.iter().find(|r| r.model == m && r.bands == k);
        let mut ks: Vec<usize> = rows.iter().filter(|r| r.model == m).map(|r| r.bands).collect();
        ks.sort_unstable();
        let (Some(&lo), Some(&hi)) = (ks.first(), ks.last()) else { continue };
        if lo == hi {
            continue;
        }
        let (Some(a), Some(b)) = (of(lo), of(hi)) else { continue };
        let mut parts = Vec::new();
        if let (Some(x), Some(y)) = (elbo(a), elbo(b)) {
            parts.push(format!("sequence ELBO {} ({})", pair(&y, &x), against(&y, &x, true)));
        }
        for (&f, &t) in frames.iter().zip(ms) {
            if let (Some(x), Some(y)) = (avg_stat(a, f), avg_stat(b, f)) {
                parts.push(format!("error at {t} ms {} ({})", pair(y, x), against(y, x, false)));
            }
        }
        // Samples: limbs bent past the data (lower is better) and the base band's energy (nearer 1 is better),
        // at 128 frames and at the end of the long samples.
        for (length, label) in
            [(Length::Medium, "128-frame samples"), (Length::LongTail, "the long samples' last frames")]
        {
            let (ga, gb) = (a.judged(length), b.judged(length));
            if let (Some(x), Some(y)) = (&ga.body.odd_bend_share.sample, &gb.body.odd_bend_share.sample) {
                let (x, y) = (x.percent(), y.percent());
                parts.push(format!("odd bends in {label} {}% ({})", pair(&y, &x), against(&y, &x, false)));
            }
            if let (Some(x), Some(y)) = (ga.band_energy_ratio.first(), gb.band_energy_ratio.first()) {
                let nearer = if (y.mean.ln().abs() - x.mean.ln().abs()).abs() < 0.05 {
                    "as near the data"
                } else if y.mean.ln().abs() < x.mean.ln().abs() {
                    "nearer the data with bands"
                } else {
                    "nearer the data without"
                };
                parts.push(format!("base-band energy of {label} {}x ({nearer})", pair(y, x)));
            }
        }
        obs.push(format!("{} with {hi} bands against {lo}: {}.", m.label(), parts.join("; ")));
    }
    // Against zero velocity: better only where the mean over seeds plus its spread is below it.
    let zv = res.zero_velocity.as_ref().map(|z| &z.average[..]).unwrap_or_default();
    for (&f, &t) in frames.iter().zip(ms) {
        let Some(z) = zv.get(f).map(|s| s.mean) else { continue };
        let (mut beat, mut near) = (Vec::new(), Vec::new());
        for r in rows {
            let Some(e) = avg_stat(r, f) else { continue };
            let text = format!("{} ({:.3} ± {:.3})", r.name(), e.mean, e.std);
            if e.mean + e.std < z {
                beat.push(text);
            } else if e.mean - e.std < z {
                near.push(text);
            }
        }
        let near = if near.is_empty() {
            String::new()
        } else {
            format!("; within the seeds' spread of it: {}", near.join(", "))
        };
        obs.push(if beat.is_empty() {
            format!("At {t} ms no model's mean prediction beats zero velocity ({z:.3}) beyond the seeds' spread{near}.")
        } else {
            format!("At {t} ms zero velocity scores {z:.3}; better beyond the seeds' spread: {}{near}.", beat.join(", "))
        });
    }
    // Against the linear reference: which rows are better beyond their seeds' spread, at which horizons.
    if let Some(l) = &res.linear {
        let (mut scores, mut better) = (Vec::new(), Vec::new());
        for (&f, &t) in frames.iter().zip(ms) {
            let Some(z) = l.errors.average.get(f).map(|s| s.mean) else { continue };
            scores.push(format!("{z:.3} at {t} ms"));
            let beat: Vec<String> = rows
                .iter()
                .filter_map(|r| {
                    avg_stat(r, f)
                        .filter(|e| e.mean + e.std < z)
                        .map(|e| format!("{} ({:.3})", r.name(), e.mean))
                })
                .collect();
            if !beat.is_empty() {
                better.push(format!("at {t} ms {}", beat.join(", ")));
            }
        }
        obs.push(format!(
            "The {} scores {}; {}.",
            linear_label(l.lags),
            scores.join(", "),
            if better.is_empty() {
                "no model's mean prediction beats it beyond the seeds' spread at any horizon".to_string()
            } else {
                format!("better beyond the seeds' spread: {}", better.join("; "))
            }
        ));
    }
    // Generation: for the VRNN and STORN the frames they fed back (their draws), for the latent ODE its means
    // (its draws add independent noise to every frame).
    for (length, what) in [
        (Length::Medium, "samples"),
        (Length::Long, "long samples"),
        (Length::LongTail, "the long samples' last frames"),
        (Length::Short, "samples at the training windows' length"),
    ] {
        let (mut like, mut unlike) = (Vec::new(), Vec::new());
        for r in rows {
            let Some(v) = verdict(r.judged(length)) else { continue };
            let text = format!("{} ({})", r.name(), v.1);
            if v.0 { like.push(text) } else { unlike.push(text) }
        }
        if !like.is_empty() {
            obs.push(format!(
                "Like the data ({what}: upright, limbs within the training data's bends, feet on the floor and \
                 planted feet still, no more trembling than twice the data's, and the joints' speed, variance and \
                 every band's energy within 2x of the test windows): {}.",
                like.join("; ")
            ));
        }
        if !unlike.is_empty() {
            obs.push(format!("Unlike the data somewhere ({what}): {}.", unlike.join("; ")));
        }
    }
    obs
}

/// Whether generated frames `g` are like the data, and the figures that say so: the lean within 2x of the
/// test windows' mean lean; at most 2x their share of frames past 45 degrees, of frames with a limb bent past
/// the training data's range, of frames with a foot through the floor and of still frames (or under 5% of
/// frames); planted feet sliding at most 2x as fast as theirs; jitter at most 2x theirs; speed, variance and
/// every band's energy of the joints' positions within 2x (of the model space for runs measured before the
/// joints were).
fn verdict(g: &Movement) -> Option<(bool, String)> {
    let (msp, mva) = (g.speed_ratio.as_ref()?, g.variance_ratio.as_ref()?);
    let model_energy: Vec<f64> = g.band_energy_ratio.iter().map(|s| s.mean).collect();
    let joints = match (g.joints.speed.as_ref(), g.joints.variance.as_ref()) {
        (Some(sp), Some(va)) => {
            Some((sp, va, g.joints.band_energy.iter().map(|s| s.mean).collect::<Vec<f64>>()))
        }
        _ => None,
    };
    let (sp, va, e) = joints.clone().unwrap_or((msp, mva, model_energy.clone()));
    let energies = |e: &[f64]| e.iter().map(|x| format!("{x:.2}x")).collect::<Vec<_>>().join(" / ");
    let movement = match joints {
        Some(_) => format!(
            "the joints' speed {:.2}x, variance {:.2}x, band energy {} (model space: {:.2}x, {:.2}x, {})",
            sp.mean,
            va.mean,
            energies(&e),
            msp.mean,
            mva.mean,
            energies(&model_energy)
        ),
        None => format!("speed {:.2}x, variance {:.2}x, band energy {}", sp.mean, va.mean, energies(&e)),
    };
    let within = |x: f64| (0.5..=2.0).contains(&x);
    let b = &g.body;
    // A share of frames is like the data's when it is at most twice theirs, or under 5%.
    let share_ok = |x: f64, r: f64| x <= (2.0 * r).max(0.05);
    let lean = match (b.lean_mean.means(), b.fallen_share.means()) {
        (Some((l, lr)), Some((f, fr))) => Some((
            within(l / lr) && share_ok(f, fr),
            format!(
                "lean {l:.0} deg against {lr:.0}, {:.0}% past 45 deg against {:.0}%, ",
                100.0 * f,
                100.0 * fr
            ),
        )),
        _ => None,
    };
    let bends = b.odd_bend_share.means().map(|(o, or)| {
        (share_ok(o, or), format!("{:.0}% odd bends against {:.0}%, ", 100.0 * o, 100.0 * or))
    });
    // Feet: through the floor in at most twice the data's share of frames (or under 5%), planted feet sliding
    // at most twice as fast as the data's; frozen poses in at most twice its share of frames (or under 5%).
    let feet = match (b.below_floor_share.means(), b.foot_slide.means(), b.still_share.means()) {
        (Some((f, fr)), Some((sl, slr)), Some((st, st_ref))) => Some((
            share_ok(f, fr) && sl <= 2.0 * slr && share_ok(st, st_ref),
            format!(
                "{:.0}% of frames below the floor against {:.0}%, planted feet sliding {:.2} against {:.2} body \
                 heights/s, {:.0}% still against {:.0}%, ",
                100.0 * f,
                100.0 * fr,
                sl,
                slr,
                100.0 * st,
                100.0 * st_ref
            ),
        )),
        _ => None,
    };
    // Trembling: the joints' acceleration energy over their velocity energy at most twice the data's, the
    // whole body's and the arms' and legs' each (where the files have them).
    let limb = |c: &super::results::Compared, name: &str| {
        c.means()
            .filter(|(_, r)| *r > 0.0)
            .map(|(j, r)| (j <= 2.0 * r, format!("{name} {j:.2} against {r:.2}")))
    };
    let limbs: Vec<(bool, String)> =
        [limb(&b.arm_jitter, "arms"), limb(&b.leg_jitter, "legs")].into_iter().flatten().collect();
    let jitter = b.jitter.means().map(|(j, jr)| {
        let parts = limbs.iter().map(|l| l.1.clone()).collect::<Vec<_>>().join(", ");
        (
            j <= 2.0 * jr && limbs.iter().all(|l| l.0),
            if parts.is_empty() {
                format!("jitter {j:.2} against {jr:.2}, ")
            } else {
                format!("jitter {j:.2} against {jr:.2} ({parts}), ")
            },
        )
    });
    let body_ok = [&lean, &bends, &feet, &jitter].iter().all(|c| c.as_ref().is_none_or(|c| c.0));
    let ok = body_ok && within(sp.mean) && within(va.mean) && e.iter().all(|x| within(*x));
    Some((
        ok,
        format!(
            "{}{}{}{}{movement}",
            lean.map_or(String::new(), |l| l.1),
            bends.map_or(String::new(), |b| b.1),
            feet.map_or(String::new(), |f| f.1),
            jitter.map_or(String::new(), |j| j.1),
        ),
    ))
}

/// The sample lengths the per-length tables list, each with its label: the experiment's length, the long samples
/// whole and their last frames, then the training windows' length.
fn sample_lengths(s: &mosyn_experiment::Settings) -> [(Length, String); 4] {
    [
        (Length::Medium, format!("{}", s.gen_frames)),
        (Length::Long, format!("{}", s.gen_long_frames)),
        (Length::LongTail, format!("last {} of {}", s.gen_tail_frames, s.gen_long_frames)),
        (Length::Short, format!("{}", s.gen_short_frames)),
    ]
}

/// What a viewer sees of the samples, for every row and sample length: the lean, falls, feet through the floor
/// or sliding, stillness; the samples' figure against the test windows'.
fn body_table(out: &mut String, res: &Results) {
    let (rows, s) = (&res.rows, &res.experiment.settings);
    if !rows.iter().any(|r| r.generation.medium.draws.body.lean_mean.sample.is_some()) {
        return;
    }
    let _ = writeln!(
        out,
        "What a viewer sees, from the joints' world positions (forward kinematics of the written poses): the mean \
         angle of the root-to-head axis from the vertical, the share of frames leaning past 45 degrees, of frames \
         whose lowest foot point is 5% of the body's height or more below the floor (the test windows' median \
         lowest point), the planted feet's horizontal speed (body heights per second), the share of still \
         frames and of frames with a limb bent 10 degrees or more past any bend of that joint in the training \
         takes (the angle between a joint's bone and its parent's), and the jitter (the root-relative joints' \
         acceleration energy over their velocity energy: 2 for steps that are white noise), of the whole body and of \
         the arms' and the legs' joints alone. Each cell is the samples' value / the test windows' / the training windows' (the \
         takes the runs learned from, measured alike: what a model that moved like its data would read); the \
         VRNN and STORN by their draws (the frames they fed back), the latent ODE by its means.\n"
    );
    let _ = writeln!(
        out,
        "| model | frames | lean (deg) | past 45 deg | below the floor | foot slide | still | odd bends | jitter | arms' jitter | legs' jitter |"
    );
    let _ = writeln!(out, "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    let lengths = sample_lengths(s);
    for r in rows {
        for (length, frames) in &lengths[..3] {
            let b = &r.judged(*length).body;
            if b.lean_mean.sample.is_none() {
                continue;
            }
            let pair = |c: &super::results::Compared, pct: bool| {
                let f = |v: &Option<Stat>| {
                    v.as_ref().map_or("—".to_string(), |x| {
                        if pct { format!("{:.1}%", 100.0 * x.mean) } else { format!("{:.2}", x.mean) }
                    })
                };
                match &c.training {
                    Some(_) => format!("{} / {} / {}", f(&c.sample), f(&c.reference), f(&c.training)),
                    None => format!("{} / {}", f(&c.sample), f(&c.reference)),
                }
            };
            let _ = writeln!(
                out,
                "| {} | {frames} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                r.name(),
                pair(&b.lean_mean, false),
                pair(&b.fallen_share, true),
                pair(&b.below_floor_share, true),
                pair(&b.foot_slide, false),
                pair(&b.still_share, true),
                pair(&b.odd_bend_share, true),
                pair(&b.jitter, false),
                pair(&b.arm_jitter, false),
                pair(&b.leg_jitter, false)
            );
        }
    }
    out.push('\n');
    odd_bends_by_joint(out, rows);
}

/// Where the odd bends of the judged 128-frame samples are: for every row whose files name them, the joints
/// bent past the training takes' range in at least 0.1% of frames, the most first.
fn odd_bends_by_joint(out: &mut String, rows: &[Row]) {
    let lines: Vec<String> = rows
        .iter()
        .filter_map(|r| {
            let by = &r.judged(Length::Medium).body.odd_bends_by_joint;
            if by.is_empty() {
                return None;
            }
            let mut joints: Vec<(&String, f64)> =
                by.iter().map(|(j, s)| (j, s.mean)).filter(|(_, m)| *m >= 0.001).collect();
            joints.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(b.0)));
            let shown: Vec<String> = joints.iter().map(|(j, m)| format!("{j} {:.1}%", 100.0 * m)).collect();
            Some(format!(
                "- {}: {}",
                r.name(),
                if shown.is_empty() { "none".into() } else { shown.join(", ") }
            ))
        })
        .collect();
    if lines.is_empty() {
        return;
    }
    let _ = writeln!(
        out,
        "Where the odd bends are (128 frames, mean over seeds): the joints whose bend passes the training takes' \
         range by 10 degrees, each named by the joint the bend is at (an upper arm raised past the data's reach \
         counts at the shoulder, `humerus`; a forearm folded too far at the elbow, `radius`), with their share \
         of frames, those of 0.1% or more:\n"
    );
    for l in lines {
        let _ = writeln!(out, "{l}");
    }
    out.push('\n');
}

/// The speed, variance and band energies of the joints' root-relative positions against the test windows',
/// for every row and sample length (the judged frames): the movement a viewer sees, where the model-space
/// table weighs every normalised channel alike.
fn joints_table(out: &mut String, res: &Results) {
    let (rows, s) = (&res.rows, &res.experiment.settings);
    if !rows.iter().any(|r| r.judged(Length::Medium).joints.speed.is_some()) {
        return;
    }
    let _ = writeln!(
        out,
        "How much the body moves, from the same joint positions: the speed, variance over time and band \
         energies of every joint's position relative to the root (body heights, about each sequence's mean \
         pose), the samples' over the test windows' (the VRNN and STORN by their draws, the latent ODE by its \
         means). Here each joint counts by how far it moves, a finger by its centimetres and a leg by its \
         length; in the model-space table above every normalised channel counts alike, and most of the data's \
         frame-to-frame change there is the small joints' noise, scaled up to the big joints' size by the \
         normalisation. The last column is the same ratios of the runs' training windows (what a model that \
         moved like the data it learned from would read).\n"
    );
    let _ = writeln!(
        out,
        "| model | frames | speed | variance | band energy | training windows: speed / variance / band energy |"
    );
    let _ = writeln!(out, "|---|---|---:|---:|---|---|");
    for r in rows {
        for (length, frames) in &sample_lengths(s) {
            let j = &r.judged(*length).joints;
            if j.speed.is_none() {
                continue;
            }
            let e: Vec<String> = j.band_energy.iter().map(|v| v.show(2)).collect();
            let t = &r.judged(*length).joints_training;
            let training = match (&t.speed, &t.variance) {
                (Some(sp), Some(va)) => {
                    let e: Vec<String> = t.band_energy.iter().map(|v| format!("{:.2}", v.mean)).collect();
                    format!("{:.2} / {:.2} / {}", sp.mean, va.mean, e.join(", "))
                }
                _ => "—".to_string(),
            };
            let _ = writeln!(
                out,
                "| {} | {frames} | {} | {} | {} | {training} |",
                r.name(),
                show(j.speed.as_ref(), 2),
                show(j.variance.as_ref(), 2),
                e.join(" / ")
            );
        }
    }
    out.push('\n');
}

/// The whole report.
pub fn report(res: &Results, figures: &[(String, String)]) -> String {
    let exp = &res.experiment;
    let mut out = String::new();
    let preset = if exp.preset.is_empty() { "?" } else { &exp.preset };
    let _ = writeln!(out, "# mosyn experiment: `{preset}`\n");
    let s = &exp.settings;
    let rows = &res.rows;
    let checksums: Vec<String> = res.data_checksums.iter().map(|c| format!("`{c}`")).collect();
    let _ = writeln!(
        out,
        "{} rows (model x band count), {} runs, {} training steps each; data `{}` (checksum {}){}; git revision `{}`; {}; \
         wall time {:.0} s. Likelihoods are in nats per frame-dimension of the normalised model space (higher is \
         better); prediction errors are the CMU protocol's Euler-angle error (lower is better). `k=1` is the \
         model without decomposition. Values are mean ± sample standard deviation over seeds.\n",
        rows.len(),
        exp.runs.len(),
        s.steps,
        exp.data.as_ref().map_or("embedded fixtures/cmu".to_string(), |d| d.display().to_string()),
        checksums.join(", "),
        if res.mirrored.is_empty() {
            String::new()
        } else {
            let models = res.mirrored.iter().map(|m| format!("`{m}`")).collect::<Vec<_>>().join(", ");
            format!(" (the {models} runs trained on its training takes and their mirror images)")
        },
        if exp.git_revision.is_empty() { "?" } else { &exp.git_revision },
        match exp.slurm.as_ref().and_then(|s| s.job_id.as_deref()) {
            Some(job) => format!("as Slurm job array {job}"),
            None => format!("{} at a time", exp.jobs),
        },
        exp.wall_seconds,
    );
    if !res.options.is_empty() {
        let _ = writeln!(
            out,
            "How the runs' training takes were cut and what their recurrent decoders' means start from \
             (docs/training.md): {}.\n",
            res.options.iter().map(|o| format!("`{o}`")).collect::<Vec<_>>().join("; ")
        );
    }
    let _ = writeln!(out, "## Observations\n");
    for o in observations(res) {
        let _ = writeln!(out, "- {o}");
    }
    out.push('\n');

    let _ = writeln!(out, "## Likelihood on the test takes\n");
    if !res.model_spaces.is_empty() {
        let _ = writeln!(
            out,
            "Model space: {}. Likelihoods are comparable only within one model space: another representation, \
             root frame or floor models other numbers (docs/data.md, \"The root\").\n",
            res.model_spaces.iter().map(|s| format!("`{s}`")).collect::<Vec<_>>().join(", ")
        );
    }
    let _ = writeln!(
        out,
        "| model | sequence ELBO (Eq. 4) | IWAE({}) | band ELBO | KL per band (nats/window) | active units per band | Gaussian baseline |",
        s.iwae
    );
    let _ = writeln!(out, "|---|---:|---:|---:|---|---|---:|");
    for r in rows {
        let t = &r.test;
        let kl: Vec<String> = t.band_kl.iter().map(|v| v.show(1)).collect();
        let au: Vec<String> = t.active_units.iter().map(|v| v.show(1)).collect();
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} (of {}) | {} |",
            r.name(),
            show(t.sequence_elbo.as_ref(), 3),
            show(t.iwae.as_ref(), 3),
            show(t.band_elbo.as_ref(), 3),
            kl.join(" / "),
            au.join(" / "),
            t.latent_units.map_or("—".to_string(), |u| u.to_string()),
            show(t.gaussian_baseline.as_ref(), 3)
        );
    }
    out.push('\n');
    let _ = writeln!(
        out,
        "The band ELBO sums each band's own ELBO, so it is not comparable across band counts; the sequence ELBO \
         (the bands' Gaussians added, Eq. 4) and IWAE are.\n"
    );

    let samples =
        rows.first().and_then(|r| r.prediction.samples).map_or("—".to_string(), |n| n.to_string());
    let protocol = |f: fn(&mosyn_eval::protocol::Protocol) -> usize| {
        res.protocol.as_ref().map_or("—".to_string(), |p| f(p).to_string())
    };
    let _ = writeln!(
        out,
        "## Prediction: the CMU motion-prediction protocol\n\n{} windows per action, {} context frames, {} predicted \
         (60 frames/s; 30 frames/s models see every 2nd context frame and are interpolated). Average over the \
         actions with a test file; absent: {}.\n",
        protocol(|p| p.windows),
        protocol(|p| p.context),
        protocol(|p| p.horizon),
        res.absent_actions.join(", ")
    );
    let zv = res.zero_velocity.as_ref();
    let linear = res.linear.as_ref().map(|l| (linear_label(l.lags), &l.errors));
    let baselines = |of: &dyn Fn(&super::results::Prediction) -> Option<&Vec<Stat>>| {
        let mut b = vec![("zero velocity".to_string(), zv.and_then(of))];
        b.extend(linear.as_ref().map(|(label, e)| (label.clone(), of(e))));
        b
    };
    if let Some(l) = &res.linear {
        let _ = writeln!(
            out,
            "The {} is a least-squares autoregression of each joint value on its own last {} frames at 30 \
             frames/s, fitted to the data folder's training takes (`mosyn_eval::linear`, docs/evaluation.md): the \
             simplest predictor fitted to the data, as zero velocity is the simplest that is not.\n",
            linear_label(l.lags),
            l.lags
        );
    }
    let _ = writeln!(out, "### Mean of {samples} continuations\n");
    error_table(&mut out, res, |r| Some(&r.prediction.mean.average), &baselines(&|p| Some(&p.average)));
    let _ = writeln!(
        out,
        "### Best of {samples} continuations (per window, the one with the least mean error)\n"
    );
    error_table(&mut out, res, |r| Some(&r.prediction.best.average), &baselines(&|p| Some(&p.average)));
    let _ = writeln!(out, "### Per action, mean prediction\n");
    for a in zv.map(|z| z.actions.keys().collect::<Vec<_>>()).unwrap_or_default() {
        let _ = writeln!(out, "**{a}**\n");
        error_table(&mut out, res, |r| r.prediction.mean.actions.get(a), &baselines(&|p| p.actions.get(a)));
    }

    let _ = writeln!(
        out,
        "### NPSS and MPJPE of the mean prediction\n\nNPSS: the power-spectrum distance over the 25 predicted frames \
         (Gopalakrishnan et al.'s formula; lower is better). MPJPE: mean per-joint position error in millimetres of \
         root-relative poses after forward kinematics. Averages over actions.\n"
    );
    let (frames, ms) = horizons(res);
    let head: Vec<String> = ms.iter().map(|m| format!("MPJPE {m} ms")).collect();
    let _ = writeln!(out, "| method | NPSS | {} |", head.join(" | "));
    let _ = writeln!(out, "|---|---:|{}", "---:|".repeat(ms.len()));
    let mm = |e: &[Stat]| frames.iter().map(|&f| show(e.get(f), 1)).collect::<Vec<_>>().join(" | ");
    let _ = writeln!(
        out,
        "| zero velocity | {} | {} |",
        res.zero_velocity_npss.map_or("—".into(), |v| format!("{v:.3}")),
        mm(res.zero_velocity_mpjpe.as_ref().map(|z| &z.average[..]).unwrap_or_default())
    );
    if let Some(l) = &res.linear {
        let npss = l.npss.map_or("—".into(), |v| format!("{v:.3}"));
        let _ = writeln!(out, "| {} | {npss} | {} |", linear_label(l.lags), mm(&l.mpjpe.average));
    }
    for r in rows {
        let _ = writeln!(out, "| {} | {} | {} |", r.name(), show(r.npss.as_ref(), 3), mm(&r.mpjpe.average));
    }
    out.push('\n');

    let _ = writeln!(out, "## Diversity and accuracy of {samples} samples (average over actions)\n");
    let _ = writeln!(
        out,
        "MMADE / MMFDE: the best sample's ADE / FDE against every pseudo ground truth, the futures of the test windows \
         (all actions) whose last context frame is within {} of this window's, averaged.\n",
        res.mm_threshold.map_or("—".to_string(), |t| format!("{t:?}"))
    );
    let _ = writeln!(
        out,
        "| model | APD (higher: more diverse) | ADE | FDE | MMADE | MMFDE | pseudo ground truths per window |"
    );
    let _ = writeln!(out, "|---|---:|---:|---:|---:|---:|---:|");
    for r in rows {
        let st = &r.stochastic;
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} | {} |",
            r.name(),
            show(st.apd.as_ref(), 3),
            show(st.ade.as_ref(), 3),
            show(st.fde.as_ref(), 3),
            show(st.mmade.as_ref(), 3),
            show(st.mmfde.as_ref(), 3),
            show(st.pseudo_per_window.as_ref(), 1)
        );
    }
    out.push('\n');

    let _ = writeln!(
        out,
        "## Generation: {} unconditional samples of {} frames against the test windows\n\nRatios of the samples' \
         statistic to the test data's (1 = like the data; below 1: too still, above: too lively).\n",
        s.gen_n, s.gen_frames
    );
    let _ = writeln!(
        out,
        "Two kinds of frames: the **means** of each frame's Gaussian (the paper's \"maximum likelihood\" sequences, \
         what `mosyn sample` writes by default) and the **ancestral draws** (`--noise`: the frames the VRNN and \
         STORN fed back while generating; for the latent ODE, each frame drawn from its Gaussian).\n"
    );
    let fitted = (!res.autoregressive.is_empty()).then(|| {
        let models = res.autoregressive.iter().map(|m| format!("`{m}`")).collect::<Vec<_>>().join(", ");
        format!(
            " The {models} runs' base band starts from a fitted autoregression, which a carry limit does not touch: \
             it brakes a motion as the data do."
        )
    });
    if res.burn_in > 0 {
        let _ = writeln!(
            out,
            "The VRNN's and STORN's samples begin after {} frames drawn and dropped (`mosyn sample --burn-in`): \
             a draw from nothing starts from a frame with no past, which the fitted recursion carries for a \
             hundred frames and more, while the test windows are cut from the middle of takes.\n",
            res.burn_in
        );
    }
    if res.texture_means {
        let _ = writeln!(
            out,
            "The banded VRNN's and STORN's texture bands feed back their means while they generate and predict, \
             and only the base band is drawn (`--texture-noise` draws them too; docs/training.md, \"Texture \
             means\").\n"
        );
    }
    match res.carry_limit {
        Some(l) => {
            let _ = writeln!(
                out,
                "The VRNN and STORN generate (and predict) with their base band's carry at most {l} \
                 (`--carry-limit`; docs/training.md, \"Long samples\"): trained on short windows, the learned \
                 carry is about 1 and long samples drift out of the data's range. The likelihoods are of the \
                 model as trained.{}\n",
                fitted.unwrap_or_default()
            );
        }
        None => {
            let _ = writeln!(
                out,
                "The VRNN and STORN generate with their carry as learned (no `--carry-limit`).{}\n",
                fitted.unwrap_or_default()
            );
        }
    }
    if let Some(line) = reference_line(&res.reference_from) {
        let _ = writeln!(out, "{line}\n");
    }
    if !res.aggregate_latents.is_empty() {
        let _ = writeln!(
            out,
            "Samples of the {} draw their latents from a Gaussian fitted to the training windows' encodings \
             (`mosyn sample --latents aggregate`), not from the prior.\n",
            res.aggregate_latents.join(", ")
        );
    }
    let table = |out: &mut String, length: Length| {
        let _ = writeln!(
            out,
            "| model | speed (means) | variance (means) | band energy (means) | speed (draws) | variance (draws) | \
             band energy (draws) |"
        );
        let _ = writeln!(out, "|---|---:|---:|---|---:|---:|---|");
        for r in rows {
            let cells = |g: &Movement| {
                let e: Vec<String> = g.band_energy_ratio.iter().map(|v| v.show(2)).collect();
                format!(
                    "{} | {} | {}",
                    show(g.speed_ratio.as_ref(), 2),
                    show(g.variance_ratio.as_ref(), 2),
                    e.join(" / ")
                )
            };
            let k = r.generation.at(length);
            let _ = writeln!(out, "| {} | {} | {} |", r.name(), cells(&k.means), cells(&k.draws));
        }
        out.push('\n');
    };
    table(&mut out, Length::Medium);
    body_table(&mut out, res);
    joints_table(&mut out, res);
    let block = rows.iter().find_map(|r| r.generation.medium.draws.block);
    let n_blocks =
        rows.iter().map(|r| r.generation.medium.draws.band_energy_by_block_ratio.len()).max().unwrap_or(0);
    if let (Some(block), true) = (block, n_blocks > 1) {
        let _ = writeln!(
            out,
            "The draws' band energy by time since the sample began, in blocks of {block} frames (the training \
             windows' length), against the same frames of the test windows (mean over seeds; base / textures). A \
             drift grows from block to block; a start that is too still shows in the first:\n"
        );
        let heads: Vec<String> =
            (0..n_blocks).map(|b| format!("frames {}-{}", b * block, (b + 1) * block - 1)).collect();
        let _ = writeln!(out, "| model | {} |", heads.join(" | "));
        let _ = writeln!(out, "|---|{}", "---|".repeat(n_blocks));
        for r in rows {
            let blocks = &r.generation.medium.draws.band_energy_by_block_ratio;
            let cells: Vec<String> = (0..n_blocks)
                .map(|b| {
                    blocks.get(b).map_or_else(
                        || "—".to_string(),
                        |bands| {
                            bands.iter().map(|s| format!("{:.2}", s.mean)).collect::<Vec<_>>().join(" / ")
                        },
                    )
                })
                .collect();
            let _ = writeln!(out, "| {} | {} |", r.name(), cells.join(" | "));
        }
        out.push('\n');
    }
    if rows.iter().any(|r| r.generation.short.means.speed_ratio.is_some()) {
        let _ = writeln!(
            out,
            "The same models' samples at {} frames, the training windows' length (a model that drifts away from \
             the data only beyond the horizon it was trained on reads closer to 1 here):\n",
            s.gen_short_frames
        );
        table(&mut out, Length::Short);
    }

    if rows.iter().any(|r| r.generation.long.means.speed_ratio.is_some()) {
        let _ = writeln!(
            out,
            "Long samples of {} frames, whole and their last {} frames (each against test windows of that \
             length): a model whose motion drifts with time reads far from 1 in the last frames.\n",
            s.gen_long_frames, s.gen_tail_frames
        );
        let _ = writeln!(out, "Whole samples:\n");
        table(&mut out, Length::Long);
        let _ = writeln!(out, "Their last {} frames:\n", s.gen_tail_frames);
        table(&mut out, Length::LongTail);
    }

    let _ = writeln!(
        out,
        "Every run's samples are in `runs/<run>/samples/` (the short ones in `samples_short/`; the first {} of \
         each as files) as BVH (they open in Blender: `scripts/blender_check.py`) and CSV, with `samples.png`; \
         predictions of the walking test take are in `runs/<run>/predict/` and of the jumping one in \
         `runs/<run>/predict_jumping/` (first seed). The figures below animate each first seed's first sample \
         and its first prediction of both takes beside the ground truth (`mosyn render` draws any of the files).\n",
        s.gen_write
    );

    if !figures.is_empty() {
        let _ = writeln!(out, "## Figures\n");
        for (caption, path) in figures {
            let _ = writeln!(out, "**{caption}**\n\n![{caption}]({path})\n");
        }
    }

    let _ = writeln!(out, "## Runs\n");
    let _ = writeln!(out, "| run | training (s) | all its commands (s) |");
    let _ = writeln!(out, "|---|---:|---:|");
    for run in &exp.runs {
        let mine: Vec<_> = exp.commands.iter().filter(|c| c.run == run.id).collect();
        let train = mine.iter().find(|c| c.step == "train").map_or(0.0, |c| c.seconds);
        let all: f64 = mine.iter().map(|c| c.seconds).sum();
        let _ = writeln!(out, "| {} | {train:.1} | {all:.1} |", run.id);
    }
    let _ = writeln!(out, "\nThe commands, as run (each with `RAYON_NUM_THREADS=1`):\n\n```");
    for c in &exp.commands {
        let _ = writeln!(out, "{}  # {:.1} s{}", c.command, c.seconds, if c.ok { "" } else { ", FAILED" });
    }
    let _ = writeln!(out, "```");
    out
}

/// What the test windows the samples were measured against start at: after the takes' rest pose, or (records
/// written before that was recorded) at frame 0, which in the CMU files is a calibration pose. `None` when every
/// record starts at frame 0 of takes without one.
fn reference_line(from: &[Option<usize>]) -> Option<String> {
    let old = from.contains(&None);
    let after: Vec<usize> = from.iter().flatten().copied().filter(|&f| f > 0).collect();
    match (old, after.as_slice()) {
        (false, []) => None,
        (false, [f]) => Some(format!(
            "The test windows start at frame {f} of each test take, after the rest pose every take starts with \
             (docs/evaluation.md)."
        )),
        (false, _) => Some("The runs' test windows start at different frames of the test takes.".into()),
        (true, _) => Some(
            "Some runs' samples were measured against test windows from frame 0 (records written before the \
             rest pose was left out): in the CMU files that frame is a calibration pose, which doubles the \
             windows' jitter and their texture energies. Run `mosyn sample` again for figures comparable with \
             the others'."
                .into(),
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::results::Ratios;

    /// The report says where the test windows start, and warns when records were measured with the rest pose.
    #[test]
    fn the_reference_windows_start_is_reported() {
        assert_eq!(reference_line(&[]), None);
        assert_eq!(reference_line(&[Some(0)]), None);
        assert!(reference_line(&[Some(1)]).unwrap().contains("start at frame 1"));
        assert!(reference_line(&[None, Some(1)]).unwrap().contains("from frame 0"));
        assert!(reference_line(&[None]).unwrap().contains("again"));
    }

    fn one(v: f64) -> Option<Stat> {
        Stat::of(vec![v])
    }

    /// Generated frames whose body checks were not measured, with these model-space ratios.
    fn movement(speed: f64, variance: f64, energy: f64) -> Movement {
        Movement {
            speed_ratio: one(speed),
            variance_ratio: one(variance),
            band_energy_ratio: one(energy).into_iter().collect(),
            ..Movement::default()
        }
    }

    #[test]
    fn the_verdict_reads_the_joints_movement_when_measured() {
        // Too still in model space, where the small joints' noise counts as much as a leg.
        let mut g = movement(0.3, 0.25, 0.2);
        let (ok, text) = verdict(&g).unwrap();
        assert!(!ok, "{text}");
        // The joints, each by how far it moves, within 2x of the test windows: like the data, and the model
        // space's figures still shown.
        g.joints =
            Ratios { speed: one(0.9), variance: one(0.6), band_energy: one(0.6).into_iter().collect() };
        let (ok, text) = verdict(&g).unwrap();
        assert!(ok, "{text}");
        assert!(
            text.contains("the joints' speed 0.90x, variance 0.60x") && text.contains("model space: 0.30x")
        );
        // A trembling body moves its joints too fast, whatever model space says.
        let mut g = movement(1.2, 0.9, 0.9);
        g.joints =
            Ratios { speed: one(2.5), variance: one(1.0), band_energy: one(1.0).into_iter().collect() };
        assert!(!verdict(&g).unwrap().0);
    }
}
