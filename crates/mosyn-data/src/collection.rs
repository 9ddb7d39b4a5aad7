//! Loading a folder of takes: the CMU benchmark layout (`train/<action>/*.txt[.gz]`, `test/...`) or a folder of
//! BVH files with Bandai-style `.json` labels; and deterministic splits by whole take.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::take::Take;

/// The takes of a data folder.
#[derive(Debug, Clone)]
pub struct Collection {
    /// The folder.
    pub root: PathBuf,
    /// Training takes (all takes, for a folder without a split).
    pub train: Vec<Take>,
    /// Test takes (empty for a folder without a split).
    pub test: Vec<Take>,
}

impl Collection {
    /// The actions (the `action` label) with their number of train and test takes; an action missing from one
    /// split shows 0 there.
    pub fn actions(&self) -> BTreeMap<String, (usize, usize)> {
        let mut out: BTreeMap<String, (usize, usize)> = BTreeMap::new();
        for t in &self.train {
            if let Some(a) = t.labels.get("action") {
                out.entry(a.clone()).or_default().0 += 1;
            }
        }
        for t in &self.test {
            if let Some(a) = t.labels.get("action") {
                out.entry(a.clone()).or_default().1 += 1;
            }
        }
        out
    }

    /// Total frames in both splits.
    pub fn frames(&self) -> usize {
        self.train.iter().chain(&self.test).map(Take::frames).sum()
    }
}

fn sorted_entries(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .map(|e| e.map(|e| e.path()).map_err(|e| Error::io(dir, e)))
        .collect::<Result<_>>()?;
    v.sort_by_key(|p| natural_key(p));
    Ok(v)
}

/// Sort key that orders `walking_2` before `walking_10`.
fn natural_key(p: &Path) -> Vec<(String, u64)> {
    let s = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let mut out = Vec::new();
    let mut text = String::new();
    let mut num = String::new();
    for ch in s.chars() {
        if ch.is_ascii_digit() {
            num.push(ch);
        } else {
            if !num.is_empty() {
                out.push((std::mem::take(&mut text), num.parse().unwrap_or(u64::MAX)));
                num.clear();
            }
            text.push(ch);
        }
    }
    out.push((text, num.parse().unwrap_or(0)));
    out
}

fn is_expmap_file(p: &Path) -> bool {
    let n = p.to_string_lossy();
    n.ends_with(".txt") || n.ends_with(".txt.gz")
}

/// Loads `dir`: the CMU layout when it has `train/` or `test/`, else every `.bvh` in it (or in `dir/data/`).
pub fn load_collection(dir: &Path) -> Result<Collection> {
    if !dir.is_dir() {
        return Err(Error::invalid(dir, "not a folder"));
    }
    if dir.join("train").is_dir() || dir.join("test").is_dir() {
        load_split_folder(dir)
    } else {
        load_bvh_folder(dir)
    }
}

fn load_split(dir: &Path, split: &str) -> Result<Vec<Take>> {
    let base = dir.join(split);
    if !base.is_dir() {
        return Ok(Vec::new());
    }
    let mut takes = Vec::new();
    for action_dir in sorted_entries(&base)?.into_iter().filter(|p| p.is_dir()) {
        let action = action_dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        for file in sorted_entries(&action_dir)?
            .into_iter()
            .filter(|p| is_expmap_file(p) || p.to_string_lossy().ends_with(".bvh"))
        {
            let mut take = Take::read(&file, None)?;
            take.name = format!("{action}/{}", take.name);
            take.labels.insert("action".into(), action.clone());
            take.labels.insert("split".into(), split.into());
            takes.push(take);
        }
    }
    Ok(takes)
}

fn load_split_folder(dir: &Path) -> Result<Collection> {
    let train = load_split(dir, "train")?;
    let test = load_split(dir, "test")?;
    let c = Collection { root: dir.to_path_buf(), train, test };
    check_same_layout(&c)?;
    Ok(c)
}

fn check_same_layout(c: &Collection) -> Result<()> {
    let mut all = c.train.iter().chain(&c.test);
    let Some(first) = all.next() else {
        return Err(Error::invalid(&c.root, "no motion files found"));
    };
    for t in all {
        if !t.layout.same_structure(&first.layout) {
            return Err(Error::invalid(
                &c.root,
                format!(
                    "{} is {}, but {} is {}",
                    t.name,
                    t.layout.describe(),
                    first.name,
                    first.layout.describe()
                ),
            ));
        }
    }
    Ok(())
}

