//! The CMU motion-prediction protocol of Li et al. (2018), after Martinez et al. (2017), as the published code
//! runs it: per test action (the file `test/<action>/<action>_1`), frames downsampled by 2, a fresh
//! `RandomState(1234567890)` draws 8 window starts `randint(0, n - 75)`; 50 context frames, 25 predicted; the
//! error of a predicted frame is the Euclidean distance between predicted and true Euler angles (expmap ->
//! rotation matrix -> Euler by the benchmark's own formulas, the first 6 values zeroed), over the dimensions
//! whose true values vary (std > 1e-4 over the 75-frame window); errors are averaged over the windows and
//! reported at predicted frames 1, 3, 7, 9, 13, 24 (80 ... 1000 ms at 25 frames/s).

use std::path::{Path, PathBuf};

use mosyn_data::read_expmap_text;
use mosyn_data::rotation::benchmark_expmap_to_euler;
use ndarray::{Array2, ArrayView2, Axis, s};

use crate::{EvalError, RandomState};

/// The published test actions, in the published order.
pub const ACTIONS: [&str; 8] = [
    "basketball",
    "basketball_signal",
    "directing_traffic",
    "jumping",
    "running",
    "soccer",
    "walking",
    "washwindow",
];

/// Predicted frames (0-based) the published tables report.
pub const REPORTED_FRAMES: [usize; 6] = [1, 3, 7, 9, 13, 24];

/// Their labels in milliseconds.
pub const REPORTED_MS: [u32; 6] = [80, 160, 320, 400, 560, 1000];

/// The protocol's settings; the default is the published one.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Protocol {
    /// Seed of the fresh `RandomState` for each action.
    pub seed: u32,
    /// Windows per action (8 published; more gives steadier numbers).
    pub windows: usize,
    /// Context frames.
    pub context: usize,
    /// Predicted frames.
    pub horizon: usize,
    /// Keep every n-th frame of the files (2 for the source files; 1 for files already downsampled).
    pub downsample: usize,
}

impl Default for Protocol {
    fn default() -> Self {
        Protocol { seed: 1_234_567_890, windows: 8, context: 50, horizon: 25, downsample: 2 }
    }
}

/// One action's test windows.
#[derive(Debug, Clone)]
pub struct ActionWindows {
    /// The action.
    pub action: String,
    /// Its test file.
    pub path: PathBuf,
    /// Frames of the file after downsampling.
    pub frames: usize,
    /// Window starts, in draw order.
    pub starts: Vec<usize>,
    /// The windows, `(context + horizon) x 117` expmap rows each.
    pub windows: Vec<Array2<f64>>,
}

/// The test set under the protocol: every action with a test file, and the actions without one.
#[derive(Debug, Clone)]
pub struct TestSet {
    /// Actions with windows, in [`ACTIONS`] order.
    pub actions: Vec<ActionWindows>,
    /// Actions without a test file (reported as absent, not dropped).
    pub absent: Vec<String>,
}

impl Protocol {
    /// Window length.
    pub fn length(&self) -> usize {
        self.context + self.horizon
    }

    /// The window starts for a file of `frames` frames: `windows` draws of `randint(0, frames - length)` from a
    /// fresh `RandomState(seed)`; `None` when the file is not longer than one window.
    pub fn starts(&self, frames: usize) -> Option<Vec<usize>> {
        let high = frames.checked_sub(self.length()).filter(|h| *h > 0)?;
        let mut rng = RandomState::new(self.seed);
        (0..self.windows).map(|_| rng.randint(0, high as i64).ok().map(|v| v as usize)).collect()
    }

    /// Reads the test files of the CMU layout under `root` (`test/<action>/<action>_1.txt[.gz]`).
    pub fn test_set(&self, root: &Path) -> Result<TestSet, EvalError> {
        let (mut actions, mut absent) = (Vec::new(), Vec::new());
        for action in ACTIONS {
            let dir = root.join("test").join(action);
            let path =
                ["txt", "txt.gz"].iter().map(|e| dir.join(format!("{action}_1.{e}"))).find(|p| p.is_file());
            let Some(path) = path else {
                absent.push(action.to_string());
                continue;
            };
            let rows = read_expmap_text(&path)?;
            let rows = rows.slice(s![..;self.downsample.max(1), ..]).to_owned();
            let frames = rows.nrows();
            let starts = self.starts(frames).ok_or_else(|| EvalError::TooShort {
                path: path.clone(),
                frames,
                needed: self.length() + 1,
            })?;
            let windows =
                starts.iter().map(|&s0| rows.slice(s![s0..s0 + self.length(), ..]).to_owned()).collect();
            actions.push(ActionWindows { action: action.to_string(), path, frames, starts, windows });
        }
        Ok(TestSet { actions, absent })
    }
}

