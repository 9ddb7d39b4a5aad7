//! `mosyn-eval`: the published CMU motion-prediction protocol, reproduced exactly.
//!
//! - [`RandomState`]: numpy's legacy generator (MT19937, `init_genrand` seeding) and its `randint`, so the
//!   protocol's window starts are the ones the published numbers used.
//! - [`protocol`]: the test actions, the window starts, the Euler-angle error at the published horizons.
//! - [`body`]: what a viewer sees of generated bodies: lean, feet through the floor or sliding, stillness.
//! - [`baseline`]: the zero-velocity baseline (repeat the last context frame).
//! - [`npss`]: the power-spectrum similarity of predictions (Gopalakrishnan et al.'s reference formula).
//! - [`mpjpe`]: mean per-joint position error of root-relative poses after forward kinematics.
//! - [`rate`]: running a model trained at a lower frame rate on the protocol's frames.
//! - [`stochastic`]: APD, ADE and FDE over sampled continuations.
//!
//! This crate knows motion rows and numbers; it knows nothing of tensors or models.

pub mod baseline;
pub mod body;
mod error;
pub mod mpjpe;
mod mt19937;
pub mod npss;
pub mod protocol;
pub mod rate;
pub mod stochastic;

pub use error::EvalError;
pub use mt19937::RandomState;
