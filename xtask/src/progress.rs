//! The experiment's progress: which runs are done and which are running, and the time left, as an indicatif bar
//! where stderr is a terminal and as one line per finished run otherwise (CI logs).

use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

/// Seconds as `12s` or `3m05s`.
pub fn fmt_secs(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    if s >= 60 { format!("{}m{:02}s", s / 60, s % 60) } else { format!("{s}s") }
}

struct State {
    running: Vec<String>,
    done: usize,
    failed: usize,
    /// The cost of the finished runs (the estimate's unit).
    weight_done: f64,
}

/// Progress over `total` runs whose costs add up to `total_weight`; the time left is the elapsed time per unit
/// of finished cost times the cost still to run.
pub struct Progress {
    bar: Option<ProgressBar>,
    state: Mutex<State>,
    total: usize,
    total_weight: f64,
    start: Instant,
}

impl Progress {
    /// A bar on a terminal, plain lines elsewhere.
    pub fn new(total: usize, total_weight: f64) -> Progress {
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = ProgressBar::new(total as u64);
            let style = ProgressStyle::with_template("  [{bar:30}] {pos}/{len} runs, {elapsed} {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> ");
            b.set_style(style);
            b.enable_steady_tick(Duration::from_secs(1));
            b
        });
        Progress {
            bar,
            state: Mutex::new(State { running: Vec::new(), done: 0, failed: 0, weight_done: 0.0 }),
            total,
            total_weight,
            start: Instant::now(),
        }
    }

    fn eta(&self, s: &State) -> String {
        if s.weight_done <= 0.0 {
            return "estimating".into();
        }
        let el = self.start.elapsed().as_secs_f64();
        fmt_secs(el / s.weight_done * (self.total_weight - s.weight_done).max(0.0))
    }

    fn refresh(&self, s: &State) {
        if let Some(b) = &self.bar {
            b.set_position(s.done as u64);
            let failed = if s.failed > 0 { format!(", {} failed", s.failed) } else { String::new() };
            b.set_message(format!("ETA {}{failed}; running: {}", self.eta(s), s.running.join(", ")));
        }
    }

    /// A run has started.
    pub fn started(&self, id: &str) {
        if let Ok(mut s) = self.state.lock() {
            s.running.push(id.to_string());
            self.refresh(&s);
        }
    }

    /// A line above the bar (or on its own): a failure as it happens.
    pub fn line(&self, text: &str) {
        match &self.bar {
            Some(b) => b.println(text),
            None => eprintln!("{text}"),
        }
    }

    /// A run has finished, `ok` or not, with its cost.
    pub fn finished(&self, id: &str, ok: bool, weight: f64) {
        let Ok(mut s) = self.state.lock() else { return };
        s.running.retain(|r| r != id);
        s.done += 1;
        s.failed += usize::from(!ok);
        s.weight_done += weight;
        if self.bar.is_some() {
            self.refresh(&s);
        } else {
            eprintln!(
                "  [{}/{}] {id} {} after {}; ETA {}",
                s.done,
                self.total,
                if ok { "done" } else { "failed" },
                fmt_secs(self.start.elapsed().as_secs_f64()),
                self.eta(&s)
            );
        }
    }

    /// Removes the bar (the summary line follows it).
    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}
