//! NPSS, the normalised power spectrum similarity of Gopalakrishnan et al. (2019), as their reference code
//! computes it: per sequence and dimension, the power of the DFT over the predicted frames, normalised to sum 1,
//! the L1 distance between the cumulative spectra of prediction and truth (the earth mover's distance on the
//! frequency line), averaged with the truth's total power as weight. Lower is better; 0 is the same spectrum.
//!
//! The reference stores the DFT in a real array, which keeps the real part only: the "power" is
//! `Re(X_k)^2`. That is reproduced here (checked against it in `fixtures/reference/protocol.json`), so the
//! numbers compare with published ones.

use ndarray::ArrayView2;

/// `Re(X_k)^2` for `k = 0..n` of the DFT of `x`.
fn real_power(x: &[f64]) -> Vec<f64> {
    let n = x.len();
    (0..n)
        .map(|k| {
            let re: f64 = x
                .iter()
                .enumerate()
                .map(|(t, v)| v * (2.0 * std::f64::consts::PI * ((k * t) % n) as f64 / n as f64).cos())
                .sum();
            re * re
        })
        .collect()
}

/// The cumulative normalised spectrum (all zeros for a spectrum without power, as in the reference).
fn cdf(power: &[f64]) -> Vec<f64> {
    let total: f64 = power.iter().sum();
    let mut acc = 0.0;
    power
        .iter()
        .map(|p| {
            if total != 0.0 {
                acc += p / total;
            }
            acc
        })
        .collect()
}

/// The EMD and the truth's total power of one dimension's predicted and true frames.
pub fn npss_terms(pred: &[f64], truth: &[f64]) -> (f64, f64) {
    let (pp, pt) = (real_power(pred), real_power(truth));
    let emd = cdf(&pp).iter().zip(cdf(&pt)).map(|(a, b)| (a - b).abs()).sum();
    (emd, pt.iter().sum())
}

/// Accumulates power-weighted EMDs over sequences and dimensions.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Npss {
    weighted: f64,
    power: f64,
}

impl Npss {
    /// Adds the dimensions `used` of one sequence: `pred` and `truth` are `horizon x W`.
    pub fn add(&mut self, pred: ArrayView2<'_, f64>, truth: ArrayView2<'_, f64>, used: &[usize]) {
        for &d in used {
            let (emd, power) = npss_terms(&pred.column(d).to_vec(), &truth.column(d).to_vec());
            self.weighted += emd * power;
            self.power += power;
        }
    }

    /// The power-weighted mean EMD (0 when the truth has no power at all).
    pub fn value(&self) -> f64 {
        if self.power > 0.0 { self.weighted / self.power } else { 0.0 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::Array2;

    #[test]
    fn the_same_spectrum_scores_zero() {
        let x: Vec<f64> = (0..25).map(|t| (0.3 * t as f64).sin() + 0.1).collect();
        let (emd, power) = npss_terms(&x, &x);
        assert!(emd.abs() < 1e-12 && power > 0.0);
        // A constant prediction puts all its power at frequency 0.
        let flat = vec![0.5; 25];
        assert!(npss_terms(&flat, &x).0 > 0.1);
    }

    #[test]
    fn weighted_by_the_truths_power() {
        let t =
            Array2::from_shape_fn(
                (10, 2),
                |(i, d)| if d == 0 { (i as f64).sin() } else { 3.0 * (i as f64).cos() },
            );
        let p = Array2::from_shape_fn((10, 2), |(i, d)| {
            if d == 0 { (0.5 * i as f64).sin() } else { 3.0 * (i as f64).cos() }
        });
        let mut n = Npss::default();
        n.add(p.view(), t.view(), &[0, 1]);
        let (e0, w0) = npss_terms(&p.column(0).to_vec(), &t.column(0).to_vec());
        let (e1, w1) = npss_terms(&p.column(1).to_vec(), &t.column(1).to_vec());
        assert!(e1.abs() < 1e-12);
        assert!((n.value() - (e0 * w0 + e1 * w1) / (w0 + w1)).abs() < 1e-12);
    }
}
