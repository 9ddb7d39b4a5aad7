//! Learning-rate schedules and the KL warm-up.

/// How the learning rate changes.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum LrSchedule {
    /// The base rate throughout.
    #[default]
    Constant,
    /// Multiply by `gamma` every `every_epochs` epochs (the paper's: 0.5 every 50).
    Step {
        /// Epochs between decays.
        every_epochs: usize,
        /// The factor.
        gamma: f64,
    },
    /// Cosine from the base rate to `min_factor` times it over `steps` steps (then flat), after `warmup` linear steps.
    Cosine {
        /// Length of the decay in steps.
        steps: usize,
        /// Final rate as a fraction of the base.
        min_factor: f64,
        /// Linear warm-up steps.
        warmup: usize,
    },
}

impl LrSchedule {
    /// The paper's: x0.5 every 50 epochs.
    pub fn paper() -> Self {
        LrSchedule::Step { every_epochs: 50, gamma: 0.5 }
    }

    /// The rate at global step `step` (0-based) in epoch `epoch` (0-based), for base rate `lr`.
    pub fn rate(&self, lr: f64, step: usize, epoch: usize) -> f64 {
        match *self {
            LrSchedule::Constant => lr,
            LrSchedule::Step { every_epochs, gamma } => {
                let k = i32::try_from(epoch / every_epochs.max(1)).unwrap_or(i32::MAX);
                lr * gamma.powi(k)
            }
            LrSchedule::Cosine { steps, min_factor, warmup } => {
                if step < warmup {
                    return lr * (step + 1) as f64 / warmup as f64;
                }
                let p = ((step - warmup) as f64 / steps.max(1) as f64).min(1.0);
                lr * (min_factor + (1.0 - min_factor) * 0.5 * (1.0 + (std::f64::consts::PI * p).cos()))
            }
        }
    }

    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), String> {
        match *self {
            LrSchedule::Step { every_epochs: 0, .. } => {
                Err("schedule: every_epochs must be at least 1".into())
            }
            LrSchedule::Step { gamma, .. } if !(gamma > 0.0 && gamma <= 1.0) => {
                Err(format!("schedule: gamma {gamma} not in (0, 1]"))
            }
            LrSchedule::Cosine { min_factor, .. } if !(0.0..=1.0).contains(&min_factor) => {
                Err(format!("schedule: min_factor {min_factor} not in [0, 1]"))
            }
            _ => Ok(()),
        }
    }
}

/// The KL weight at `step`: linear from `start` to 1 over `warmup` steps (1 throughout when `warmup` is 0).
pub fn kl_weight(step: usize, warmup: usize, start: f64) -> f64 {
    if warmup == 0 || step >= warmup { 1.0 } else { start + (1.0 - start) * step as f64 / warmup as f64 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedules() {
        assert_eq!(LrSchedule::paper().rate(0.01, 0, 49), 0.01);
        assert_eq!(LrSchedule::paper().rate(0.01, 0, 100), 0.0025);
        let c = LrSchedule::Cosine { steps: 100, min_factor: 0.1, warmup: 10 };
        assert!((c.rate(1.0, 0, 0) - 0.1).abs() < 1e-12);
        assert!((c.rate(1.0, 10, 0) - 1.0).abs() < 1e-12);
        assert!((c.rate(1.0, 110, 0) - 0.1).abs() < 1e-12);
        assert_eq!(kl_weight(0, 100, 0.0), 0.0);
        assert_eq!(kl_weight(50, 100, 0.0), 0.5);
        assert_eq!(kl_weight(500, 100, 0.0), 1.0);
    }
}
