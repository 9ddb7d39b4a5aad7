//! `cargo xtask bench [--quick] [--peer] [--rounds N]`: the workspace's divan benchmarks at one thread, parsed
//! into one table, and with `--peer` the PyTorch / numpy peers of the same workloads run in alternation with
//! them (mosyn, peer, mosyn, peer, ...; medians over rounds), with the peer / mosyn ratio. Writes
//! `target/bench/results.json`. Then one training epoch of every model (`epochs.rs`): steps per second and peak
//! resident memory.

use std::fmt::Write as _;
use std::path::Path;
use std::process::Command;

use crate::json_str;
use crate::{cargo, root};

/// One benchmark of a divan table: its path (`group/case`), median in milliseconds, median throughput if any.
#[derive(Debug, Clone)]
pub struct Row {
    pub bench: String,
    pub name: String,
    pub median_ms: f64,
    pub throughput: Option<String>,
}

/// A time such as `3.954 s`, `110.7 ms`, `35.2 µs`, `900 ns` in milliseconds.
fn millis(value: &str, unit: &str) -> Option<f64> {
    let v: f64 = value.parse().ok()?;
    let scale = match unit {
        "s" => 1e3,
        "ms" => 1.0,
        "µs" | "us" => 1e-3,
        "ns" => 1e-6,
        _ => return None,
    };
    Some(v * scale)
}

/// The rows of divan's text table (stdout of one bench binary).
pub fn parse_divan(bench: &str, text: &str) -> Vec<Row> {
    let mut rows: Vec<Row> = Vec::new();
    let mut groups: Vec<(usize, String)> = Vec::new();
    for line in text.lines() {
        // The tree prefix (`│  ├─ `) up to the first name or number character, then the `│`-separated columns.
        let start = line.find(|c: char| c.is_alphanumeric() || c == '(').unwrap_or(line.len());
        let depth = line[..start].chars().count() / 3;
        let fields: Vec<&str> = line[start..].split('│').collect();
        if fields.len() < 4 {
            continue;
        }
        let tokens: Vec<&str> = fields[0].split_whitespace().collect();
        if tokens.len() == 2 && tokens[1].ends_with("/s") {
            // A throughput line (`1.504 GB/s │ ...`) under the previous row: its median column.
            if let Some(last) = rows.last_mut() {
                let t = fields[2].trim();
                if !t.is_empty() && last.throughput.is_none() {
                    last.throughput = Some(t.to_string());
                }
            }
            continue;
        }
        let n = tokens.len();
        let timed = n >= 3 && millis(tokens[n - 2], tokens[n - 1]).is_some();
        if !timed {
            if n == 1 && depth > 0 {
                groups.retain(|(d, _)| *d < depth);
                groups.push((depth, tokens[0].to_string()));
            }
            continue;
        }
        let median: Vec<&str> = fields[2].split_whitespace().collect();
        let Some(median_ms) = (median.len() == 2).then(|| millis(median[0], median[1])).flatten() else {
            continue;
        };
        groups.retain(|(d, _)| *d < depth);
        let mut name: Vec<String> = groups.iter().map(|(_, g)| g.clone()).collect();
        name.push(tokens[..n - 2].join(" "));
        rows.push(Row { bench: bench.to_string(), name: name.join("/"), median_ms, throughput: None });
    }
    rows
}

/// The benches: (crate, bench target).
const BENCHES: [(&str, &str); 6] = [
    ("mosyn-nn", "gemm"),
    ("mosyn-bands", "decompose"),
    ("mosyn-data", "parse"),
    ("mosyn-ode", "dopri5"),
    ("mosyn-latent-ode", "train_step"),
    ("mosyn-train", "recurrent_step"),
];

