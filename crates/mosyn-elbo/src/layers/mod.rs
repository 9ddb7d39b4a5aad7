//! Shared layers (one file each): fast activations, linear and per-band linear maps, MLPs, a fused GRU cell, and a whole-sequence band GRU with a hand-written backward.

mod activation;
mod fused_mlp;
mod gru;
mod gru_scan;
mod linear;
mod mlp;
mod real;

pub use activation::{Activation, fast_tanh};
pub use fused_mlp::FusedBandMlp;
pub use gru::{BandGruCell, GruCell};
pub use gru_scan::band_gru_scan;
pub use linear::{BandLinear, Linear};
pub use mlp::{BandMlp, Mlp};
