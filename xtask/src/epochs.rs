//! The macro benchmark of `cargo xtask bench`: one whole training epoch of every model on the embedded data, at
//! two sizes (the small presets and the paper / DVAE ones) and bands 1 and 3, one thread each, through the
//! `mosyn` binary; it reads back each run's `resources.json` (steps per second, peak resident memory).

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use mosyn_experiment::ModelKind;

use crate::{cargo, root};

/// One epoch run's figures.
#[derive(Debug, Clone)]
pub struct Epoch {
    pub case: String,
    pub steps: f64,
    pub seconds: f64,
    pub steps_per_second: f64,
    pub peak_rss_mb: Option<f64>,
}

/// The number after `"key":` in a flat JSON text (the `resources.json` that `mosyn train` writes).
pub fn json_number(text: &str, key: &str) -> Option<f64> {
    let at = text.find(&format!("\"{key}\""))?;
    let rest = text[at + key.len() + 2..].trim_start().strip_prefix(':')?.trim_start();
    let end = rest.find(|c: char| !(c.is_ascii_digit() || "+-.eE".contains(c))).unwrap_or(rest.len());
    rest[..end].parse().ok()
}

/// The grid: (model, size preset) pairs; `quick` keeps the small presets.
fn grid(quick: bool) -> Vec<(ModelKind, &'static str)> {
    let mut g: Vec<_> = ModelKind::ALL.iter().map(|&m| (m, "small")).collect();
    if !quick {
        g.extend([(ModelKind::LatentOde, "paper"), (ModelKind::Vrnn, "dvae"), (ModelKind::Storn, "dvae")]);
    }
    g
}

/// Runs one epoch of every case of the grid for bands 1 and 3.
pub fn epochs(quick: bool) -> Result<Vec<Epoch>, String> {
    let mut build = cargo();
    build.args(["build", "--release", "-p", "mosyn", "--quiet"]);
    if !build.status().map_err(|e| format!("cargo build: {e}"))?.success() {
        return Err("building mosyn failed".into());
    }
    let bin = root().join("target/release/mosyn");
    let base = root().join("target/bench/epoch");
    let mut out = Vec::new();
    for (model, size) in grid(quick) {
        for bands in [1usize, 3] {
            let case = format!("{model} {size} k={bands}");
            let dir = base.join(format!("{model}-{size}-k{bands}"));
            let _ = std::fs::remove_dir_all(&dir);
            eprintln!("[bench] one epoch: {case}");
            let t = Instant::now();
            let status = Command::new(&bin)
                .args(["train", "--model", model.name(), "--preset", size, "--bands", &bands.to_string()])
                .args(["--epochs", "1", "--seed", "1", "--out"])
                .arg(&dir)
                .env("RAYON_NUM_THREADS", "1")
                .output()
                .map_err(|e| format!("{case}: cannot start mosyn: {e}"))?;
            if !status.status.success() {
                return Err(format!("{case}: {}", String::from_utf8_lossy(&status.stderr).trim()));
            }
            let text = read(&dir.join("resources.json"))?;
            let num =
                |k: &str| json_number(&text, k).ok_or_else(|| format!("{case}: resources.json has no {k}"));
            let (steps, seconds, steps_per_second) =
                (num("steps")?, num("seconds")?, num("steps_per_second")?);
            let peak_rss_mb = json_number(&text, "peak_rss_mb");
            out.push(Epoch { case, steps, seconds, steps_per_second, peak_rss_mb });
            eprintln!("        {:.1} s wall", t.elapsed().as_secs_f64());
        }
    }
    Ok(out)
}

fn read(p: &Path) -> Result<String, String> {
    std::fs::read_to_string(p).map_err(|e| format!("{}: {e}", p.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_from_flat_json() {
        let t = "{\n  \"peak_rss_mb\": 123.5,\n  \"seconds\": 2e1,\n  \"steps\": 35,\n  \"x\": null\n}";
        assert_eq!(json_number(t, "peak_rss_mb"), Some(123.5));
        assert_eq!(json_number(t, "seconds"), Some(20.0));
        assert_eq!(json_number(t, "steps"), Some(35.0));
        assert_eq!(json_number(t, "x"), None);
        assert_eq!(json_number(t, "missing"), None);
    }
}