/// Peers: (script and arguments, the bench it shadows, pairs of (mosyn row, peer label)).
type Peer = (&'static [&'static str], &'static str, &'static [(&'static str, &'static str)]);
const PEERS: [Peer; 5] = [
    // Like for like twice: take by take with each take's bands freed before the next (the allocator reuses the
    // memory), and every take's bands held until the end (fresh pages for all of them, as `decompose_batch`).
    (
        &["scripts/peer/bands_scipy.py", "--bands", "4"],
        "decompose",
        &[("box3_reflect_each/4", "scipy box3 reflect bands=4")],
    ),
    (
        &["scripts/peer/bands_scipy.py", "--bands", "4", "--keep"],
        "decompose",
        &[("box3_reflect/4", "scipy box3 reflect bands=4 (all outputs held)")],
    ),
    (
        &["scripts/peer/ode_torchdiffeq.py", "--threads", "1"],
        "dopri5",
        &[
            ("forward", "torch threads=1 forward (no grad)"),
            ("forward_backward", "torch threads=1 forward+backward"),
            ("adjoint_forward_backward", "torch threads=1 adjoint forward+backward"),
        ],
    ),
    (
        &["scripts/peer/latent_ode_torch.py", "--threads", "1"],
        "train_step",
        &[
            ("train_step_rk4/paper/1", "torch rk4 paper/1 threads 1"),
            ("train_step_rk4/paper/3", "torch rk4 paper/3 threads 1"),
            ("train_step_rk4/small/1", "torch rk4 small/1 threads 1"),
            ("train_step_rk4/small/3", "torch rk4 small/3 threads 1"),
            ("train_step_dopri5/paper/1", "torch dopri5 paper/1 threads 1"),
            ("train_step_dopri5/paper/3", "torch dopri5 paper/3 threads 1"),
            ("train_step_dopri5/small/1", "torch dopri5 small/1 threads 1"),
            ("train_step_dopri5/small/3", "torch dopri5 small/3 threads 1"),
        ],
    ),
    (
        &["scripts/peer/recurrent_torch.py", "--threads", "1"],
        "recurrent_step",
        &[
            ("vrnn/small/1", "torch vrnn small/1 threads 1"),
            ("vrnn/small/3", "torch vrnn small/3 threads 1"),
            ("vrnn/dvae/1", "torch vrnn dvae/1 threads 1"),
            ("vrnn/dvae/3", "torch vrnn dvae/3 threads 1"),
            ("storn/small/1", "torch storn small/1 threads 1"),
            ("storn/small/3", "torch storn small/3 threads 1"),
            ("storn/dvae/1", "torch storn dvae/1 threads 1"),
            ("storn/dvae/3", "torch storn dvae/3 threads 1"),
        ],
    ),
];

/// The medians a peer printed: `label: ... median X ms`, by label.
fn parse_peer(text: &str) -> Vec<(String, f64)> {
    text.lines()
        .filter_map(|l| {
            let (label, rest) = l.split_once(':')?;
            let at = rest.find("median ")? + "median ".len();
            let v: f64 = rest[at..].split_whitespace().next()?.parse().ok()?;
            Some((label.trim().to_string(), v))
        })
        .collect()
}