/// The benchmark's Euler rows of expmap rows (`T x (3 + 3 J)`): every joint's expmap through `expmap2rotmat` and
/// `rotmat2euler`, then the first 6 values (root position and orientation) zeroed.
pub fn euler_rows(x: ArrayView2<'_, f64>) -> Result<Array2<f64>, EvalError> {
    let w = x.ncols();
    if w < 6 || !w.is_multiple_of(3) {
        return Err(EvalError::Width { what: "expmap rows".into(), width: w });
    }
    let mut out = x.to_owned();
    for mut row in out.rows_mut() {
        for k in (3..w).step_by(3) {
            let e = benchmark_expmap_to_euler([row[k], row[k + 1], row[k + 2]]);
            row[k] = e[0];
            row[k + 1] = e[1];
            row[k + 2] = e[2];
        }
        row.slice_mut(s![..6]).fill(0.0);
    }
    Ok(out)
}

/// Per predicted frame, the Euler-angle error of `prediction` (`horizon x W` expmap rows) against the window
/// it continues (`(context + horizon) x W`), over the dimensions whose true Euler values vary over the window.
pub fn euler_error(
    prediction: ArrayView2<'_, f64>,
    window: ArrayView2<'_, f64>,
    context: usize,
) -> Result<Vec<f64>, EvalError> {
    let horizon = prediction.nrows();
    if window.nrows() != context + horizon || window.ncols() != prediction.ncols() {
        return Err(EvalError::Width { what: "prediction and window".into(), width: prediction.ncols() });
    }
    let truth = euler_rows(window)?;
    let used = varying_dims(truth.view());
    Ok(frame_errors(euler_rows(prediction)?.view(), truth.view(), context, &used))
}

/// Per predicted frame, the distance over `used` between predicted Euler rows (`horizon x W`) and the window's
/// (`(context + horizon) x W`) after its context: [`euler_error`] for rows already converted.
pub fn frame_errors(
    pred: ArrayView2<'_, f64>,
    truth: ArrayView2<'_, f64>,
    context: usize,
    used: &[usize],
) -> Vec<f64> {
    (0..pred.nrows()).map(|t| distance(pred.row(t), truth.row(context + t), used)).collect()
}

/// The dimensions the protocol scores: those whose values (`frames x W`) vary, std > 1e-4 (population std,
/// as numpy's).
pub fn varying_dims(truth: ArrayView2<'_, f64>) -> Vec<usize> {
    let mean = truth.mean_axis(Axis(0)).expect("frames");
    (0..truth.ncols())
        .filter(|&d| {
            let var =
                truth.column(d).iter().map(|v| (v - mean[d]).powi(2)).sum::<f64>() / truth.nrows() as f64;
            var.sqrt() > 1e-4
        })
        .collect()
}

/// The Euclidean distance between two rows over the dimensions `used`.
pub fn distance(a: ndarray::ArrayView1<'_, f64>, b: ndarray::ArrayView1<'_, f64>, used: &[usize]) -> f64 {
    used.iter().map(|&d| (a[d] - b[d]).powi(2)).sum::<f64>().sqrt()
}

/// The mean over an action's windows of the per-frame errors of `predict` (context rows -> `horizon x W`
/// prediction rows).
pub fn mean_error(
    aw: &ActionWindows,
    p: &Protocol,
    mut predict: impl FnMut(ArrayView2<'_, f64>) -> Array2<f64>,
) -> Result<Vec<f64>, EvalError> {
    let mut sum = vec![0.0; p.horizon];
    for w in &aw.windows {
        let pred = predict(w.slice(s![..p.context, ..]));
        for (acc, e) in sum.iter_mut().zip(euler_error(pred.view(), w.view(), p.context)?) {
            *acc += e;
        }
    }
    Ok(sum.iter().map(|s| s / aw.windows.len().max(1) as f64).collect())
}
