//! The zero-velocity baseline: every predicted frame is the last context frame (Martinez et al.'s strong simple
//! baseline), in every results table.

use ndarray::{Array2, ArrayView2, Axis};

/// `horizon` copies of the last row of `context` (`C x W`): `horizon x W`.
pub fn zero_velocity(context: ArrayView2<'_, f64>, horizon: usize) -> Array2<f64> {
    let last = context.row(context.nrows() - 1);
    let mut out = Array2::zeros((horizon, context.ncols()));
    for mut r in out.axis_iter_mut(Axis(0)) {
        r.assign(&last);
    }
    out
}
