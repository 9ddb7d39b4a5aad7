//! Running a model trained at a lower frame rate on the protocol's frames: every `q`-th context frame (ending at
//! the last one) goes in, and the model's `ceil(horizon / q)` frames come back linearly interpolated to the
//! protocol's rate, anchored at the last context frame.

use ndarray::{Array2, ArrayView2, s};

/// The context at `1/q` of its rate: rows `C-1, C-1-q, ...` of `context` (`C x W`), in time order,
/// `((C - 1) / q + 1) x W`. `q = 1` returns all of it.
pub fn subsample_context(context: ArrayView2<'_, f64>, q: usize) -> Array2<f64> {
    let q = q.max(1);
    let c = context.nrows();
    if c == 0 {
        return context.to_owned();
    }
    let first = (c - 1) % q;
    context.slice(s![first..;q, ..]).to_owned()
}

/// Frames the model must predict at `1/q` of the rate to cover `horizon` protocol frames: `ceil(horizon / q)`.
pub fn coarse_horizon(horizon: usize, q: usize) -> usize {
    horizon.div_ceil(q.max(1))
}

/// `horizon x W` protocol frames from `coarse` (`H' x W`, the model's frames `q, 2q, ...` protocol frames after
/// the last context frame `last`, length `W`): frame `t` (1-based offset from `last`) is the straight line between
/// the anchors `q * floor(t / q)` and the next one, anchor 0 being `last`. `coarse` must have at least
/// `coarse_horizon(horizon, q)` rows.
pub fn interpolate(last: &[f64], coarse: ArrayView2<'_, f64>, q: usize, horizon: usize) -> Array2<f64> {
    let q = q.max(1);
    assert!(coarse.nrows() >= coarse_horizon(horizon, q), "interpolate: too few coarse frames");
    assert_eq!(last.len(), coarse.ncols(), "interpolate: widths differ");
    let anchor = |k: usize, d: usize| if k == 0 { last[d] } else { coarse[[k - 1, d]] };
    let mut out = Array2::zeros((horizon, coarse.ncols()));
    for t in 1..=horizon {
        let (k, r) = (t / q, t % q);
        let w = r as f64 / q as f64;
        for d in 0..coarse.ncols() {
            let a = anchor(k, d);
            out[[t - 1, d]] = if r == 0 { a } else { a + w * (anchor(k + 1, d) - a) };
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::array;

    #[test]
    fn every_qth_context_frame_ending_at_the_last() {
        let c = Array2::from_shape_fn((5, 1), |(i, _)| i as f64);
        assert_eq!(subsample_context(c.view(), 2), array![[0.0], [2.0], [4.0]]);
        let c = Array2::from_shape_fn((50, 1), |(i, _)| i as f64);
        let s = subsample_context(c.view(), 2);
        assert_eq!(s.nrows(), 25);
        assert_eq!((s[[0, 0]], s[[24, 0]]), (1.0, 49.0));
        assert_eq!(subsample_context(c.view(), 1), c);
    }

    /// A straight line sampled at the coarse rate comes back exactly at the fine rate.
    #[test]
    fn lines_are_reproduced() {
        let (q, horizon) = (2, 25);
        let h = coarse_horizon(horizon, q);
        assert_eq!(h, 13);
        let line = |t: f64| [1.0 + 0.5 * t, -2.0 * t];
        let coarse = Array2::from_shape_fn((h, 2), |(k, d)| line(((k + 1) * q) as f64)[d]);
        let out = interpolate(&line(0.0), coarse.view(), q, horizon);
        assert_eq!(out.dim(), (horizon, 2));
        for t in 1..=horizon {
            for d in 0..2 {
                assert!((out[[t - 1, d]] - line(t as f64)[d]).abs() < 1e-12);
            }
        }
        // q = 1 is the identity.
        let same = interpolate(&[0.0, 0.0], coarse.view(), 1, h);
        assert_eq!(same, coarse);
    }

    #[test]
    fn three_to_one() {
        let coarse = array![[3.0], [6.0]];
        let out = interpolate(&[0.0], coarse.view(), 3, 5);
        let want = [1.0, 2.0, 3.0, 4.0, 5.0];
        for (o, w) in out.iter().zip(want) {
            assert!((o - w).abs() < 1e-12);
        }
    }
}
