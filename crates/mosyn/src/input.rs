//! Reading the motion file a command names, and choosing how outputs are written.

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use mosyn_data::Take;

/// Reads FILE (`.bvh`, expmap `.txt` / `.txt.gz`, `.npy`).
pub fn read_take(path: &Path) -> Result<Take> {
    Ok(Take::read(path, None)?)
}

/// Output file kinds by extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutKind {
    /// `.npy`
    Npy,
    /// `.csv`
    Csv,
    /// `.bvh`
    Bvh,
}

/// The kind of `path` by its extension, if it is one of `allowed`.
pub fn out_kind(path: &Path, allowed: &[OutKind]) -> Result<OutKind> {
    let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    let kind = match ext.as_str() {
        "npy" => OutKind::Npy,
        "csv" => OutKind::Csv,
        "bvh" => OutKind::Bvh,
        _ => bail!("{}: unknown output type '.{ext}' (expected {})", path.display(), names(allowed)),
    };
    if !allowed.contains(&kind) {
        bail!("{}: this output must be {}", path.display(), names(allowed));
    }
    Ok(kind)
}

fn names(kinds: &[OutKind]) -> String {
    kinds
        .iter()
        .map(|k| match k {
            OutKind::Npy => ".npy",
            OutKind::Csv => ".csv",
            OutKind::Bvh => ".bvh",
        })
        .collect::<Vec<_>>()
        .join(" or ")
}

/// Fails early (before any work) when the folder an output goes to does not exist.
pub fn check_out_dir(path: &Path) -> Result<()> {
    let dir: PathBuf = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
    if !dir.is_dir() {
        bail!("{}: the folder {} does not exist", path.display(), dir.display());
    }
    Ok(())
}
