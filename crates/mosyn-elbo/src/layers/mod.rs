//! Shared layers (one file each): fast activations, linear and per-band linear maps, MLPs, a per-band Gaussian prior, a fused Gaussian-head log-density (and its residual form with a carry), a fused GRU cell, and a whole-sequence band GRU with a hand-written backward.

mod activation;
mod band_elbo_op;
mod fused_mlp;
mod gaussian_carry;
mod gaussian_nll;
mod gemm;
mod gru;
mod gru_scan;
mod linear;
mod mlp;
mod mlp_kernel;
mod per_band;
mod prior;
mod real;

pub use activation::{Activation, fast_tanh};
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
    pub use super::band_elbo_op::{BandElboKernel, band_elbo_op, split_fed};
    pub use super::gaussian_nll::{Carried, Head};
    pub use super::gemm::gemm;
    pub use super::gru_scan::{GruScan, ScanCache};
    pub use super::mlp_kernel::{LayerGrads, LayerParams, MlpKernel, affine, affine_new};
    pub use super::per_band::per_band;
    pub use super::real::{
        Real, gru_row, softplus, softplus_sigmoid, storage_slice, transposed, values, view,
    };
}
