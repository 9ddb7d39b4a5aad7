//! The experiment's progress: which runs are done and which are running, and the time left, as an indicatif bar
//! where stderr is a terminal and as one line per finished run otherwise (CI logs).

use std::io::IsTerminal;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

/// Seconds as `12s` or `3m05s`.
pub fn fmt_secs(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    if s >= 60 { format!("{}m{:02}s", s / 60, s % 60) } else { format!("{s}s") }
}

#[derive(Default)]
struct State {
    running: Vec<String>,
    done: usize,
    failed: usize,
    /// The cost of the finished runs (the estimate's unit).
    weight_done: f64,
    /// Seconds from the start to the last finished run.
    finished_at: Option<f64>,
}

/// The time left: the elapsed time per unit of finished cost times the cost still to run, less the time since
/// the last run finished.
fn eta(s: &State, start: Instant, total_weight: f64) -> String {
    if s.weight_done <= 0.0 {
        return "estimating".into();
    }
    let at = s.finished_at.unwrap_or(0.0);
    let left = at / s.weight_done * (total_weight - s.weight_done).max(0.0);
    fmt_secs(left - (start.elapsed().as_secs_f64() - at))
}

/// Progress over `total` runs whose costs add up to `total_weight`; the time left is the elapsed time per unit
/// of finished cost times the cost still to run.
pub struct Progress {
    bar: Option<ProgressBar>,
    state: Arc<Mutex<State>>,
    total: usize,
    total_weight: f64,
    start: Instant,
}

impl Progress {
    /// A bar on a terminal, plain lines elsewhere.
    pub fn new(total: usize, total_weight: f64) -> Progress {
        let state = Arc::new(Mutex::new(State::default()));
        let start = Instant::now();
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = ProgressBar::new(total as u64);
            // The time left, counted down between finished runs (the bar redraws every second).
            let shared = Arc::clone(&state);
            let left = move |_: &indicatif::ProgressState, w: &mut dyn std::fmt::Write| {
                let text = shared.lock().map_or_else(|_| "?".into(), |s| eta(&s, start, total_weight));
                let _ = w.write_str(&text);
            };
            let style = ProgressStyle::with_template(
                "  [{bar:30}] {pos}/{len} runs, {elapsed_precise}, ETA {left} {msg}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .with_key("left", left)
            .progress_chars("=> ");
            b.set_style(style);
            b.enable_steady_tick(Duration::from_secs(1));
            b
        });
        Progress { bar, state, total, total_weight, start }
    }

    fn eta(&self, s: &State) -> String {
        eta(s, self.start, self.total_weight)
    }

    /// Shows `s` on the bar. Called without the state's lock held: drawing the bar reads it (the time left).
    fn refresh(&self, (done, message): (usize, String)) {
        if let Some(b) = &self.bar {
            b.set_position(done as u64);
            b.set_message(message);
        }
    }

    /// What the bar shows of `s`.
    fn view(s: &State) -> (usize, String) {
        let failed = if s.failed > 0 { format!("{} failed; ", s.failed) } else { String::new() };
        (s.done, format!("{failed}running: {}", s.running.join(", ")))
    }

    /// A run has started.
    pub fn started(&self, id: &str) {
        let view = match self.state.lock() {
            Ok(mut s) => {
                s.running.push(id.to_string());
                Self::view(&s)
            }
            Err(_) => return,
        };
        self.refresh(view);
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
        s.finished_at = Some(self.start.elapsed().as_secs_f64());
        if self.bar.is_some() {
            let view = Self::view(&s);
            drop(s);
            self.refresh(view);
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