fn run_bench(krate: &str, bench: &str, quick: bool) -> Result<String, String> {
    let mut c = cargo();
    c.args(["bench", "--quiet", "-p", krate, "--bench", bench]);
    if quick {
        c.args(["--", "--sample-count", "3"]);
    }
    c.env("RAYON_NUM_THREADS", "1");
    let out = c.output().map_err(|e| format!("cargo bench -p {krate}: {e}"))?;
    if !out.status.success() {
        return Err(format!(
            "cargo bench -p {krate} --bench {bench} failed:\n{}",
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

fn run_peer(python: &Path, args: &[&str]) -> Result<String, String> {
    let out = Command::new(python)
        .args(args)
        .current_dir(root())
        .output()
        .map_err(|e| format!("{}: {e}", python.display()))?;
    if !out.status.success() {
        return Err(format!("{} failed:\n{}", args[0], String::from_utf8_lossy(&out.stderr)));
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// GFLOP/s from a divan throughput (`95.2 Gitem/s`, one item a FLOP).
fn gflops(throughput: &str) -> Option<f64> {
    let (v, unit) = throughput.split_once(' ')?;
    let scale = match unit {
        "Titem/s" => 1e3,
        "Gitem/s" => 1.0,
        "Mitem/s" => 1e-3,
        _ => return None,
    };
    Some(v.parse::<f64>().ok()? * scale)
}

/// FLOP a step by row name (`vrnn/dvae/3`), from the `{"vrnn dvae/3": 2991587328, ...}` the recurrent step
/// bench writes.
fn step_flops() -> Vec<(String, f64)> {
    let text = std::fs::read_to_string(root().join("target/bench/recurrent_flops.json")).unwrap_or_default();
    text.lines()
        .filter_map(|l| {
            let (k, v) = l.trim().trim_end_matches(',').split_once(':')?;
            let name = k.trim().trim_matches('"').replacen(' ', "/", 1);
            Some((name, v.trim().parse().ok()?))
        })
        .collect()
}

/// Peak resident memory of the dopri5 bench's solves, one process each (`--exact NAME`, one sample), and of a
/// process that runs none: `(case, peak MiB)`, the floor first.
fn ode_memory() -> Result<Vec<(String, f64)>, String> {
    let mut out = Vec::new();
    for case in ["none", "forward", "forward_backward", "adjoint_forward_backward"] {
        let mut c = cargo();
        let name = format!("dopri5::{case}");
        c.args(["bench", "--quiet", "-p", "mosyn-ode", "--bench", "dopri5", "--", "--exact", &name]);
        c.args(["--sample-count", "1", "--sample-size", "1"]).env("RAYON_NUM_THREADS", "1");
        let o = c.output().map_err(|e| format!("cargo bench -p mosyn-ode: {e}"))?;
        let err = String::from_utf8_lossy(&o.stderr);
        let mib = err
            .lines()
            .find_map(|l| l.strip_prefix("peak RSS: ")?.strip_suffix(" MiB")?.parse::<f64>().ok())
            .ok_or_else(|| format!("dopri5 bench {case}: no peak RSS line in its output:\n{err}"))?;
        out.push((case.to_string(), mib));
    }
    Ok(out)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
}

/// Runs the suite: the divan benches (with their peers) unless `epochs_only`, then one epoch of every model.
pub fn bench(quick: bool, peer: bool, rounds: usize, epochs_only: bool) -> Result<(), String> {
    let python = root().join(".venv/bin/python");
    if peer && !python.exists() {
        return Err(
            "--peer needs the PyTorch peers' environment: run scripts/peer/setup.sh (PyPI, ~5 GB)".into()
        );
    }
    let rounds = rounds.max(1);
    // Per (bench, row): mosyn medians over rounds; per (bench, peer label): the peer's.
    let mut ours: Vec<(Row, Vec<f64>)> = Vec::new();
    let mut theirs: Vec<(String, String, Vec<f64>)> = Vec::new();
    for round in 0..if epochs_only { 0 } else { rounds } {
        for (krate, b) in BENCHES {
            eprintln!("[bench] round {}/{rounds}: cargo bench -p {krate} --bench {b}", round + 1);
            for row in parse_divan(b, &run_bench(krate, b, quick)?) {
                match ours.iter_mut().find(|(r, _)| r.bench == row.bench && r.name == row.name) {
                    Some((_, v)) => v.push(row.median_ms),
                    None => {
                        let m = row.median_ms;
                        ours.push((row, vec![m]));
                    }
                }
            }
            if !peer {
                continue;
            }
            for (args, shadows, _) in PEERS.iter().filter(|p| p.1 == b) {
                eprintln!("[bench] round {}/{rounds}: {}", round + 1, args.join(" "));
                for (label, v) in parse_peer(&run_peer(&python, args)?) {
                    match theirs.iter_mut().find(|(s, l, _)| s == shadows && *l == label) {
                        Some((_, _, vs)) => vs.push(v),
                        None => theirs.push((shadows.to_string(), label, vec![v])),
                    }
                }
            }
        }
    }
    // The product peak: the best rate of the gemm bench; each training step's FLOP rate as a share of it.
    let peak = ours
        .iter()
        .filter(|(r, _)| r.bench == "gemm")
        .filter_map(|(r, _)| gflops(r.throughput.as_deref()?))
        .fold(None, |a: Option<f64>, b| Some(a.map_or(b, |a| a.max(b))));
    let flops = step_flops();
    let mut table = String::from(
        "| bench | case | mosyn median | throughput | GFLOP/s (of peak) | peer median | peer / mosyn |\n|---|---|---|---|---|---|---|\n",
    );
    let mut json = String::from("[\n");
    let count = ours.len();
    for (i, (row, v)) in ours.iter_mut().enumerate() {
        let m = median(v);
        let pair = PEERS
            .iter()
            .filter(|p| p.1 == row.bench)
            .flat_map(|p| p.2.iter())
            .find(|(ours_name, _)| *ours_name == row.name)
            .and_then(|(_, label)| theirs.iter_mut().find(|(s, l, _)| *s == row.bench && l == label))
            .map(|(_, label, vs)| (label.clone(), median(vs)));
        let tp = row.throughput.clone().unwrap_or_default();
        let rate = (row.bench == "recurrent_step")
            .then(|| flops.iter().find(|(n, _)| *n == row.name))
            .flatten()
            .map(|(_, f)| (f / 1e9, f / 1e6 / m));
        let rate_cell = match (rate, peak) {
            (Some((_, r)), Some(p)) => format!("{r:.1} ({:.0}%)", 100.0 * r / p),
            (Some((_, r)), None) => format!("{r:.1}"),
            _ => String::new(),
        };
        let rate_json = match rate {
            Some((g, r)) => format!(
                ", \"gflop\": {g}, \"gflop_per_s\": {r}, \"share_of_peak\": {}",
                peak.map_or("null".to_string(), |p| (r / p).to_string())
            ),
            None => String::new(),
        };
        let (pm, ratio) = match &pair {
            Some((_, p)) => (format!("{p:.2} ms"), format!("{:.2}x", p / m)),
            None => (String::new(), String::new()),
        };
        let _ = writeln!(
            table,
            "| {} | {} | {m:.2} ms | {tp} | {rate_cell} | {pm} | {ratio} |",
            row.bench, row.name
        );
        let peer_json = match &pair {
            Some((l, p)) => format!(
                ", \"peer\": {}, \"peer_median_ms\": {p}, \"peer_over_mosyn\": {}",
                json_str(l),
                p / m
            ),
            None => String::new(),
        };
        let _ = writeln!(
            json,
            "  {{\"bench\": {}, \"case\": {}, \"median_ms\": {m}, \"rounds\": {}, \"throughput\": {}{rate_json}{peer_json}}}{}",
            json_str(&row.bench),
            json_str(&row.name),
            v.len(),
            row.throughput.as_deref().map_or("null".to_string(), json_str),
            if i + 1 < count { "," } else { "" }
        );
    }
    json.push_str("]\n");
    // The ODE solves' memory: through the solver keeps every step's graph, the adjoint does not.
    let memory = if epochs_only { Vec::new() } else { ode_memory()? };
    if let Some((_, floor)) = memory.first() {
        let _ = writeln!(
            table,
            "\n| dopri5 memory (one process each) | peak RSS | above a process that solves nothing |\n|---|---|---|"
        );
        for (case, mib) in &memory[1..] {
            let _ = writeln!(table, "| {case} | {mib:.1} MiB | {:.1} MiB |", mib - floor);
        }
    }
    let mem_json: Vec<String> =
        memory.iter().map(|(c, m)| format!("{{\"case\": {}, \"peak_rss_mb\": {m}}}", json_str(c))).collect();
    // One whole epoch of every model: steps per second and peak memory of the process.
    let epochs = crate::epochs::epochs(quick)?;
    let _ = writeln!(
        table,
        "\n| one epoch on the embedded data | steps | seconds | steps/s | peak RSS |\n|---|---|---|---|---|"
    );
    let mut ej = Vec::new();
    for e in &epochs {
        let rss = e.peak_rss_mb.map_or(String::new(), |m| format!("{m:.0} MiB"));
        let _ = writeln!(
            table,
            "| {} | {} | {:.1} | {:.2} | {rss} |",
            e.case, e.steps, e.seconds, e.steps_per_second
        );
        ej.push(format!(
            "{{\"case\": {}, \"steps\": {}, \"seconds\": {}, \"steps_per_second\": {}, \"peak_rss_mb\": {}}}",
            json_str(&e.case),
            e.steps,
            e.seconds,
            e.steps_per_second,
            e.peak_rss_mb.map_or("null".to_string(), |m| m.to_string())
        ));
    }
    let json = format!(
        "{{\"product_peak_gflop_per_s\": {}, \"benches\": {}, \"ode_memory\": [{}], \"epochs\": [{}]}}\n",
        peak.map_or("null".to_string(), |p| p.to_string()),
        json.trim_end(),
        mem_json.join(", "),
        ej.join(", ")
    );
    let dir = root().join("target/bench");
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let path = dir.join("results.json");
    crate::write_file(&path, json)?;
    println!("{table}\n(one thread; written to {})", path.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_divan_tables_with_groups_and_throughput() {
        let text = "decompose             fastest       │ slowest       │ median        │ mean          │ samples │ iters
├─ box3_reflect                     │               │               │               │         │
│  ├─ 2               32.21 ms      │ 45.03 ms      │ 33.46 ms      │ 34.01 ms      │ 20      │ 20
│  │                  1.562 GB/s    │ 1.117 GB/s    │ 1.504 GB/s    │ 1.479 GB/s    │         │
│  ╰─ 4               80.37 ms      │ 110.9 ms      │ 91.94 ms      │ 94.57 ms      │ 20      │ 20
╰─ forward_backward          94.59 ms      │ 145.9 ms      │ 110.7 ms      │ 112.5 ms      │ 10      │ 10
";
        let rows = parse_divan("decompose", text);
        let got: Vec<(String, f64, Option<String>)> =
            rows.iter().map(|r| (r.name.clone(), r.median_ms, r.throughput.clone())).collect();
        assert_eq!(
            got,
            [
                ("box3_reflect/2".to_string(), 33.46, Some("1.504 GB/s".to_string())),
                ("box3_reflect/4".to_string(), 91.94, None),
                ("forward_backward".to_string(), 110.7, None),
            ]
        );
        let p = parse_peer(
            "torch rk4 threads 1: 452904 parameters, loss 2.9688, nfe 252, fwd+bwd median 198.1 ms (min 192.5)\n",
        );
        assert_eq!(p, [("torch rk4 threads 1".to_string(), 198.1)]);
        assert_eq!(millis("3.954", "s"), Some(3954.0));
        assert_eq!(gflops("95.5 Gitem/s"), Some(95.5));
        assert_eq!(gflops("1.2 Titem/s"), Some(1200.0));
        assert_eq!(gflops("1.504 GB/s"), None);
    }
}
