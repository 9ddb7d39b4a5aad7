//! `manifest.json`: what a folder of expmap files is (frame rate, source rate, format, skeleton).

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// The manifest of a data folder such as `fixtures/cmu/`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Manifest {
    /// A name for the data set.
    pub name: String,
    /// Frames per second of the stored rows.
    pub fps: f64,
    /// Frames per second of the original capture.
    pub source_fps: f64,
    /// Stored = every `downsampled_by`-th source frame, starting at frame 0.
    pub downsampled_by: usize,
    /// File format (`expmap-text`).
    pub format: String,
    /// Skeleton name (`cmu`).
    pub skeleton: String,
    /// Significant digits the values were written with (0: as in the source).
    #[serde(default)]
    pub digits: usize,
    /// Where the data came from.
    #[serde(default)]
    pub source: String,
}

impl Manifest {
    /// Reads `path`.
    pub fn read(path: &Path) -> Result<Manifest> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let m: Manifest = serde_json::from_str(&text)
            .map_err(|e| Error::invalid(path, format!("line {}, column {}: {e}", e.line(), e.column())))?;
        if !(m.fps.is_finite() && m.fps > 0.0) || m.downsampled_by == 0 {
            return Err(Error::invalid(path, "fps must be positive and downsampled_by at least 1"));
        }
        Ok(m)
    }

    /// The `manifest.json` in the folder of `file` or up to three folders above it, if any.
    pub fn find_for(file: &Path) -> Result<Option<Manifest>> {
        let mut dir: Option<PathBuf> = file.parent().map(Path::to_path_buf);
        for _ in 0..4 {
            let Some(d) = dir else { break };
            let candidate = d.join("manifest.json");
            if candidate.is_file() {
                return Manifest::read(&candidate).map(Some);
            }
            dir = d.parent().map(Path::to_path_buf);
        }
        Ok(None)
    }
}
