//! The per-dimension Gaussian baseline: every frame i.i.d. `N(mean_d, var_d)` fitted to the training frames — the
//! log-likelihood a sequence model has to beat to have learned anything about motion.

use ndarray::Array2;

/// Mean and variance per dimension of all frames of `train`, and the mean log-density per frame-dimension of the
/// frames of `eval` under them (nats). Variances are floored at `var_floor`. `None` without frames.
pub fn gaussian_baseline(train: &[Array2<f64>], eval: &[Array2<f64>], var_floor: f64) -> Option<f64> {
    let d = train.first()?.ncols();
    let (mut n, mut sum, mut sq) = (0usize, vec![0.0; d], vec![0.0; d]);
    for w in train {
        for row in w.rows() {
            n += 1;
            for (j, &v) in row.iter().enumerate() {
                sum[j] += v;
                sq[j] += v * v;
            }
        }
    }
    if n == 0 {
        return None;
    }
    let mean: Vec<f64> = sum.iter().map(|s| s / n as f64).collect();
    let var: Vec<f64> = sq.iter().zip(&mean).map(|(s, m)| (s / n as f64 - m * m).max(var_floor)).collect();
    let (mut total, mut count) = (0.0, 0usize);
    let log2pi = (2.0 * std::f64::consts::PI).ln();
    for w in eval {
        for row in w.rows() {
            for (j, &v) in row.iter().enumerate() {
                let r = v - mean[j];
                total += -0.5 * (log2pi + var[j].ln() + r * r / var[j]);
                count += 1;
            }
        }
    }
    (count > 0).then(|| total / count as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn standard_normal_frames_score_the_entropy() {
        // Frames +-1 in every dimension: mean 0, variance 1, so each value scores -0.5 (ln 2 pi + 1).
        let w = Array2::from_shape_fn((4, 3), |(i, _)| if i % 2 == 0 { 1.0 } else { -1.0 });
        let got = gaussian_baseline(std::slice::from_ref(&w), std::slice::from_ref(&w), 1e-6).unwrap();
        let want = -0.5 * ((2.0 * std::f64::consts::PI).ln() + 1.0);
        assert!((got - want).abs() < 1e-12, "{got} vs {want}");
        assert!(gaussian_baseline(&[], &[w], 1e-6).is_none());
    }
}
