//! Windows of the embedded CMU set (`fixtures/cmu`) at 30 frames/s, as the tests and benchmarks of every model
//! crate read them.

use std::path::Path;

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

/// Writes a benchmark's batch for its PyTorch peer: `DIR/NAME.npy` with the bands `(B, K, T, D)` (row-major
/// `values`) stored as `(B K, T, D)` float64, and `DIR/NAME.json` with the sizes and the frame rate. Plumbing of
/// the workspace's benchmarks, hidden from the documented API.
#[doc(hidden)]
pub fn write_peer_batch(dir: &Path, name: &str, values: Vec<f64>, shape: [usize; 4], fps: f64) -> Result<()> {
    let [b, k, t, d] = shape;
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let a = ndarray::Array3::from_shape_vec((b * k, t, d), values)
        .map_err(|e| Error::Usage(format!("peer batch {name}: {e}")))?;
    crate::write_array3(&dir.join(format!("{name}.npy")), &a)?;
    let meta = format!(r#"{{"batch": {b}, "bands": {k}, "frames": {t}, "dims": {d}, "fps": {fps}}}"#);
    crate::write_bytes_atomic(&dir.join(format!("{name}.json")), meta.as_bytes())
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
