//! A rest pose that every take of a collection starts with: a calibration frame, not motion.
//!
//! Every file of the CMU motion-prediction subset begins with one and the same pose (all rotations at the
//! skeleton's zero but for its constant joints, the root where frame 1 has it), which frame 1 leaves by 1.4 rad
//! in the median file. Half of a test split's 128-frame windows start there (the test takes are short), and that
//! one jump is half of those windows' acceleration energy and two thirds of their finest band's: measured
//! against them, the data looks twice as rough as it moves. Statistics of "how the data moves" start after it.

use ndarray::{Array3, s};

use crate::error::Result;
use crate::take::{Layout, Take};

/// How far two takes' first poses may differ (root-relative joint positions, as a fraction of the largest
/// joint-to-root distance) and still be the same rest pose: far below any two recorded poses.
const SAME_POSE: f64 = 1e-9;

/// Frames at the start of every take that are a shared rest pose: 1 when at least two takes, all of two frames
/// or more, start with the same pose (every joint where it is in the others, relative to the root, to
/// [`SAME_POSE`] of the largest joint-to-root distance), 0 otherwise and for layouts without a skeleton. Two
/// recordings of motion never share a first frame to a billionth of the body's size; a calibration pose
/// exported with every file does.
pub fn shared_rest_frames(takes: &[&Take]) -> Result<usize> {
    if takes.len() < 2 || takes.iter().any(|t| t.frames() < 2) {
        return Ok(0);
    }
    let mut first: Option<Array3<f64>> = None;
    let mut height = 0.0f64;
    for t in takes {
        if matches!(t.layout, Layout::Plain { .. }) {
            return Ok(0);
        }
        let p = t.layout.positions(t.values.slice(s![..2, ..]))?;
        let rel = root_relative(&p);
        height = height.max(extent(&rel));
        match &first {
            None => first = Some(rel),
            Some(f) => {
                if f.dim() != rel.dim() {
                    return Ok(0);
                }
                let gap = f
                    .slice(s![0, .., ..])
                    .iter()
                    .zip(rel.slice(s![0, .., ..]))
                    .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
                if gap.is_nan() || gap > SAME_POSE * height.max(f64::MIN_POSITIVE) {
                    return Ok(0);
                }
            }
        }
    }
    Ok(1)
}

/// Joint positions relative to joint 0 (the root), frame by frame.
fn root_relative(p: &Array3<f64>) -> Array3<f64> {
    p - &p.slice(s![.., 0..1, ..])
}

/// The largest distance of a joint from the root over the frames: the scale the tolerance is taken of.
fn extent(rel: &Array3<f64>) -> f64 {
    rel.rows().into_iter().map(|j| j.dot(&j).sqrt()).fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A matrix without a skeleton has no pose to compare.
    #[test]
    fn plain_matrices_have_no_rest_pose() {
        let t = Take {
            name: "m".into(),
            labels: Default::default(),
            fps: 30.0,
            layout: Layout::Plain { dims: 2 },
            values: ndarray::Array2::zeros((3, 2)),
        };
        assert_eq!(shared_rest_frames(&[&t, &t.clone()]).unwrap(), 0);
    }
}
