//! The training progress bar (epoch, step, loss, KL, steps/s, ETA); hidden when stderr is not a terminal, where
//! one line per epoch is printed instead.

use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressStyle};
use mosyn_train::{EpochRecord, Observer, StepRecord};

/// Draws training progress.
pub struct Progress {
    bar: ProgressBar,
    terminal: bool,
}

impl Progress {
    /// A bar on stderr.
    pub fn new() -> Self {
        let bar = ProgressBar::new(0);
        bar.set_style(
            ProgressStyle::with_template(
                "{elapsed_precise} [{bar:28.cyan/blue}] {pos}/{len} steps {per_sec} ETA {eta}  {msg}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        Progress { bar, terminal: std::io::stderr().is_terminal() }
    }

    /// Removes the bar.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }

    fn line(&self, text: &str) {
        if self.terminal { self.bar.println(text) } else { eprintln!("{text}") }
    }
}

impl Observer for Progress {
    fn on_start(&mut self, step: usize, total: usize) {
        self.bar.set_length(total as u64);
        self.bar.set_position(step as u64);
        self.bar.reset_eta();
    }

    fn on_step(&mut self, r: &StepRecord) {
        self.bar.set_position(r.step as u64);
        let kl: f64 = r.kl.iter().sum();
        self.bar.set_message(format!(
            "epoch {} loss {:.3} kl {:.1} (w {:.2}) nfe {}",
            r.epoch, r.loss, kl, r.kl_weight, r.nfe
        ));
        if r.skipped {
            self.line(&format!(
                "step {}: non-finite loss or gradient, step skipped, learning rate now {:.2e}",
                r.step,
                r.lr * 0.5
            ));
        }
    }

    fn on_epoch(&mut self, r: &EpochRecord) {
        let valid = r.valid.as_ref().map_or(String::new(), |v| {
            format!(
                "  valid band ELBO {:.4}  sequence ELBO {:.4} nats/frame-dim{}",
                v.band_elbo,
                v.sequence_elbo,
                if r.best { " (best)" } else { "" }
            )
        });
        self.line(&format!(
            "epoch {:>3}  step {:>6}  train loss {:.4}{valid}",
            r.epoch, r.step, r.train_loss
        ));
    }
}
