//! `mosyn-latent-ode`: the latent ODE with motion decomposition (Shah & Jain, Sec. 4.2), as a
//! [`mosyn_elbo::BandElbo`].
//!
//! Band ELBO (Sec. 4.2, step 4), per band `j`: `sum_t E_q log p(x_t^j | z_t^j) - KL(q(z0^j | x^j) || N(0, I))` —
//! the KL of the initial latent counted once per window (the paper's formula writes it inside the sum over
//! frames, which would weigh it by the window length).

mod config;
mod hamiltonian;
mod model;

pub use config::{LatentOdeConfig, OdeMethod};
pub use hamiltonian::Hamiltonian;
pub use model::{Dynamics, LatentOde};
