//! `mosyn-nn`: the layers, fused operations and CPU kernels the mosyn models are built from, one file each.
//!
//! - Layers: fast activations ([`Activation`]), linear and per-band linear maps ([`Linear`], [`BandLinear`]),
//!   MLPs ([`Mlp`], [`BandMlp`], and [`FusedBandMlp`], a band MLP as one op), a per-band Gaussian prior
//!   ([`BandPrior`]), a fused GRU cell ([`GruCell`], [`BandGruCell`]) and a whole-sequence band GRU with a
//!   hand-written backward ([`band_gru_scan`]).
//! - Fused Gaussian heads: the log-density of a decoder's output ([`gaussian_head_log_density`]) and its
//!   residual form with a learned carry ([`gaussian_head_log_density_carry`]).
//! - [`kernels`]: the pieces of the fused CPU kernels, for model crates that write their own.
//! - [`recurrent`]: what the recurrent models (VRNN, STORN) share: band-major layouts, the carry, Gaussian
//!   heads and ELBO terms.
//!
//! Three bands' MLPs evaluated together, as the graph of candle ops and as one fused op with a hand-written
//! backward; the two agree:
//!
//! ```
//! use mosyn_elbo::ParamStore;
//! use mosyn_elbo::candle_core::{DType, Device, Tensor};
//! use mosyn_nn::{Activation, BandMlp};
//!
//! let store = ParamStore::new(7); // weights drawn from (seed, parameter name)
//! let mlp = BandMlp::new(3, &[4, 16, 2], Activation::Tanh, store.var_builder(DType::F64, &Device::Cpu))?;
//! let x = Tensor::randn(0.0, 1.0, (3, 10, 4), &Device::Cpu)?; // (bands, rows, in)
//! let (graph, fused) = (mlp.forward(&x)?, mlp.forward_fused(&x)?);
//! assert_eq!(fused.dims(), &[3, 10, 2]);
//! let gap = (graph - fused)?.abs()?.max_all()?.to_scalar::<f64>()?;
//! assert!(gap < 1e-12, "{gap}");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! It builds on the contract in `mosyn-elbo` (its error, Gaussian terms, parameters and batches) and knows no
//! concrete model.

mod activation;
mod aggregate;
mod autoregression;
mod band_elbo_op;
mod correlation;
mod error;
mod fast_math;
mod fused_mlp;
mod gaussian_carry;
mod gaussian_nll;
mod gemm;
mod gru;
mod gru_row;
mod gru_scan;
mod linear;
mod mlp;
mod mlp_kernel;
mod per_band;
mod prior;
mod real;
pub mod recurrent;
mod storage;

pub use activation::{Activation, fast_tanh};
pub use aggregate::AggregateGaussian;
pub use autoregression::Autoregression;
pub use correlation::NoiseCorrelation;
pub use error::NnError;
pub use fused_mlp::FusedBandMlp;
pub use gaussian_carry::gaussian_head_log_density_carry;
pub use gaussian_nll::gaussian_head_log_density;
pub use gru::{BandGruCell, GruCell, gru_update};
pub use gru_scan::{band_gru_scan, band_gru_scan_gates};
pub use linear::{BandLinear, Linear, dense_broadcast};
pub use mlp::{BandMlp, Mlp};
pub use prior::BandPrior;

/// The pieces of the fused CPU kernels, for model crates that write their own (the VRNN's fused cell): the float
/// types, views of storage, the product, one band's MLP and the Gaussian head's log-density.
pub mod kernels {
    pub use crate::band_elbo_op::{BandElboKernel, band_elbo_op, split_fed};
    pub use crate::fast_math::{softplus, softplus_sigmoid};
    pub use crate::gaussian_nll::{Carried, Head};
    pub use crate::gemm::gemm;
    pub use crate::gru_row::gru_row;
    pub use crate::gru_scan::{GruScan, ScanCache};
    pub use crate::mlp_kernel::{LayerGrads, LayerParams, MlpKernel, affine, affine_new};
    pub use crate::per_band::per_band;
    pub use crate::real::Real;
    pub use crate::storage::{storage_slice, transposed, values, view};
}
