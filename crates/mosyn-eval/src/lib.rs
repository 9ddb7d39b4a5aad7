//! `mosyn-eval`: the published CMU motion-prediction protocol, reproduced exactly.
//!
//! - [`RandomState`]: numpy's legacy generator (MT19937, `init_genrand` seeding) and its `randint`, so the
//!   protocol's window starts are the ones the published numbers used.
//! - [`protocol`]: the test actions, the window starts, the Euler-angle error at the published horizons.
//! - [`body`]: what a viewer sees of generated bodies: lean, feet through the floor or sliding, stillness.
//! - [`baseline`]: the zero-velocity baseline (repeat the last context frame).
//! - [`linear`]: the linear reference, a least-squares autoregression of each joint value on its own past.
//! - [`npss`]: the power-spectrum similarity of predictions (Gopalakrishnan et al.'s reference formula).
//! - [`mpjpe`]: mean per-joint position error of root-relative poses after forward kinematics.
//! - [`rate`]: running a model trained at a lower frame rate on the protocol's frames.
//! - [`stochastic`]: APD, ADE and FDE over sampled continuations.
//!
//! This crate knows motion rows and numbers; it knows nothing of tensors or models.
//!
//! The zero-velocity baseline on a window of the embedded CMU walking test take, scored with the protocol's window
//! and error (50 context and 25 predicted frames at 60 frames/s, the Euler-angle error over the dimensions that
//! move; the embedded files hold every second frame of the source already, as the protocol does). The
//! `zero_velocity` example scores every action's published windows.
//!
//! ```
//! use mosyn_eval::baseline::zero_velocity;
//! use mosyn_eval::protocol::{Protocol, euler_error};
//!
//! let Some(root) = mosyn_data::paths::embedded_cmu() else { return Ok(()) }; // no fixtures: nothing to score
//! let p = Protocol::default();
//! let take = mosyn_data::Take::read(&root.join("test/walking/walking_1.txt.gz"), None)?;
//! let window = take.values.slice(ndarray::s![..p.length(), ..]);
//! let prediction = zero_velocity(window.slice(ndarray::s![..p.context, ..]), p.horizon);
//! let errors = euler_error(prediction.view(), window, p.context)?; // one per predicted frame
//! assert_eq!(errors.len(), p.horizon);
//! assert!(errors[0] > 0.0 && errors[0] < errors[p.horizon - 1]); // a frozen pose falls behind
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod baseline;
pub mod body;
mod error;
pub mod linear;
pub mod mpjpe;
mod mt19937;
pub mod npss;
pub mod protocol;
pub mod rate;
pub mod stochastic;

pub use error::EvalError;
pub use mt19937::RandomState;
