//! BVH files: a [`Skeleton`] and its [`Motion`], read from and written to text.

mod parse;
mod write;

use std::path::Path;

use ndarray::Array2;

use crate::error::{Error, Result};
use crate::skeleton::Skeleton;
use crate::text::read_text;

pub use parse::parse_bvh;
pub use write::{Precision, write_bvh};

/// The MOTION part of a BVH file.
#[derive(Debug, Clone, PartialEq)]
pub struct Motion {
    /// Seconds per frame (`Frame Time:`).
    pub frame_time: f64,
    /// Channel values, frames x channels, in file order and file units (degrees for rotations).
    pub values: Array2<f64>,
}

impl Motion {
    /// Frames per second.
    pub fn fps(&self) -> f64 {
        1.0 / self.frame_time
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.values.nrows()
    }
}

/// A whole BVH file.
#[derive(Debug, Clone, PartialEq)]
pub struct Bvh {
    /// HIERARCHY.
    pub skeleton: Skeleton,
    /// MOTION.
    pub motion: Motion,
}

/// Reads a BVH file (plain or gzip'd); errors name the file and line.
pub fn read_bvh(path: &Path) -> Result<Bvh> {
    let text = read_text(path)?;
    parse_bvh(&text).map_err(|e| Error::parse(path, e))
}
