//! `mosyn-latent-ode`: the latent ODE with motion decomposition (Shah & Jain, Sec. 4.2), as a
//! [`mosyn_elbo::BandElbo`].
//!
//! Band ELBO (Sec. 4.2, step 4), per band `j`: `sum_t E_q log p(x_t^j | z_t^j) - KL(q(z0^j | x^j) || N(0, I))` —
//! the KL of the initial latent counted once per window (the paper's formula writes it inside the sum over
//! frames, which would weigh it by the window length).
//!
//! The latent ODE with 3 bands on two windows: its band ELBO, and two motions generated from the prior's initial
//! latents by solving the learned ODE.
//!
//! ```
//! use mosyn_bands::BandSpec;
//! use mosyn_elbo::candle_core::{DType, Device};
//! use mosyn_elbo::{BandBatch, BandElbo, ElboCtx, ParamStore};
//! use mosyn_latent_ode::{LatentOde, LatentOdeConfig};
//!
//! let spec = BandSpec::with_bands(3);
//! let w = |phase: f64| ndarray::Array2::from_shape_fn((16, 4), |(t, d)| (0.2 * t as f64 + phase + d as f64).sin());
//! let (a, b) = (w(0.0), w(1.0));
//! let batch = BandBatch::from_windows(&[a.view(), b.view()], &spec, 30.0, DType::F32, &Device::Cpu)?;
//! let cfg = LatentOdeConfig { latent: 8, encoder_hidden: 16, ode_hidden: 16, decoder_hidden: 16, ..LatentOdeConfig::default() };
//! let store = ParamStore::new(7);
//! let model = LatentOde::new(&cfg, &spec, 4, store.var_builder(DType::F32, &Device::Cpu))?;
//! let terms = model.elbo(&batch, &mut ElboCtx::eval(0))?.values()?;
//! assert_eq!(terms.kl.len(), 3); // one KL of the initial latent per band
//! assert!(model.last_nfe() > 0); // the solver's field evaluations
//! let (mean, _var) = model.generate(2, 40, 30.0, &mut ElboCtx::eval(1))?.combined()?;
//! assert_eq!(mean.dims(), &[2, 40, 4]);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod config;
mod hamiltonian;
mod model;
mod oscillators;

pub use config::{LatentOdeConfig, OdeMethod};
pub use hamiltonian::Hamiltonian;
pub use model::{Dynamics, LatentOde};
pub use oscillators::Oscillators;
