//! `Bands`: the k bands of one signal, `(K, T, D)`, base first, then textures coarse to fine.

use ndarray::{Array2, Array3, ArrayView2, Axis, NdFloat};

use crate::spec::BandSpec;

/// The decomposition of a `T x D` signal: band 0 is the base `X^s = U_k`, band `i` (1..k-1) the texture
/// `X^i = U_(k-i) - U_(k-i+1)`; the bands sum to the signal.
#[derive(Debug, Clone, PartialEq)]
pub struct Bands<F> {
    pub(crate) data: Array3<F>,
    pub(crate) spec: BandSpec,
}

impl<F: NdFloat> Bands<F> {
    /// The spec that made these bands.
    pub fn spec(&self) -> &BandSpec {
        &self.spec
    }

    /// Number of bands `K`.
    pub fn bands(&self) -> usize {
        self.data.dim().0
    }

    /// Number of frames `T`.
    pub fn frames(&self) -> usize {
        self.data.dim().1
    }

    /// Number of dimensions `D`.
    pub fn dims(&self) -> usize {
        self.data.dim().2
    }

    /// Band `i` as `T x D` (0 = base).
    pub fn band(&self, i: usize) -> ArrayView2<'_, F> {
        self.data.index_axis(Axis(0), i)
    }

    /// All bands, `(K, T, D)`.
    pub fn as_array(&self) -> &Array3<F> {
        &self.data
    }

    /// All bands, `(K, T, D)`, by value.
    pub fn into_array(self) -> Array3<F> {
        self.data
    }

    /// The signal again: the sum over bands, `T x D`.
    pub fn reconstruct(&self) -> Array2<F> {
        // Sum fine to coarse: the textures are small, the base large, so adding the base last loses least.
        let mut out = Array2::zeros((self.frames(), self.dims()));
        for i in (0..self.bands()).rev() {
            out += &self.band(i);
        }
        out
    }

    /// Energy of each band: the mean of its squared values over frames and dimensions (`K` values).
    pub fn energy(&self) -> Vec<F> {
        let n = F::from(self.frames() * self.dims()).unwrap_or_else(F::one);
        (0..self.bands()).map(|i| self.band(i).iter().fold(F::zero(), |a, &v| a + v * v) / n).collect()
    }

    /// Energy of each band per dimension, `K x D` (mean square over frames).
    pub fn energy_per_dim(&self) -> Array2<F> {
        let n = F::from(self.frames()).unwrap_or_else(F::one);
        let mut out = Array2::zeros((self.bands(), self.dims()));
        for i in 0..self.bands() {
            for row in self.band(i).rows() {
                for (d, &v) in row.iter().enumerate() {
                    out[[i, d]] += v * v;
                }
            }
        }
        out.mapv_inplace(|v| v / n);
        out
    }
}
