//! The embedded CMU set (`fixtures/cmu`) at 30 frames/s as a dataset, and its windows as the tests, benchmarks
//! and examples of every model crate read them.

use ndarray::Array2;

use crate::error::Result;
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

/// The embedded CMU set as `mosyn train` builds it by default (downsampled by 2 to 30 frames/s, unwrapped Euler
/// angles, the root in its ground frame on a level floor, normalised with training statistics), with windows of
/// `window` frames `stride` apart; an error that says how to point at the set when it is not found
/// ([`paths::require_embedded_cmu`]).
///
/// ```
/// use mosyn_data::Split;
///
/// if mosyn_data::paths::embedded_cmu().is_none() { return Ok(()) } // no fixtures: nothing to read
/// let data = mosyn_data::embedded::embedded_dataset(32, 8)?;
/// assert_eq!(data.train[0].fps, 30.0);
/// assert!(data.windows(Split::Test).len() > 100);
/// # Ok::<(), mosyn_data::Error>(())
/// ```
pub fn embedded_dataset(window: usize, stride: usize) -> Result<Dataset> {
    let dir = paths::require_embedded_cmu()?;
    let cfg = DatasetConfig { downsample: 2, window, stride, ..DatasetConfig::default() };
    Dataset::build(load_collection(&dir)?, cfg)
}

/// Every window of `frames` frames, `stride` apart, of `split` of the embedded CMU set ([`embedded_dataset`]).
pub fn embedded_windows(frames: usize, stride: usize, split: Split) -> Result<Windows> {
    let d = embedded_dataset(frames, stride)?;
    let windows = d.windows(split).into_iter().map(|r| d.window(split, r)).collect::<Result<_>>()?;
    Ok(Windows { windows, fps: d.train.first().map_or(30.0, |t| t.fps), dims: d.space.dims() })
}
