//! A content checksum of a data folder, so that a run records exactly which data it saw.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// FNV-1a (64 bit) over every file below `dir` — relative path, then bytes — in sorted path order, as
/// `fnv1a64:<16 hex digits>`. Hidden files are skipped.
pub fn folder_checksum(dir: &Path) -> Result<String> {
    let mut files: Vec<PathBuf> = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).map_err(|e| Error::io(&d, e))? {
            let p = e.map_err(|e| Error::io(&d, e))?.path();
            if p.file_name().is_some_and(|n| n.to_string_lossy().starts_with('.')) {
                continue;
            }
            if p.is_dir() { stack.push(p) } else { files.push(p) }
        }
    }
    files.sort();
    let mut h = FNV_START;
    for f in &files {
        h = fnv1a64(h, f.strip_prefix(dir).unwrap_or(f).to_string_lossy().as_bytes());
        h = fnv1a64(h, &std::fs::read(f).map_err(|e| Error::io(f, e))?);
    }
    Ok(format!("fnv1a64:{h:016x}"))
}

const FNV_START: u64 = 0xcbf2_9ce4_8422_2325;

/// FNV-1a (64 bit) of `bytes` continuing from the hash `h`.
fn fnv1a64(mut h: u64, bytes: &[u8]) -> u64 {
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// FNV-1a (64 bit) of `bytes`, as `fnv1a64:<16 hex digits>` (a file's identity: a checkpoint records its
/// files' so that a state is never resumed with another run's weights).
pub fn bytes_checksum(bytes: &[u8]) -> String {
    format!("fnv1a64:{:016x}", fnv1a64(FNV_START, bytes))
}
