//! `report.md` from an experiment's results: tables per metric (zero velocity, then every model x band count,
//! mean ± std over seeds), observations computed from the numbers, figures, and the exact commands with their
//! wall times.

use std::fmt::Write as _;

use serde_json::Value;

use super::Stat;

fn stat(v: &Value) -> Option<Stat> {
    let values: Vec<f64> = v["values"].as_array()?.iter().filter_map(Value::as_f64).collect();
    Stat::of(values)
}

fn show(v: &Value, d: usize) -> String {
    stat(v).map_or_else(|| "—".to_string(), |s| s.show(d))
}

fn name(row: &Value) -> String {
    format!("{} k={}", row["model"].as_str().unwrap_or("?"), row["bands"])
}

fn model_label(m: &str) -> &str {
    match m {
        "latent-ode" => "latent ODE",
        "vrnn" => "VRNN",
        "storn" => "STORN",
        other => other,
    }
}

/// The reported horizons' indices into the 25 per-frame errors, and their labels in ms.
fn horizons(res: &Value) -> (Vec<usize>, Vec<u64>) {
    let frames = res["reported_frames"]
        .as_array()
        .map(|a| a.iter().filter_map(|v| v.as_u64().map(|x| x as usize)).collect())
        .unwrap_or_default();
    let ms = res["reported_ms"]
        .as_array()
        .map(|a| a.iter().filter_map(Value::as_u64).collect())
        .unwrap_or_default();
    (frames, ms)
}

fn error_table(out: &mut String, res: &Value, pick: impl Fn(&Value) -> Option<Value>, zv: Option<&Value>) {
    let (frames, ms) = horizons(res);
    let head: Vec<String> = ms.iter().map(|m| format!("{m} ms")).collect();
    let _ = writeln!(out, "| method | {} |", head.join(" | "));
    let _ = writeln!(out, "|---|{}", "---:|".repeat(ms.len()));
    let line = |label: String, e: &Value| -> String {
        let cells: Vec<String> = frames.iter().map(|&f| show(&e[f], 3)).collect();
        format!("| {label} | {} |", cells.join(" | "))
    };
    if let Some(z) = zv {
        let _ = writeln!(out, "{}", line("zero velocity".into(), z));
    }
    for row in res["rows"].as_array().into_iter().flatten() {
        if let Some(e) = pick(row) {
            let _ = writeln!(out, "{}", line(name(row), &e));
        }
    }
    out.push('\n');
}