/// Label names from a Bandai `cfg/<kind>_label.txt` (line i names label i), if the file exists.
fn label_names(cfg: &Path, kind: &str) -> Result<Option<Vec<String>>> {
    let p = cfg.join(format!("{kind}_label.txt"));
    if !p.is_file() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&p).map_err(|e| Error::io(&p, e))?;
    Ok(Some(
        text.lines()
            .map(|l| {
                let l = l.trim();
                l.strip_prefix("dataset-1_").unwrap_or(l).to_string()
            })
            .collect(),
    ))
}

fn load_bvh_folder(dir: &Path) -> Result<Collection> {
    let data = if dir.join("data").is_dir() { dir.join("data") } else { dir.to_path_buf() };
    let cfg = dir.join("cfg");
    let names: BTreeMap<&str, Option<Vec<String>>> =
        [("content", label_names(&cfg, "content")?), ("style", label_names(&cfg, "style")?)]
            .into_iter()
            .collect();
    let mut takes = Vec::new();
    for file in sorted_entries(&data)?.into_iter().filter(|p| p.to_string_lossy().ends_with(".bvh")) {
        let mut take = Take::read(&file, None)?;
        let json = file.with_extension("json");
        if json.is_file() {
            let text = std::fs::read_to_string(&json).map_err(|e| Error::io(&json, e))?;
            let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
                Error::invalid(&json, format!("line {}, column {}: {e}", e.line(), e.column()))
            })?;
            let obj =
                v.as_object().ok_or_else(|| Error::invalid(&json, "expected a JSON object of labels"))?;
            for (key, value) in obj {
                let label = match (value.as_u64(), names.get(key.as_str()).and_then(Option::as_ref)) {
                    (Some(i), Some(list)) => {
                        usize::try_from(i).ok().and_then(|i| list.get(i)).cloned().ok_or_else(|| {
                            Error::invalid(&json, format!("{key} label {i} is not in cfg/{key}_label.txt"))
                        })?
                    }
                    _ => value.as_str().map_or_else(|| value.to_string(), str::to_string),
                };
                take.labels.insert(key.clone(), label);
            }
        }
        takes.push(take);
    }
    let c = Collection { root: dir.to_path_buf(), train: takes, test: Vec::new() };
    check_same_layout(&c)?;
    Ok(c)
}

/// FNV-1a, 64 bit: a stable hash (std's `DefaultHasher` may change between Rust releases).
fn fnv1a(seed: u64, s: &str) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325_u64 ^ seed.wrapping_mul(0x9e37_79b9_7f4a_7c15);
    for b in s.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// The label a split is stratified by: `action` (CMU layout), else `content` (Bandai), else none.
fn stratum(t: &Take) -> String {
    t.labels.get("action").or_else(|| t.labels.get("content")).cloned().unwrap_or_default()
}

/// Splits `takes` by whole take into (kept, held out), stratified by action (or content) label: in every group
/// of `n >= 2` takes, `round(fraction n)` takes (at least 1, at most `n - 1`) whose names hash lowest with `seed`
/// are held out, so every action stays in both parts; groups of one take stay whole. Deterministic, and
/// independent of the order the takes come in.
pub fn split_by_take(takes: Vec<Take>, fraction: f64, seed: u64) -> (Vec<Take>, Vec<Take>) {
    if fraction.is_nan() || fraction <= 0.0 {
        return (takes, Vec::new());
    }
    let mut groups: BTreeMap<String, Vec<(u64, usize)>> = BTreeMap::new();
    for (i, t) in takes.iter().enumerate() {
        groups.entry(stratum(t)).or_default().push((fnv1a(seed, &t.name), i));
    }
    let mut held_set = std::collections::HashSet::new();
    for members in groups.values_mut() {
        let n = members.len();
        if n < 2 {
            continue;
        }
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let held = ((fraction.min(1.0) * n as f64).round() as usize).clamp(1, n - 1);
        members.sort_unstable();
        held_set.extend(members[..held].iter().map(|&(_, i)| i));
    }
    let (mut kept, mut out) = (Vec::new(), Vec::new());
    for (i, t) in takes.into_iter().enumerate() {
        if held_set.contains(&i) { out.push(t) } else { kept.push(t) }
    }
    (kept, out)
}
