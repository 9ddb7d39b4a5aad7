//! A number over seeds: its mean, sample standard deviation and the values.

/// Mean, sample standard deviation (0 for one value) and the values over seeds.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Stat {
    /// The mean.
    pub mean: f64,
    /// The sample standard deviation.
    pub std: f64,
    /// The values, one per seed.
    pub values: Vec<f64>,
}

impl Stat {
    /// The statistic of `values` (`None` when empty).
    pub fn of(values: Vec<f64>) -> Option<Stat> {
        if values.is_empty() {
            return None;
        }
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let std = if values.len() > 1 {
            (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
        } else {
            0.0
        };
        Some(Stat { mean, std, values })
    }

    /// `mean ± std` (just the mean for one value).
    pub fn show(&self, decimals: usize) -> String {
        if self.values.len() > 1 {
            format!("{:.d$} ± {:.d$}", self.mean, self.std, d = decimals)
        } else {
            format!("{:.d$}", self.mean, d = decimals)
        }
    }

    /// The same in percent (of a share).
    pub fn percent(&self) -> Stat {
        Stat {
            mean: 100.0 * self.mean,
            std: 100.0 * self.std,
            values: self.values.iter().map(|v| 100.0 * v).collect(),
        }
    }
}

/// Element-wise statistics of equally long vectors (one per seed; the shortest sets the length).
pub fn stats_of(vectors: &[Vec<f64>]) -> Vec<Stat> {
    let n = vectors.iter().map(Vec::len).min().unwrap_or(0);
    (0..n).filter_map(|i| Stat::of(vectors.iter().map(|v| v[i]).collect())).collect()
}

/// `show` of a statistic that may be missing (`—`).
pub fn show(s: Option<&Stat>, decimals: usize) -> String {
    s.map_or_else(|| "—".to_string(), |s| s.show(decimals))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_over_seeds() {
        let s = Stat::of(vec![1.0, 2.0, 3.0]).unwrap();
        assert!((s.mean - 2.0).abs() < 1e-12 && (s.std - 1.0).abs() < 1e-12);
        assert_eq!(s.show(2), "2.00 ± 1.00");
        assert_eq!(Stat::of(vec![0.5]).unwrap().show(1), "0.5");
        assert!(Stat::of(vec![]).is_none());
        let per = stats_of(&[vec![1.0, 4.0], vec![3.0, 4.0]]);
        assert_eq!((per[0].mean, per[1].std), (2.0, 0.0));
        assert_eq!(show(None, 2), "—");
    }
}
