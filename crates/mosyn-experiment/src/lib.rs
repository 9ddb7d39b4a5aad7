//! What the `mosyn` command line and `cargo xtask experiment` share: the names of the models
//! ([`ModelKind`]) and the record an experiment folder opens with ([`ExperimentRecord`], `experiment.json`),
//! written by the runner and read back by `mosyn report`.
//!
//! ```
//! use mosyn_experiment::ModelKind;
//!
//! let kinds: Vec<&str> = ModelKind::ALL.iter().map(|m| m.name()).collect();
//! assert_eq!(kinds, ["latent-ode", "vrnn", "storn"]);
//! assert_eq!("vrnn".parse::<ModelKind>(), Ok(ModelKind::Vrnn));
//! ```

mod model_kind;
mod record;

pub use model_kind::ModelKind;
pub use record::{CommandRecord, ExperimentRecord, RunEntry, Settings, SlurmRecord, SlurmTask};
