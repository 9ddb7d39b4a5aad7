//! `mosyn-elbo`: the contract every generative variant of mosyn implements.
//!
//! - [`BandBatch`]: banded windows `(B, K, T, D)` with the windows `(B, T, D)` and frame times.
//! - [`gaussian`]: diagonal log-density, closed-form KL, variance floor.
//! - [`ElboTerms`]: per-band reconstruction and KL, totals, nats per frame-dimension.
//! - [`BandElbo`]: build from a config and a `VarBuilder`; band ELBO, sequence ELBO under Eq. 4, importance
//!   weights, generation, prediction; [`iwae_bound`].
//! - [`ParamStore`]: parameters with seeded, order-independent initialisation; [`SeededRng`]: the run's stream.
//! - [`layers`]: fast GRU cell, whole-sequence GRU, linear maps, MLPs (plain and per band), the band prior.
//! - [`conformance`]: the contract checks every model's tests run.
//! - [`recurrent`]: band-major layouts, Gaussian heads and ELBO terms of the recurrent models.
//!
//! This crate knows tensors and the ELBO; it knows no concrete model, trainer or file.
//!
//! It re-exports the candle it is built on ([`candle_core`], [`candle_nn`]): a crate that builds tensors or
//! `VarBuilder`s for these traits uses `mosyn_elbo::candle_core` and need not match candle's version by hand.

mod batch;
pub mod conformance;
pub mod gaussian;
pub mod layers;
mod model;
mod params;
pub mod recurrent;
mod rng;
mod terms;

pub use batch::{BandBatch, BandedWindows};
pub use model::{
    BandElbo, BandGaussians, ElboCtx, ModelConfig, active_units, check_config, check_non_negative, iwae_bound,
};
pub use params::{ModelSize, ParamStore};
pub use rng::SeededRng;
pub use terms::{ElboTerms, ElboValues};
pub use {candle_core, candle_nn};
