//! `BandSpec`: how many bands, with which filter and boundary; and the decomposition it defines (Eq. 1-2).

use ndarray::{Array3, ArrayView2, Axis, NdFloat, s};
use rayon::prelude::*;

use crate::bands::Bands;
use crate::boundary::Boundary;
use crate::error::{BandError, Result};
use crate::filter::Filter;
use crate::smooth::smooth;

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
    /// 3 bands (the paper's experiments), the seed code's `box3` filter, `reflect` boundary.
    fn default() -> Self {
        BandSpec { bands: 3, filter: Filter::Box(3), boundary: Boundary::Reflect }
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
        self.validate()?;
        let (frames, dims) = x.dim();
        if frames == 0 || dims == 0 {
            return Err(BandError::Empty { frames, dims });
        }
        if let Some(((frame, dim), _)) = x.indexed_iter().find(|(_, v)| !v.is_finite()) {
            return Err(BandError::NonFinite { frame, dim });
        }
        let taps: Vec<F> =
            self.filter.taps()?.into_iter().map(|t| F::from(t).unwrap_or_else(F::zero)).collect();
        let k = self.bands;
        let mut data = Array3::<F>::zeros((k, frames, dims));
        let x = x.as_standard_layout();
        let xs = x.as_slice().expect("standard layout");
        if k == 1 {
            data.index_axis_mut(Axis(0), 0).assign(&x);
            return Ok(Bands { data, spec: *self });
        }
        let band_len = frames * dims;
        let all = data.as_slice_mut().expect("fresh array is contiguous");
        // Step s (1..k-1): U_(s+1) = f * U_s goes to band k-s-1; band k-s becomes U_s - U_(s+1).
        for step in 1..k {
            let (lower, upper) = all.split_at_mut((k - step) * band_len);
            let next = &mut lower[(k - step - 1) * band_len..];
            let cur_band = &mut upper[..band_len];
            if step == 1 {
                smooth(&taps, self.boundary, xs, next, frames, dims);
                subtract_into(cur_band, xs, next);
            } else {
                smooth(&taps, self.boundary, cur_band, next, frames, dims);
                subtract_in_place(cur_band, next);
            }
        }
        Ok(Bands { data, spec: *self })
    }

    /// Decomposes the first `prefix` frames as a signal of their own: nothing after them is looked at, so the
    /// bands of an observed context do not depend on the future.
    pub fn decompose_prefix<F: NdFloat>(&self, x: ArrayView2<'_, F>, prefix: usize) -> Result<Bands<F>> {
        if prefix > x.nrows() {
            return Err(BandError::PrefixTooLong { prefix, frames: x.nrows() });
        }
        self.decompose(x.slice(s![..prefix, ..]))
    }

    /// Decomposes many signals (takes) in parallel; results in input order.
    pub fn decompose_batch<F: NdFloat>(&self, xs: &[ArrayView2<'_, F>]) -> Result<Vec<Bands<F>>> {
        xs.par_iter().map(|x| self.decompose(*x)).collect()
    }
}

const PAR_MIN: usize = 1 << 16;

/// `out = a - b`.
fn subtract_into<F: NdFloat>(out: &mut [F], a: &[F], b: &[F]) {
    if out.len() < PAR_MIN {
        for ((o, &x), &y) in out.iter_mut().zip(a).zip(b) {
            *o = x - y;
        }
    } else {
        out.par_chunks_mut(PAR_MIN).zip(a.par_chunks(PAR_MIN)).zip(b.par_chunks(PAR_MIN)).for_each(
            |((o, a), b)| {
                for ((o, &x), &y) in o.iter_mut().zip(a).zip(b) {
                    *o = x - y;
                }
            },
        );
    }
}

/// `a -= b`.
fn subtract_in_place<F: NdFloat>(a: &mut [F], b: &[F]) {
    if a.len() < PAR_MIN {
        for (x, &y) in a.iter_mut().zip(b) {
            *x -= y;
        }
    } else {
        a.par_chunks_mut(PAR_MIN).zip(b.par_chunks(PAR_MIN)).for_each(|(a, b)| {
            for (x, &y) in a.iter_mut().zip(b) {
                *x -= y;
            }
        });
    }
}
