//! Shared layers (one file each): fast activations, linear and per-band linear maps, MLPs, a fused GRU cell.

mod activation;
mod gru;
mod linear;
mod mlp;

pub use activation::{Activation, fast_tanh};
pub use gru::{BandGruCell, GruCell};
pub use linear::{BandLinear, Linear};
pub use mlp::{BandMlp, Mlp};
