//! `mosyn-vrnn`: the banded VRNN of Sec. 5.1, one variational RNN (Chung et al. 2015) per band, trained on the
//! sum of the bands' ELBOs.
//!
//! - [`VrnnConfig`]: sizes, with presets `small`, `dvae` and `large`.
//! - [`Vrnn`]: the model, a [`mosyn_elbo::BandElbo`].
//!
//! A VRNN with 3 bands on two windows: its band ELBO in nats per frame-dimension, and two sampled motions.
//!
//! ```
//! use mosyn_vrnn::{Vrnn, VrnnConfig};
//! use mosyn_bands::BandSpec;
//! use mosyn_elbo::candle_core::{DType, Device};
//! use mosyn_elbo::{BandBatch, BandElbo, ElboCtx, ParamStore};
//!
//! let spec = BandSpec::with_bands(3);
//! let w = |phase: f64| ndarray::Array2::from_shape_fn((16, 4), |(t, d)| (0.2 * t as f64 + phase + d as f64).sin());
//! let (a, b) = (w(0.0), w(1.0));
//! let batch = BandBatch::from_windows(&[a.view(), b.view()], &spec, 30.0, DType::F32, &Device::Cpu)?;
//! let store = ParamStore::new(7);
//! let model = Vrnn::new(&VrnnConfig::default(), &spec, 4, store.var_builder(DType::F32, &Device::Cpu))?;
//! let terms = model.elbo(&batch, &mut ElboCtx::eval(0))?.values()?;
//! assert_eq!(terms.recon.len(), 3); // one reconstruction term per band
//! assert!(terms.elbo_per_frame_dim.is_finite());
//! let motion = model.generate(2, 40, 30.0, &mut ElboCtx::eval(1))?; // 2 motions of 40 frames
//! let (mean, _var) = motion.combined()?; // the bands' Gaussians added (Eq. 4)
//! assert_eq!(mean.dims(), &[2, 40, 4]);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod config;
mod fused;
mod fused_elbo;
mod model;

pub use config::VrnnConfig;
pub use model::Vrnn;
