//! Metrics of stochastic prediction over `N` sampled continuations of one context (Yuan & Kitani 2020; Mao et
//! al. 2021), in the protocol's space (the benchmark's Euler values over the dimensions that vary in the
//! window): APD, the mean distance between two different samples (diversity); ADE, the best sample's mean
//! distance to the truth over the horizon; FDE, the best sample's distance at the last predicted frame; and
//! their multimodal forms MMADE / MMFDE (Yuan & Kitani 2020), the same against every pseudo ground truth: the
//! futures of the test windows whose last context frame lies within a threshold of this window's.

use ndarray::ArrayView2;

use crate::protocol::distance;

/// The three metrics of one window.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Stochastic {
    /// Average pairwise distance between samples, over frames (0 for one sample).
    pub apd: f64,
    /// Minimum over samples of the mean distance to the truth.
    pub ade: f64,
    /// Minimum over samples of the distance to the truth at the last frame.
    pub fde: f64,
}

/// Per sample (each `horizon x W`), its distance to `truth` (`horizon x W`) at every frame over `used`.
pub fn frame_distances(
    samples: &[ArrayView2<'_, f64>],
    truth: ArrayView2<'_, f64>,
    used: &[usize],
) -> Vec<Vec<f64>> {
    samples
        .iter()
        .map(|s| (0..truth.nrows()).map(|t| distance(s.row(t), truth.row(t), used)).collect())
        .collect()
}

/// From per-sample frame distances: the index of the sample with the least mean distance (the first of equals),
/// that least mean (ADE), and the least distance at the last frame (FDE).
pub fn best_of(distances: &[Vec<f64>]) -> (usize, f64, f64) {
    let mean = |d: &Vec<f64>| d.iter().sum::<f64>() / d.len().max(1) as f64;
    let (mut best, mut ade, mut fde) = (0, f64::INFINITY, f64::INFINITY);
    for (i, d) in distances.iter().enumerate() {
        if mean(d) < ade {
            (best, ade) = (i, mean(d));
        }
        fde = fde.min(d.last().copied().unwrap_or(f64::INFINITY));
    }
    (best, ade, fde)
}

/// The average distance between two different samples over frames (0 for one sample).
pub fn apd(samples: &[ArrayView2<'_, f64>], used: &[usize]) -> f64 {
    let (mut sum, mut pairs) = (0.0, 0usize);
    for i in 0..samples.len() {
        for j in i + 1..samples.len() {
            let d = frame_distances(&samples[i..=i], samples[j], used);
            sum += d[0].iter().sum::<f64>() / d[0].len().max(1) as f64;
            pairs += 1;
        }
    }
    if pairs > 0 { sum / pairs as f64 } else { 0.0 }
}

/// The metrics of `samples` (each `horizon x W`) against `truth` (`horizon x W`) over the dimensions `used`.
pub fn stochastic(samples: &[ArrayView2<'_, f64>], truth: ArrayView2<'_, f64>, used: &[usize]) -> Stochastic {
    let (_, ade, fde) = best_of(&frame_distances(samples, truth, used));
    Stochastic { apd: apd(samples, used), ade, fde }
}

/// Indices of the windows whose last context frame (`lasts[j]`, a row in the protocol's space) lies within
/// `threshold` of window `i`'s, over `used`: always `i` itself.
pub fn pseudo_ground_truths(
    lasts: &[ndarray::Array1<f64>],
    i: usize,
    used: &[usize],
    threshold: f64,
) -> Vec<usize> {
    (0..lasts.len())
        .filter(|&j| j == i || distance(lasts[i].view(), lasts[j].view(), used) <= threshold)
        .collect()
}

/// MMADE and MMFDE of `samples` against the `futures` (each `horizon x W`) of the pseudo ground truths: per
/// future, the best sample's ADE (FDE), averaged over the futures.
pub fn multimodal(
    samples: &[ArrayView2<'_, f64>],
    futures: &[ArrayView2<'_, f64>],
    used: &[usize],
) -> (f64, f64) {
    let (mut ade, mut fde) = (0.0, 0.0);
    for f in futures {
        let (_, a, d) = best_of(&frame_distances(samples, *f, used));
        ade += a;
        fde += d;
    }
    let n = futures.len().max(1) as f64;
    (ade / n, fde / n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::array;

    #[test]
    fn closed_forms_on_small_cases() {
        let truth = array![[0.0, 0.0, 5.0], [0.0, 0.0, 5.0]];
        let a = array![[3.0, 4.0, 9.0], [0.0, 0.0, 9.0]]; // distances 5, 0 over dims 0, 1
        let b = array![[0.0, 1.0, 9.0], [0.0, 2.0, 9.0]]; // distances 1, 2
        let used = [0, 1];
        let m = stochastic(&[a.view(), b.view()], truth.view(), &used);
        assert_eq!(m.ade, 1.5); // min(2.5, 1.5)
        assert_eq!(m.fde, 0.0); // min(0, 2)
        // a - b: (3, 3) -> sqrt(18); (0, -2) -> 2.
        assert!((m.apd - (18f64.sqrt() + 2.0) / 2.0).abs() < 1e-12);
        assert_eq!(stochastic(&[a.view()], truth.view(), &used).apd, 0.0);
        // Against the truth alone, MMADE / MMFDE are ADE / FDE; a second future averages in.
        assert_eq!(multimodal(&[a.view(), b.view()], &[truth.view()], &used), (1.5, 0.0));
        let other = array![[3.0, 4.0, 0.0], [0.0, 0.0, 0.0]]; // a matches it exactly
        assert_eq!(multimodal(&[a.view(), b.view()], &[truth.view(), other.view()], &used), (0.75, 0.0));
    }

    #[test]
    fn pseudo_ground_truths_within_the_threshold() {
        let lasts = vec![array![0.0, 0.0], array![0.3, 0.4], array![3.0, 4.0]];
        assert_eq!(pseudo_ground_truths(&lasts, 0, &[0, 1], 0.5), vec![0, 1]);
        assert_eq!(pseudo_ground_truths(&lasts, 2, &[0, 1], 0.5), vec![2]);
        assert_eq!(pseudo_ground_truths(&lasts, 0, &[0, 1], 10.0), vec![0, 1, 2]);
    }
}
