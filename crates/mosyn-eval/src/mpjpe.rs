//! MPJPE: the mean per-joint position error, in the skeleton's units (millimetres for CMU), after forward
//! kinematics of root-relative poses (the first 6 values, root position and orientation, zeroed as the Euler
//! protocol zeroes them), so it scores the body's pose, not where it stands.

use mosyn_data::{Layout, Take};
use ndarray::{Array2, Array3, ArrayView2, ArrayView3};

use crate::EvalError;

/// World positions `(T, J, 3)` of expmap `rows` (`T x W`, the stored layout of `layout`) with the root's position
/// and orientation zeroed.
pub fn root_relative_positions(layout: &Layout, rows: ArrayView2<'_, f64>) -> Result<Array3<f64>, EvalError> {
    let mut values: Array2<f64> = rows.to_owned();
    let root = 6.min(values.ncols());
    values.columns_mut().into_iter().take(root).for_each(|mut c| c.fill(0.0));
    let take =
        Take { name: "mpjpe".into(), labels: Default::default(), fps: 1.0, layout: layout.clone(), values };
    Ok(take.positions()?)
}

/// Per frame, the mean over joints of the distance between `a` and `b` (each `(T, J, 3)`).
pub fn mpjpe(a: ArrayView3<'_, f64>, b: ArrayView3<'_, f64>) -> Vec<f64> {
    let (t, j, _) = a.dim();
    (0..t)
        .map(|f| {
            (0..j)
                .map(|k| (0..3).map(|c| (a[[f, k, c]] - b[[f, k, c]]).powi(2)).sum::<f64>().sqrt())
                .sum::<f64>()
                / j.max(1) as f64
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distances_per_frame() {
        let a = Array3::zeros((2, 2, 3));
        let mut b = Array3::zeros((2, 2, 3));
        b[[1, 0, 0]] = 3.0;
        b[[1, 0, 1]] = 4.0;
        assert_eq!(mpjpe(a.view(), b.view()), vec![0.0, 2.5]);
    }
}