/// Mean of a row's averaged error at reported horizon index `h`.
fn avg_stat(row: &Value, which: &str, frame: usize) -> Option<Stat> {
    stat(&row["prediction"][which]["average"][frame])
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
fn observations(res: &Value) -> Vec<String> {
    let rows: Vec<&Value> = res["rows"].as_array().map(|a| a.iter().collect()).unwrap_or_default();
    let mut obs = Vec::new();
    let elbo = |r: &Value| stat(&r["test"]["sequence_elbo"]);
    if let Some(best) = rows.iter().filter(|r| elbo(r).is_some()).max_by(|a, b| {
        elbo(a).map(|s| s.mean).unwrap_or(f64::MIN).total_cmp(&elbo(b).map(|s| s.mean).unwrap_or(f64::MIN))
    }) {
        let base = stat(&best["test"]["gaussian_baseline"]).map_or(String::new(), |g| {
            format!(" (the per-dimension Gaussian of the training frames scores {:.3})", g.mean)
        });
        obs.push(format!(
            "Highest test sequence ELBO: {} ({} nats per frame-dimension){base}.",
            name(best),
            show(&best["test"]["sequence_elbo"], 3)
        ));
    }
    // Bands or not, per model.
    let (frames, ms) = horizons(res);
    let mut models: Vec<&str> = rows.iter().filter_map(|r| r["model"].as_str()).collect();
    models.dedup();
    for m in models {
        let of = |k: u64| rows.iter().find(|r| r["model"] == m && r["bands"].as_u64() == Some(k)).copied();
        let mut ks: Vec<u64> =
            rows.iter().filter(|r| r["model"] == m).filter_map(|r| r["bands"].as_u64()).collect();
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
        for (&f, &t) in frames.iter().zip(&ms) {
            if let (Some(x), Some(y)) = (avg_stat(a, "mean", f), avg_stat(b, "mean", f)) {
                parts.push(format!("error at {t} ms {} ({})", pair(&y, &x), against(&y, &x, false)));
            }
        }
        // Samples: limbs bent past the data (lower is better) and the base band's energy (nearer 1 is better),
        // at 128 frames and at the end of the long samples.
        for (prefix, label) in
            [("generation", "128-frame samples"), ("generation_long_tail", "the long samples' last frames")]
        {
            let (ga, gb) = (&a[sample_key(a, prefix)], &b[sample_key(b, prefix)]);
            let pct = |s: Stat| Stat { mean: 100.0 * s.mean, std: 100.0 * s.std, values: vec![] };
            if let (Some(x), Some(y)) =
                (stat(&ga["body"]["odd_bend_share"]), stat(&gb["body"]["odd_bend_share"]))
            {
                let (x, y) = (pct(x), pct(y));
                parts.push(format!("odd bends in {label} {}% ({})", pair(&y, &x), against(&y, &x, false)));
            }
            if let (Some(x), Some(y)) = (stat(&ga["band_energy_ratio"][0]), stat(&gb["band_energy_ratio"][0]))
            {
                let nearer = if (y.mean.ln().abs() - x.mean.ln().abs()).abs() < 0.05 {
                    "as near the data"
                } else if y.mean.ln().abs() < x.mean.ln().abs() {
                    "nearer the data with bands"
                } else {
                    "nearer the data without"
                };
                parts.push(format!("base-band energy of {label} {}x ({nearer})", pair(&y, &x)));
            }
        }
        obs.push(format!("{} with {hi} bands against {lo}: {}.", model_label(m), parts.join("; ")));
    }
    // Against zero velocity: better only where the mean over seeds plus its spread is below it.
    let zv = &res["zero_velocity"]["average"];
    for (&f, &t) in frames.iter().zip(&ms) {
        let Some(z) = stat(&zv[f]).map(|s| s.mean) else { continue };
        let (mut beat, mut near) = (Vec::new(), Vec::new());
        for r in &rows {
            let Some(e) = avg_stat(r, "mean", f) else { continue };
            let text = format!("{} ({:.3} ± {:.3})", name(r), e.mean, e.std);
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
    // Generation: for the VRNN and STORN the frames they fed back (their draws), for the latent ODE its means
    // (its draws add independent noise to every frame).
    for (prefix, what) in [
        ("generation", "samples"),
        ("generation_long", "long samples"),
        ("generation_long_tail", "the long samples' last frames"),
        ("generation_short", "samples at the training windows' length"),
    ] {
        let (mut like, mut unlike) = (Vec::new(), Vec::new());
        for r in &rows {
            let g = &r[sample_key(r, prefix)];
            let Some(v) = verdict(g) else { continue };
            let text = format!("{} ({})", name(r), v.1);
            if v.0 { like.push(text) } else { unlike.push(text) }
        }
        if !like.is_empty() {
            obs.push(format!(
                "Like the data ({what}: upright, limbs within the training data's bends, feet on the floor and \
                 planted feet still, and speed, variance and every band's energy within 2x of the test windows): \
                 {}.",
                like.join("; ")
            ));
        }
        if !unlike.is_empty() {
            obs.push(format!("Unlike the data somewhere ({what}): {}.", unlike.join("; ")));
        }
    }
    obs
}

/// The key of a row's generation statistics that its samples are judged by: the draws for the VRNN and STORN
/// (what they fed back), the means for the latent ODE.
fn sample_key(row: &Value, prefix: &str) -> String {
    if row["model"] == "latent-ode" { prefix.to_string() } else { format!("{prefix}_draws") }
}

/// Whether generation statistics `g` are like the data's, and the figures that say so: the lean within 2x of
/// the test windows' mean lean; at most 2x their share of frames past 45 degrees, of frames with a limb bent
/// past the training data's range, of frames with a foot through the floor and of still frames (or under 5% of
/// frames); planted feet sliding at most 2x as fast as theirs; speed, variance and every band's energy within
/// 2x.
fn verdict(g: &Value) -> Option<(bool, String)> {
    let (sp, va) = (stat(&g["speed_ratio"])?, stat(&g["variance_ratio"])?);
    let e: Vec<f64> = g["band_energy_ratio"]
        .as_array()
        .map(|a| a.iter().filter_map(|v| stat(v).map(|s| s.mean)).collect())
        .unwrap_or_default();
    let within = |x: f64| (0.5..=2.0).contains(&x);
    let b = &g["body"];
    let mean = |k: &str| stat(&b[k]).map(|s| s.mean);
    // A share of frames is like the data's when it is at most twice theirs, or under 5%.
    let share_ok = |x: f64, r: f64| x <= (2.0 * r).max(0.05);
    let lean =
        match (mean("lean_mean"), mean("lean_mean_ref"), mean("fallen_share"), mean("fallen_share_ref")) {
            (Some(l), Some(lr), Some(f), Some(fr)) => Some((
                within(l / lr) && share_ok(f, fr),
                format!(
                    "lean {l:.0} deg against {lr:.0}, {:.0}% past 45 deg against {:.0}%, ",
                    100.0 * f,
                    100.0 * fr
                ),
            )),
            _ => None,
        };
    let bends = match (mean("odd_bend_share"), mean("odd_bend_share_ref")) {
        (Some(o), Some(or)) => {
            Some((share_ok(o, or), format!("{:.0}% odd bends against {:.0}%, ", 100.0 * o, 100.0 * or)))
        }
        _ => None,
    };
    // Feet: through the floor in at most twice the data's share of frames (or under 5%), planted feet sliding
    // at most twice as fast as the data's; frozen poses in at most twice its share of frames (or under 5%).
    let feet = match (
        mean("below_floor_share"),
        mean("below_floor_share_ref"),
        mean("foot_slide"),
        mean("foot_slide_ref"),
        mean("still_share"),
        mean("still_share_ref"),
    ) {
        (Some(f), Some(fr), Some(sl), Some(slr), Some(st), Some(st_ref)) => Some((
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
    // Trembling: the joints' acceleration energy over their velocity energy at most twice the data's.
    let jitter = match (mean("jitter"), mean("jitter_ref")) {
        (Some(j), Some(jr)) => Some((j <= 2.0 * jr, format!("jitter {j:.2} against {jr:.2}, "))),
        _ => None,
    };
    let body_ok = [&lean, &bends, &feet, &jitter].iter().all(|c| c.as_ref().is_none_or(|c| c.0));
    let ok = body_ok && within(sp.mean) && within(va.mean) && e.iter().all(|x| within(*x));
    Some((
        ok,
        format!(
            "{}{}{}{}speed {:.2}x, variance {:.2}x, band energy {}",
            lean.map_or(String::new(), |l| l.1),
            bends.map_or(String::new(), |b| b.1),
            feet.map_or(String::new(), |f| f.1),
            jitter.map_or(String::new(), |j| j.1),
            sp.mean,
            va.mean,
            e.iter().map(|x| format!("{x:.2}x")).collect::<Vec<_>>().join(" / ")
        ),
    ))
}

/// What a viewer sees of the samples, for every row and sample length: the lean, falls, feet through the floor
/// or sliding, stillness; the samples' figure against the test windows'.
fn body_table(out: &mut String, rows: &[Value], s: &Value) {
    if !rows.iter().any(|r| !r["generation_draws"]["body"]["lean_mean"].is_null()) {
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
         acceleration energy over their velocity energy: 2 for steps that are white noise). Each cell is the samples' value / the test windows'; the VRNN and STORN by their draws (the \
         frames they fed back), the latent ODE by its means.\n"
    );
    let _ = writeln!(
        out,
        "| model | frames | lean (deg) | past 45 deg | below the floor | foot slide | still | odd bends | jitter |"
    );
    let _ = writeln!(out, "|---|---|---:|---:|---:|---:|---:|---:|---:|");
    let lengths = [
        ("generation", format!("{}", s["gen_frames"])),
        ("generation_long", format!("{}", s["gen_long_frames"])),
        ("generation_long_tail", format!("last {} of {}", s["gen_tail_frames"], s["gen_long_frames"])),
    ];
    for r in rows {
        for (prefix, frames) in &lengths {
            let b = &r[sample_key(r, prefix)]["body"];
            if b["lean_mean"].is_null() {
                continue;
            }
            let pair = |k: &str, pct: bool| {
                let f = |v: &Value| {
                    stat(v).map_or("—".to_string(), |x| {
                        if pct { format!("{:.1}%", 100.0 * x.mean) } else { format!("{:.2}", x.mean) }
                    })
                };
                format!("{} / {}", f(&b[k]), f(&b[format!("{k}_ref")]))
            };
            let _ = writeln!(
                out,
                "| {} | {frames} | {} | {} | {} | {} | {} | {} | {} |",
                name(r),
                pair("lean_mean", false),
                pair("fallen_share", true),
                pair("below_floor_share", true),
                pair("foot_slide", false),
                pair("still_share", true),
                pair("odd_bend_share", true),
                pair("jitter", false)
            );
        }
    }
    out.push('\n');
}

/// The whole report.
pub fn report(res: &Value, figures: &[(String, String)]) -> String {
    let exp = &res["experiment"];
    let mut out = String::new();
    let preset = exp["preset"].as_str().unwrap_or("?");
    let _ = writeln!(out, "# mosyn experiment: `{preset}`\n");
    let s = &exp["settings"];
    let rows = res["rows"].as_array().cloned().unwrap_or_default();
    let _ = writeln!(
        out,
        "{} rows (model x band count), {} runs, {} training steps each; data `{}` (checksum {}); git revision `{}`; {}; \
         wall time {:.0} s. Likelihoods are in nats per frame-dimension of the normalised model space (higher is \
         better); prediction errors are the CMU protocol's Euler-angle error (lower is better). `k=1` is the \
         model without decomposition. Values are mean ± sample standard deviation over seeds.\n",
        rows.len(),
        exp["runs"].as_array().map_or(0, Vec::len),
        s["steps"],
        exp["data"].as_str().unwrap_or("embedded fixtures/cmu"),
        res["data_checksums"].as_array().map_or("?".into(), |a| a
            .iter()
            .filter_map(Value::as_str)
            .map(|c| format!("`{c}`"))
            .collect::<Vec<_>>()
            .join(", ")),
        exp["git_revision"].as_str().unwrap_or("?"),
        match exp["slurm"]["job_id"].as_str() {
            Some(job) => format!("as Slurm job array {job}"),
            None => format!("{} at a time", exp["jobs"]),
        },
        exp["wall_seconds"].as_f64().unwrap_or(0.0),
    );
    let _ = writeln!(out, "## Observations\n");
    for o in observations(res) {
        let _ = writeln!(out, "- {o}");
    }
    out.push('\n');

    let _ = writeln!(out, "## Likelihood on the test takes\n");
    let spaces: Vec<&str> =
        res["model_spaces"].as_array().into_iter().flatten().filter_map(Value::as_str).collect();
    if !spaces.is_empty() {
        let _ = writeln!(
            out,
            "Model space: {}. Likelihoods are comparable only within one model space: another representation, \
             root frame or floor models other numbers (docs/data.md, \"The root\").\n",
            spaces.iter().map(|s| format!("`{s}`")).collect::<Vec<_>>().join(", ")
        );
    }
    let _ = writeln!(
        out,
        "| model | sequence ELBO (Eq. 4) | IWAE({}) | band ELBO | KL per band (nats/window) | active units per band | Gaussian baseline |",
        s["iwae"]
    );
    let _ = writeln!(out, "|---|---:|---:|---:|---|---|---:|");
    for r in &rows {
        let t = &r["test"];
        let kl: Vec<String> = t["band_kl"].as_array().into_iter().flatten().map(|v| show(v, 1)).collect();
        let au: Vec<String> =
            t["active_units"].as_array().into_iter().flatten().map(|v| show(v, 1)).collect();
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} (of {}) | {} |",
            name(r),
            show(&t["sequence_elbo"], 3),
            show(&t["iwae"], 3),
            show(&t["band_elbo"], 3),
            kl.join(" / "),
            au.join(" / "),
            t["latent_units"],
            show(&t["gaussian_baseline"], 3)
        );
    }
    out.push('\n');
    let _ = writeln!(
        out,
        "The band ELBO sums each band's own ELBO, so it is not comparable across band counts; the sequence ELBO \
         (the bands' Gaussians added, Eq. 4) and IWAE are.\n"
    );

    let p = &res["protocol"];
    let samples = rows.first().map_or(Value::Null, |r| r["prediction"]["samples"].clone());
    let _ = writeln!(
        out,
        "## Prediction: the CMU motion-prediction protocol\n\n{} windows per action, {} context frames, {} predicted \
         (60 frames/s; 30 frames/s models see every 2nd context frame and are interpolated). Average over the \
         actions with a test file; absent: {}.\n",
        p["windows"],
        p["context"],
        p["horizon"],
        res["absent_actions"].as_array().map_or("none".into(), |a| a
            .iter()
            .filter_map(Value::as_str)
            .collect::<Vec<_>>()
            .join(", "))
    );
    let _ = writeln!(out, "### Mean of {samples} continuations\n");
    error_table(
        &mut out,
        res,
        |r| Some(r["prediction"]["mean"]["average"].clone()),
        Some(&res["zero_velocity"]["average"]),
    );
    let _ = writeln!(
        out,
        "### Best of {samples} continuations (per window, the one with the least mean error)\n"
    );
    error_table(
        &mut out,
        res,
        |r| Some(r["prediction"]["best"]["average"].clone()),
        Some(&res["zero_velocity"]["average"]),
    );
    let actions: Vec<String> =
        res["zero_velocity"]["actions"].as_object().map(|m| m.keys().cloned().collect()).unwrap_or_default();
    let _ = writeln!(out, "### Per action, mean prediction\n");
    for a in &actions {
        let _ = writeln!(out, "**{a}**\n");
        error_table(
            &mut out,
            res,
            |r| Some(r["prediction"]["mean"]["actions"][a].clone()),
            Some(&res["zero_velocity"]["actions"][a]),
        );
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
    let mm = |e: &Value| frames.iter().map(|&f| show(&e[f], 1)).collect::<Vec<_>>().join(" | ");
    let _ = writeln!(
        out,
        "| zero velocity | {} | {} |",
        res["zero_velocity_npss"].as_f64().map_or("—".into(), |v| format!("{v:.3}")),
        mm(&res["zero_velocity_mpjpe"]["average"])
    );
    for r in &rows {
        let _ = writeln!(out, "| {} | {} | {} |", name(r), show(&r["npss"], 3), mm(&r["mpjpe"]["average"]));
    }
    out.push('\n');

    let _ = writeln!(out, "## Diversity and accuracy of {samples} samples (average over actions)\n");
    let _ = writeln!(
        out,
        "MMADE / MMFDE: the best sample's ADE / FDE against every pseudo ground truth, the futures of the test windows \
         (all actions) whose last context frame is within {} of this window's, averaged.\n",
        res["mm_threshold"]
    );
    let _ = writeln!(
        out,
        "| model | APD (higher: more diverse) | ADE | FDE | MMADE | MMFDE | pseudo ground truths per window |"
    );
    let _ = writeln!(out, "|---|---:|---:|---:|---:|---:|---:|");
    for r in &rows {
        let st = &r["stochastic"];
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} | {} |",
            name(r),
            show(&st["apd"], 3),
            show(&st["ade"], 3),
            show(&st["fde"], 3),
            show(&st["mmade"], 3),
            show(&st["mmfde"], 3),
            show(&st["pseudo_per_window"], 1)
        );
    }
    out.push('\n');

    let _ = writeln!(
        out,
        "## Generation: {} unconditional samples of {} frames against the test windows\n\nRatios of the samples' \
         statistic to the test data's (1 = like the data; below 1: too still, above: too lively).\n",
        s["gen_n"], s["gen_frames"]
    );
    let _ = writeln!(
        out,
        "Two kinds of frames: the **means** of each frame's Gaussian (the paper's \"maximum likelihood\" sequences, \
         what `mosyn sample` writes by default) and the **ancestral draws** (`--noise`: the frames the VRNN and \
         STORN fed back while generating; for the latent ODE, each frame drawn from its Gaussian).\n"
    );
    match res["carry_limit"].as_f64() {
        Some(l) => {
            let _ = writeln!(
                out,
                "The VRNN and STORN generate (and predict) with their base band's carry at most {l} \
                 (`--carry-limit`; docs/training.md, \"Long samples\"): trained on short windows, the learned \
                 carry is about 1 and long samples drift out of the data's range. The likelihoods are of the \
                 model as trained.\n"
            );
        }
        None => {
            let _ = writeln!(
                out,
                "The VRNN and STORN generate with their carry as learned (no `--carry-limit`).\n"
            );
        }
    }
    let table = |out: &mut String, means: &str, draws: &str| {
        let _ = writeln!(
            out,
            "| model | speed (means) | variance (means) | band energy (means) | speed (draws) | variance (draws) | \
             band energy (draws) |"
        );
        let _ = writeln!(out, "|---|---:|---:|---|---:|---:|---|");
        for r in &rows {
            let cells = |g: &Value| {
                let e: Vec<String> =
                    g["band_energy_ratio"].as_array().into_iter().flatten().map(|v| show(v, 2)).collect();
                format!(
                    "{} | {} | {}",
                    show(&g["speed_ratio"], 2),
                    show(&g["variance_ratio"], 2),
                    e.join(" / ")
                )
            };
            let _ = writeln!(out, "| {} | {} | {} |", name(r), cells(&r[means]), cells(&r[draws]));
        }
        out.push('\n');
    };
    table(&mut out, "generation", "generation_draws");
    body_table(&mut out, &rows, s);
    let block = rows.iter().find_map(|r| r["generation_draws"]["block"].as_u64());
    let n_blocks = rows
        .iter()
        .map(|r| r["generation_draws"]["band_energy_by_block_ratio"].as_array().map_or(0, Vec::len))
        .max()
        .unwrap_or(0);
    if let (Some(block), true) = (block, n_blocks > 1) {
        let _ = writeln!(
            out,
            "The draws' band energy by time since the sample began, in blocks of {block} frames (the training \
             windows' length), against the same frames of the test windows (mean over seeds; base / textures). A \
             drift grows from block to block; a start that is too still shows in the first:\n"
        );
        let heads: Vec<String> = (0..n_blocks)
            .map(|b| format!("frames {}-{}", b as u64 * block, (b as u64 + 1) * block - 1))
            .collect();
        let _ = writeln!(out, "| model | {} |", heads.join(" | "));
        let _ = writeln!(out, "|---|{}", "---|".repeat(n_blocks));
        for r in &rows {
            let blocks =
                r["generation_draws"]["band_energy_by_block_ratio"].as_array().cloned().unwrap_or_default();
            let cells: Vec<String> = (0..n_blocks)
                .map(|b| {
                    blocks.get(b).and_then(Value::as_array).map_or_else(
                        || "—".to_string(),
                        |bands| {
                            bands
                                .iter()
                                .map(|v| {
                                    stat(v).map_or_else(|| "—".to_string(), |s| format!("{:.2}", s.mean))
                                })
                                .collect::<Vec<_>>()
                                .join(" / ")
                        },
                    )
                })
                .collect();
            let _ = writeln!(out, "| {} | {} |", name(r), cells.join(" | "));
        }
        out.push('\n');
    }
    if rows.iter().any(|r| !r["generation_short"]["speed_ratio"].is_null()) {
        let _ = writeln!(
            out,
            "The same models' samples at {} frames, the training windows' length (a model that drifts away from \
             the data only beyond the horizon it was trained on reads closer to 1 here):\n",
            s["gen_short_frames"]
        );
        table(&mut out, "generation_short", "generation_short_draws");
    }

    if rows.iter().any(|r| !r["generation_long"]["speed_ratio"].is_null()) {
        let _ = writeln!(
            out,
            "Long samples of {} frames, whole and their last {} frames (each against test windows of that \
             length): a model whose motion drifts with time reads far from 1 in the last frames.\n",
            s["gen_long_frames"], s["gen_tail_frames"]
        );
        let _ = writeln!(out, "Whole samples:\n");
        table(&mut out, "generation_long", "generation_long_draws");
        let _ = writeln!(out, "Their last {} frames:\n", s["gen_tail_frames"]);
        table(&mut out, "generation_long_tail", "generation_long_tail_draws");
    }

    let _ = writeln!(
        out,
        "Every run's samples are in `runs/<run>/samples/` (the short ones in `samples_short/`; the first {} of \
         each as files) as BVH (they open in Blender: `scripts/blender_check.py`) and CSV, with `samples.png`; \
         predictions of the walking test take are in `runs/<run>/predict/` and of the jumping one in \
         `runs/<run>/predict_jumping/` (first seed). The figures below animate each first seed's first sample \
         and its first prediction of both takes beside the ground truth (`mosyn render` draws any of the files).\n",
        s["gen_write"].as_u64().map_or("—".to_string(), |w| w.to_string())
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
    let cmds = exp["commands"].as_array().cloned().unwrap_or_default();
    for run in exp["runs"].as_array().into_iter().flatten() {
        let id = run["id"].as_str().unwrap_or("?");
        let mine: Vec<&Value> = cmds.iter().filter(|c| c["run"] == id).collect();
        let train =
            mine.iter().find(|c| c["step"] == "train").and_then(|c| c["seconds"].as_f64()).unwrap_or(0.0);
        let all: f64 = mine.iter().filter_map(|c| c["seconds"].as_f64()).sum();
        let _ = writeln!(out, "| {id} | {train:.1} | {all:.1} |");
    }
    let _ = writeln!(out, "\nThe commands, as run (each with `RAYON_NUM_THREADS=1`):\n\n```");
    for c in &cmds {
        let _ = writeln!(
            out,
            "{}  # {:.1} s{}",
            c["command"].as_str().unwrap_or("?"),
            c["seconds"].as_f64().unwrap_or(0.0),
            if c["ok"] == true { "" } else { ", FAILED" }
        );
    }
    let _ = writeln!(out, "```");
    out
}
