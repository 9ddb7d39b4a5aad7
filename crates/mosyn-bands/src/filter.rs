//! Smoothing filters: symmetric, odd-length, normalised taps.

use std::fmt;
use std::str::FromStr;

use crate::error::{BandError, Result};

/// A smoothing filter `f` of Eq. 1.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum Filter {
    /// `w` equal taps (odd `w`); `Box(3)` is the seed code's filter.
    Box(usize),
    /// `n` binomial taps (odd `n`): row `n - 1` of Pascal's triangle over `2^(n-1)`; `Binomial(5)` is
    /// `[1, 4, 6, 4, 1] / 16`.
    Binomial(usize),
    /// Taps `exp(-i² / 2σ²)` for `|i| <= ceil(3σ)`, normalised.
    Gaussian(f64),
}

impl Filter {
    /// Checks the parameter.
    pub fn validate(&self) -> Result<()> {
        match *self {
            Filter::Box(w) | Filter::Binomial(w) if w == 0 || w % 2 == 0 => Err(BandError::InvalidSpec(
                format!("filter {self}: the tap count must be odd and at least 1"),
            )),
            Filter::Binomial(n) if n > 61 => {
                Err(BandError::InvalidSpec(format!("filter {self}: at most 61 binomial taps")))
            }
            Filter::Gaussian(s) if !(s.is_finite() && s > 0.0 && s <= 1000.0) => {
                Err(BandError::InvalidSpec(format!("filter gaussian:{s}: sigma must be in (0, 1000]")))
            }
            _ => Ok(()),
        }
    }

    /// The taps, centre in the middle, summing to 1.
    pub fn taps(&self) -> Result<Vec<f64>> {
        self.validate()?;
        let taps: Vec<f64> = match *self {
            Filter::Box(w) => vec![1.0; w],
            Filter::Binomial(n) => {
                let mut row = vec![1.0f64];
                for _ in 1..n {
                    let mut next = vec![1.0; row.len() + 1];
                    for i in 1..row.len() {
                        next[i] = row[i - 1] + row[i];
                    }
                    row = next;
                }
                row
            }
            Filter::Gaussian(sigma) => {
                #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
                let h = (3.0 * sigma).ceil() as i64;
                (-h..=h).map(|i| (-((i * i) as f64) / (2.0 * sigma * sigma)).exp()).collect()
            }
        };
        let sum: f64 = taps.iter().sum();
        Ok(taps.into_iter().map(|t| t / sum).collect())
    }
}

impl fmt::Display for Filter {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Filter::Box(w) => write!(f, "box{w}"),
            Filter::Binomial(n) => write!(f, "binomial{n}"),
            Filter::Gaussian(s) => write!(f, "gaussian:{s}"),
        }
    }
}

impl FromStr for Filter {
    type Err = BandError;
    /// `box3`, `box5`, `binomial5`, `gaussian:1.5` (also `box:7`, `binomial:7`).
    fn from_str(s: &str) -> Result<Self> {
        let bad = || {
            BandError::InvalidSpec(format!(
                "unknown filter '{s}': expected boxW, binomialN or gaussian:SIGMA"
            ))
        };
        let lower = s.trim().to_ascii_lowercase();
        let count = |rest: &str| rest.trim_start_matches(':').parse::<usize>().map_err(|_| bad());
        let f = if let Some(rest) = lower.strip_prefix("gaussian") {
            Filter::Gaussian(rest.strip_prefix(':').ok_or_else(bad)?.parse::<f64>().map_err(|_| bad())?)
        } else if let Some(rest) = lower.strip_prefix("binomial") {
            Filter::Binomial(count(rest)?)
        } else if let Some(rest) = lower.strip_prefix("box") {
            Filter::Box(count(rest)?)
        } else {
            return Err(bad());
        };
        f.validate()?;
        Ok(f)
    }
}

impl TryFrom<String> for Filter {
    type Error = BandError;
    fn try_from(s: String) -> Result<Self> {
        s.parse()
    }
}

impl From<Filter> for String {
    fn from(f: Filter) -> String {
        f.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn taps_are_the_documented_ones() {
        assert_eq!(
            Filter::Binomial(5).taps().unwrap(),
            vec![1.0 / 16.0, 4.0 / 16.0, 6.0 / 16.0, 4.0 / 16.0, 1.0 / 16.0]
        );
        assert_eq!(Filter::Box(3).taps().unwrap(), vec![1.0 / 3.0; 3]);
        let g = Filter::Gaussian(1.0).taps().unwrap();
        assert_eq!(g.len(), 7);
        assert!((g[3] / g[4] - (0.5f64).exp()).abs() < 1e-12);
        assert!((g.iter().sum::<f64>() - 1.0).abs() < 1e-15);
    }

    #[test]
    fn parses_and_rejects() {
        for s in ["box3", "box5", "binomial5", "gaussian:1.5", "box:7"] {
            let f: Filter = s.parse().unwrap();
            assert_eq!(f.to_string().parse::<Filter>().unwrap(), f);
        }
        for s in ["box4", "box0", "gaussian:-1", "gaussian:nan", "median3", "binomial", "gaussian"] {
            assert!(s.parse::<Filter>().is_err(), "{s}");
        }
    }
}
