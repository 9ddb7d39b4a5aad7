//! `BandBatch`: banded windows as tensors — the one place where ndarray data becomes candle tensors; and
//! `BandedWindows`, a set of windows decomposed once, from which batches are gathered.

use crate::ElboError;
use candle_core::{DType, Device, Result, Tensor};
use mosyn_bands::BandSpec;
use ndarray::ArrayView2;

/// A batch of windows and their bands.
#[derive(Debug, Clone)]
pub struct BandBatch {
    /// `(B, K, T, D)`: band 0 the base, then textures coarse to fine.
    pub bands: Tensor,
    /// `(B, T, D)`: the windows themselves (the sum over bands).
    pub x: Tensor,
    /// Frame times in seconds from the window start (`T` values).
    pub times: Vec<f64>,
    /// Frames per second.
    pub fps: f64,
    /// The decomposition that made the bands.
    pub spec: BandSpec,
}

fn batch_err(message: impl Into<String>) -> candle_core::Error {
    ElboError::Batch(message.into()).into_candle()
}

fn band_err(e: mosyn_bands::BandError) -> candle_core::Error {
    ElboError::Decomposition(e.to_string()).into_candle()
}

impl BandBatch {
    /// Decomposes each window (`T x D`, all the same shape) with `spec` and stacks them.
    pub fn from_windows(
        windows: &[ArrayView2<'_, f64>],
        spec: &BandSpec,
        fps: f64,
        dtype: DType,
        device: &Device,
    ) -> Result<BandBatch> {
        Ok(BandedWindows::new(windows, spec, fps, dtype, device)?.all)
    }

    /// Windows `B`.
    pub fn size(&self) -> usize {
        self.x.dims()[0]
    }

    /// Bands `K`.
    pub fn band_count(&self) -> usize {
        self.bands.dims()[1]
    }

    /// Frames `T`.
    pub fn frames(&self) -> usize {
        self.x.dims()[1]
    }

    /// Dimensions `D`.
    pub fn dims(&self) -> usize {
        self.x.dims()[2]
    }

    /// Band `j`, `(B, T, D)`.
    pub fn band(&self, j: usize) -> Result<Tensor> {
        self.bands.narrow(1, j, 1)?.squeeze(1)
    }
}

/// `(N, K, T, D)` bands and `(N, T, D)` windows in `T`, converted value by value as `to_dtype` converts (so the
/// f64 copy of every band is never held at once).
fn tensors<T: candle_core::WithDType>(
    windows: &[ArrayView2<'_, f64>],
    spec: &BandSpec,
    (t, d): (usize, usize),
    device: &Device,
) -> Result<(Tensor, Tensor)> {
    let (n, k) = (windows.len(), spec.bands);
    let mut bands = Vec::with_capacity(n * k * t * d);
    let mut x = Vec::with_capacity(n * t * d);
    let mut scratch = ndarray::Array3::<f64>::zeros((k, t, d));
    for w in windows {
        spec.decompose_into(*w, &mut scratch).map_err(band_err)?;
        bands.extend(scratch.iter().map(|&v| T::from_f64(v)));
        x.extend(w.iter().map(|&v| T::from_f64(v)));
    }
    Ok((Tensor::from_vec(bands, (n, k, t, d), device)?, Tensor::from_vec(x, (n, t, d), device)?))
}

/// Windows of one shape decomposed once, as `(N, K, T, D)` bands and `(N, T, D)` windows in the training dtype:
/// a training step gathers its batch ([`Self::batch`]) instead of smoothing its windows again. A gathered batch
/// equals [`BandBatch::from_windows`] of the same windows bitwise.
#[derive(Debug, Clone)]
pub struct BandedWindows {
    all: BandBatch,
}

impl BandedWindows {
    /// Decomposes every window (`T x D`, all the same shape) with `spec`.
    pub fn new(
        windows: &[ArrayView2<'_, f64>],
        spec: &BandSpec,
        fps: f64,
        dtype: DType,
        device: &Device,
    ) -> Result<BandedWindows> {
        let Some(first) = windows.first() else { return Err(batch_err("a batch needs at least one window")) };
        let (t, d) = first.dim();
        if let Some(w) = windows.iter().find(|w| w.dim() != (t, d)) {
            return Err(batch_err(format!("windows differ in shape: {:?} and {:?}", w.dim(), (t, d))));
        }
        let n = windows.len();
        let (bands, x) = match dtype {
            DType::F32 => tensors::<f32>(windows, spec, (t, d), device)?,
            DType::F64 => tensors::<f64>(windows, spec, (t, d), device)?,
            _ => {
                let (b, x) = tensors::<f64>(windows, spec, (t, d), device)?;
                (b.to_dtype(dtype)?, x.to_dtype(dtype)?)
            }
        };
        debug_assert_eq!(bands.dims(), [n, spec.bands, t, d]);
        let all = BandBatch { bands, x, times: (0..t).map(|i| i as f64 / fps).collect(), fps, spec: *spec };
        Ok(BandedWindows { all })
    }

    /// The number of windows.
    pub fn len(&self) -> usize {
        self.all.size()
    }

    /// Whether there are none (never: [`Self::new`] needs one).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The batch of windows `idx` (indices into the windows given to [`Self::new`], in that order).
    pub fn batch(&self, idx: &[usize]) -> Result<BandBatch> {
        if let Some(&i) = idx.iter().find(|&&i| i >= self.len()) {
            return Err(batch_err(format!("window {i} of {}", self.len())));
        }
        if idx.is_empty() {
            return Err(batch_err("a batch needs at least one window"));
        }
        let at = Tensor::from_vec(
            idx.iter().map(|&i| i as u32).collect::<Vec<_>>(),
            idx.len(),
            self.all.x.device(),
        )?;
        Ok(BandBatch {
            bands: self.all.bands.index_select(&at, 0)?,
            x: self.all.x.index_select(&at, 0)?,
            ..self.all.clone()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A gathered batch is the batch of the same windows decomposed on their own, bitwise, in f32 and f64.
    #[test]
    fn a_gathered_batch_equals_the_windows_decomposed_again() -> Result<()> {
        let spec = BandSpec::with_bands(3);
        let windows: Vec<ndarray::Array2<f64>> = (0..5)
            .map(|w| {
                ndarray::Array2::from_shape_fn((9, 4), |(i, j)| (0.3 * (i * 4 + j + 7 * w) as f64).sin())
            })
            .collect();
        let views: Vec<_> = windows.iter().map(|w| w.view()).collect();
        for dtype in [DType::F32, DType::F64] {
            let once = BandedWindows::new(&views, &spec, 30.0, dtype, &Device::Cpu)?;
            let idx = [3, 0, 3, 4];
            let got = once.batch(&idx)?;
            let picked: Vec<_> = idx.iter().map(|&i| views[i]).collect();
            let want = BandBatch::from_windows(&picked, &spec, 30.0, dtype, &Device::Cpu)?;
            let bits = |t: &Tensor| -> Result<Vec<u64>> {
                Ok(t.to_dtype(DType::F64)?
                    .flatten_all()?
                    .to_vec1::<f64>()?
                    .iter()
                    .map(|v| v.to_bits())
                    .collect())
            };
            assert_eq!(bits(&got.bands)?, bits(&want.bands)?);
            assert_eq!(bits(&got.x)?, bits(&want.x)?);
            assert_eq!((got.times.clone(), got.fps, got.spec), (want.times, want.fps, want.spec));
            assert!(once.batch(&[5]).is_err() && once.batch(&[]).is_err());
        }
        Ok(())
    }
}
