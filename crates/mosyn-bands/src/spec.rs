//! `BandSpec`: how many bands, with which filter and boundary; and the decomposition it defines (Eq. 1-2).

use ndarray::{Array3, ArrayView2, NdFloat, s};
use rayon::prelude::*;

use crate::bands::Bands;
use crate::boundary::Boundary;
use crate::error::{BandError, Result};
use crate::filter::Filter;
use crate::smooth::{Job, decompose_into};

/// A decomposition: `bands = k` bands from `k - 1` smoothings with `filter`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BandSpec {
    /// Number of bands `k >= 1` (`1` = no decomposition).
    pub bands: usize,
    /// The smoothing filter.
    pub filter: Filter,
    /// Boundary handling.
    pub boundary: Boundary,
}

impl Default for BandSpec {
    /// 3 bands (the paper's experiments), the seed code's `box3` filter, the `odd` boundary.
    fn default() -> Self {
        BandSpec { bands: 3, filter: Filter::Box(3), boundary: Boundary::Odd }
    }
}

/// The most bands a spec may ask for.
pub const MAX_BANDS: usize = 64;

impl BandSpec {
    /// A spec with `bands` bands and the default filter and boundary.
    pub fn with_bands(bands: usize) -> BandSpec {
        BandSpec { bands, ..BandSpec::default() }
    }

    /// Checks the spec.
    pub fn validate(&self) -> Result<()> {
        if self.bands == 0 || self.bands > MAX_BANDS {
            return Err(BandError::InvalidSpec(format!(
                "bands must be in 1..={MAX_BANDS}, got {}",
                self.bands
            )));
        }
        self.filter.validate()
    }

    /// Decomposes `x` (`T x D`, time along rows) into `(K, T, D)` bands, every dimension independently.
    pub fn decompose<F: NdFloat>(&self, x: ArrayView2<'_, F>) -> Result<Bands<F>> {
        let mut data = Array3::<F>::zeros((self.bands, x.nrows(), x.ncols()));
        self.decompose_into(x, &mut data)?;
        Ok(Bands { data, spec: *self })
    }

    /// Like [`BandSpec::decompose`], into an existing `(K, T, D)` array (reused across calls: no allocation).
    pub fn decompose_into<F: NdFloat>(&self, x: ArrayView2<'_, F>, out: &mut Array3<F>) -> Result<()> {
        self.validate()?;
        let (frames, dims) = x.dim();
        if frames == 0 || dims == 0 {
            return Err(BandError::Empty { frames, dims });
        }
        if out.dim() != (self.bands, frames, dims) {
            return Err(BandError::InvalidSpec(format!(
                "the output array is {:?}, the decomposition is ({}, {frames}, {dims})",
                out.dim(),
                self.bands
            )));
        }
        let taps: Vec<F> =
            self.filter.taps()?.into_iter().map(|t| F::from(t).unwrap_or_else(F::zero)).collect();
        let x = x.as_standard_layout();
        let xs = x.as_slice().expect("standard layout");
        // One flat scan (a finite sum is finite; only then look for the culprit): ndarray's indexed iterator was
        // a tenth of the whole decomposition.
        if !xs.iter().fold(F::zero(), |a, &v| a + v * F::zero()).is_finite()
            && let Some(i) = xs.iter().position(|v| !v.is_finite())
        {
            return Err(BandError::NonFinite { frame: i / dims, dim: i % dims });
        }
        let out = out
            .as_slice_mut()
            .ok_or_else(|| BandError::InvalidSpec("the output array must be contiguous".into()))?;
        decompose_into(
            &Job { taps: &taps, boundary: self.boundary, k: self.bands, x: xs, frames, dims },
            out,
        );
        Ok(())
    }

    /// Decomposes the first `prefix` frames as a signal of their own: nothing after them is looked at, so the
    /// bands of an observed context do not depend on the future.
    ///
    /// ```
    /// use mosyn_bands::BandSpec;
    /// use ndarray::Array2;
    ///
    /// let spec = BandSpec::with_bands(3);
    /// let x = Array2::from_shape_fn((60, 1), |(t, _)| (t as f64 * 0.3).sin());
    /// let mut changed = x.clone();
    /// changed.slice_mut(ndarray::s![50.., ..]).fill(9.0); // another future
    /// let (a, b) = (spec.decompose_prefix(x.view(), 50)?, spec.decompose_prefix(changed.view(), 50)?);
    /// assert_eq!(a, b);
    /// # Ok::<(), mosyn_bands::BandError>(())
    /// ```
    pub fn decompose_prefix<F: NdFloat>(&self, x: ArrayView2<'_, F>, prefix: usize) -> Result<Bands<F>> {
        if prefix > x.nrows() {
            return Err(BandError::PrefixTooLong { prefix, frames: x.nrows() });
        }
        self.decompose(x.slice(s![..prefix, ..]))
    }

    /// Decomposes many signals (takes) in parallel; results in input order.
    ///
    /// ```
    /// use mosyn_bands::BandSpec;
    /// use ndarray::Array2;
    ///
    /// let takes: Vec<Array2<f64>> =
    ///     (1..4).map(|n| Array2::from_shape_fn((40 * n, 2), |(t, d)| (t as f64 * 0.2 + d as f64).cos())).collect();
    /// let views: Vec<_> = takes.iter().map(|x| x.view()).collect();
    /// let bands = BandSpec::with_bands(3).decompose_batch(&views)?;
    /// // One decomposition per take, in order; the base (band 0) carries most of a smooth signal's energy.
    /// assert_eq!(bands.iter().map(|b| b.frames()).collect::<Vec<_>>(), [40, 80, 120]);
    /// let e = bands[2].energy();
    /// assert!(e[0] > 10.0 * (e[1] + e[2]));
    /// # Ok::<(), mosyn_bands::BandError>(())
    /// ```
    pub fn decompose_batch<F: NdFloat>(&self, xs: &[ArrayView2<'_, F>]) -> Result<Vec<Bands<F>>> {
        xs.par_iter().map(|x| self.decompose(*x)).collect()
    }
}
