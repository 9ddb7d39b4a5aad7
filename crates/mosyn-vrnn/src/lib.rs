//! `mosyn-vrnn`: the banded VRNN of Sec. 5.1, one variational RNN (Chung et al. 2015) per band, trained on the
//! sum of the bands' ELBOs.
//!
//! - [`VrnnConfig`]: sizes, with presets `small`, `dvae` and `large`.
//! - [`Vrnn`]: the model, a [`mosyn_elbo::BandElbo`].

mod config;
mod fused;
mod fused_elbo;
mod model;

pub use config::VrnnConfig;
pub use model::Vrnn;
