//! Windows of the embedded CMU set (`fixtures/cmu`) at 30 frames/s, as the tests and benchmarks of every model
//! crate read them.

use ndarray::Array2;

use crate::error::{Error, Result};
use crate::{Dataset, DatasetConfig, Split, load_collection, paths};

/// Model-space windows of one split with their frame rate and width.
#[derive(Debug, Clone)]
pub struct Windows {
    /// `T x D` windows.
    pub windows: Vec<Array2<f64>>,
    /// Frames per second.
    pub fps: f64,
    /// Dimensions `D`.
    pub dims: usize,
}

impl Windows {
    /// `n` windows spread evenly over the set (every `len / n`-th).
    pub fn spread(&self, n: usize) -> Vec<ndarray::ArrayView2<'_, f64>> {
        let every = (self.windows.len() / n.max(1)).max(1);
        self.windows.iter().step_by(every).take(n).map(|a| a.view()).collect()
    }
}

/// Every window of `frames` frames, `stride` apart, of `split` of the embedded CMU set (downsampled by 2).
pub fn embedded_windows(frames: usize, stride: usize, split: Split) -> Result<Windows> {
    let dir = paths::embedded_cmu()
        .ok_or_else(|| Error::Usage("no fixtures/cmu folder (set MOSYN_FIXTURES)".into()))?;
    let cfg = DatasetConfig { downsample: 2, window: frames, stride, ..DatasetConfig::default() };
    let d = Dataset::build(load_collection(&dir)?, cfg)?;
    let windows = d.windows(split).into_iter().map(|r| d.window(split, r)).collect::<Result<_>>()?;
    Ok(Windows { windows, fps: d.train.first().map_or(30.0, |t| t.fps), dims: d.space.dims() })
}
