//! `mosyn-elbo`: the contract every generative variant of mosyn implements.
//!
//! - [`BandBatch`]: banded windows `(B, K, T, D)` with the windows `(B, T, D)` and frame times.
//! - [`gaussian`]: diagonal log-density, closed-form KL, variance floor.
//! - [`ElboTerms`]: per-band reconstruction and KL, totals, nats per frame-dimension.
//! - [`BandElbo`]: build from a config and a `VarBuilder`; band ELBO, sequence ELBO under Eq. 4, importance
//!   weights, generation, prediction; [`iwae_bound`].
//! - [`ParamStore`]: parameters with seeded, order-independent initialisation; [`SeededRng`]: the run's stream.
//! - `conformance` (with the `testing` feature): the contract checks every model's tests run.
//!
//! The layers and kernels the models are built from are in `mosyn-nn`.
//!
//! Windows become a banded batch; its bands add back to the windows (the decomposition is exact):
//!
//! ```
//! use mosyn_bands::BandSpec;
//! use mosyn_elbo::BandBatch;
//! use mosyn_elbo::candle_core::{DType, Device};
//!
//! let w = |phase: f64| ndarray::Array2::from_shape_fn((20, 5), |(t, d)| (0.25 * t as f64 + phase * d as f64).sin());
//! let (a, b) = (w(0.5), w(1.5));
//! let batch = BandBatch::from_windows(&[a.view(), b.view()], &BandSpec::with_bands(3), 30.0, DType::F64, &Device::Cpu)?;
//! assert_eq!(batch.bands.dims(), &[2, 3, 20, 5]); // (windows, bands, frames, dims)
//! let gap = (batch.bands.sum(1)? - &batch.x)?.abs()?.max_all()?.to_scalar::<f64>()?;
//! assert!(gap < 1e-12);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! This crate knows tensors and the ELBO; it knows no concrete model, trainer or file.
//!
//! It re-exports the candle it is built on ([`candle_core`], [`candle_nn`]): a crate that builds tensors or
//! `VarBuilder`s for these traits uses `mosyn_elbo::candle_core` and need not match candle's version by hand.

mod batch;
#[cfg(feature = "testing")]
pub mod conformance;
mod error;
pub mod gaussian;
mod model;
mod params;
mod rng;
mod terms;

pub use batch::{BandBatch, BandedWindows};
pub use error::{ElboError, carry_in_candle, find_in_candle};
pub use model::{
    BandElbo, BandGaussians, ElboCtx, FIT_AFTER_WINDOWS, FIT_WINDOWS, ModelConfig, active_units,
    check_config, check_non_negative, iwae_bound,
};
pub use params::{ModelSize, ParamStore};
pub use rng::SeededRng;
pub use terms::{ElboTerms, ElboValues};
pub use {candle_core, candle_nn};
