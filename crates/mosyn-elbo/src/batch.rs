//! `BandBatch`: banded windows as tensors — the one place where ndarray data becomes candle tensors.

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

fn band_err(e: mosyn_bands::BandError) -> candle_core::Error {
    candle_core::Error::Msg(format!("decomposition: {e}"))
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
        let Some(first) = windows.first() else { candle_core::bail!("a batch needs at least one window") };
        let (t, d) = first.dim();
        if let Some(w) = windows.iter().find(|w| w.dim() != (t, d)) {
            candle_core::bail!("windows differ in shape: {:?} and {:?}", w.dim(), (t, d));
        }
        let k = spec.bands;
        let mut bands = Vec::with_capacity(windows.len() * k * t * d);
        let mut x = Vec::with_capacity(windows.len() * t * d);
        for w in windows {
            let b = spec.decompose(*w).map_err(band_err)?;
            bands.extend(b.as_array().iter().copied());
            x.extend(w.iter().copied());
        }
        let n = windows.len();
        Ok(BandBatch {
            bands: Tensor::from_vec(bands, (n, k, t, d), device)?.to_dtype(dtype)?,
            x: Tensor::from_vec(x, (n, t, d), device)?.to_dtype(dtype)?,
            times: (0..t).map(|i| i as f64 / fps).collect(),
            fps,
            spec: *spec,
        })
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
