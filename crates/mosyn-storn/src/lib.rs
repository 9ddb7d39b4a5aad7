//! `mosyn-storn`: the banded STORN of Sec. 5.2, one stochastic recurrent network (Bayer & Osendorfer 2014) per
//! band with a fixed N(0, I) prior at every frame, trained on the sum of the bands' ELBOs.
//!
//! - [`StornConfig`]: sizes, with presets `small`, `dvae` and `large`.
//! - [`Storn`]: the model, a [`mosyn_elbo::BandElbo`].

mod config;
mod fused_elbo;
mod model;

pub use config::StornConfig;
pub use model::Storn;
