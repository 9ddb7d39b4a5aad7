//! `mosyn-bands`: the motion decomposition of Shah & Jain, Sec. 3.1, exactly.
//!
//! A signal `X` (`T` frames x `D` dimensions) is smoothed `k - 1` times along time, `U_1 = X`,
//! `U_i = f * U_(i-1)` (Eq. 1), and split into `k` bands (Eq. 2): the base `X^s = U_k` and the textures
//! `X^i = U_(k-i) - U_(k-i+1)`, `1 <= i <= k-1`. The bands sum to `X`.
//!
//! Band order everywhere: index 0 is the base, then textures from coarse to fine. `bands = k` means `k - 1`
//! smoothings (the seed code's three smoothings are `bands = 4`).
//!
//! ```
//! use mosyn_bands::{BandSpec, Boundary, Filter};
//! use ndarray::Array2;
//!
//! let x = Array2::from_shape_fn((100, 3), |(t, d)| ((t * (d + 1)) as f64 * 0.1).sin());
//! let spec = BandSpec { bands: 4, filter: Filter::Box(3), boundary: Boundary::Reflect };
//! let bands = spec.decompose(x.view()).unwrap();
//! assert_eq!(bands.as_array().dim(), (4, 100, 3));
//! assert!((&bands.reconstruct() - &x).iter().all(|e| e.abs() < 1e-12));
//! ```
//!
//! This crate knows arrays (ndarray) and threads (rayon); it knows nothing of tensors, models or files.

mod bands;
mod boundary;
mod error;
mod filter;
mod smooth;
mod spec;

pub use bands::Bands;
pub use boundary::{Boundary, Source};
pub use error::{BandError, Result};
pub use filter::Filter;
pub use spec::{BandSpec, MAX_BANDS};
