//! What the filter sees beyond the ends of a signal.

use std::fmt;
use std::str::FromStr;

use crate::error::BandError;

/// Boundary handling at both ends of the time axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Boundary {
    /// Zeros outside (what the seed code's `np.convolve(x, f, 'same')` does). It drags the base band towards 0
    /// near both ends, so the finest texture band takes up the whole signal value there.
    Zero,
    /// Mirror about the end sample, which is not repeated: `x[-i] = x[i]` (numpy.pad "reflect"). The default:
    /// a smooth signal stays smooth across the edge, so edge frames get no artificial texture.
    #[default]
    Reflect,
    /// Repeat the end sample: `x[-i] = x[0]`.
    Replicate,
}

impl Boundary {
    /// The in-range index that stands for (possibly out-of-range) index `i` of a signal of `n` samples, or
    /// `None` for a zero sample.
    pub fn source(self, i: isize, n: usize) -> Option<usize> {
        let last = isize::try_from(n).ok()? - 1;
        if (0..=last).contains(&i) {
            return usize::try_from(i).ok();
        }
        match self {
            Boundary::Zero => None,
            Boundary::Replicate => usize::try_from(i.clamp(0, last)).ok(),
            Boundary::Reflect => {
                if last == 0 {
                    return Some(0);
                }
                let period = 2 * last;
                let m = i.rem_euclid(period);
                usize::try_from(if m > last { period - m } else { m }).ok()
            }
        }
    }
}

impl fmt::Display for Boundary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Boundary::Zero => "zero",
            Boundary::Reflect => "reflect",
            Boundary::Replicate => "replicate",
        })
    }
}

impl FromStr for Boundary {
    type Err = BandError;
    fn from_str(s: &str) -> Result<Self, BandError> {
        match s.trim().to_ascii_lowercase().as_str() {
            "zero" => Ok(Boundary::Zero),
            "reflect" => Ok(Boundary::Reflect),
            "replicate" => Ok(Boundary::Replicate),
            _ => Err(BandError::InvalidSpec(format!(
                "unknown boundary '{s}': expected zero, reflect or replicate"
            ))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reflect_matches_numpy_pad() {
        // numpy.pad(np.arange(4), 6, "reflect") == [0 1 2 3 2 1 | 0 1 2 3 | 2 1 0 1 2 3]
        let got: Vec<usize> = (-6..10).map(|i| Boundary::Reflect.source(i, 4).unwrap()).collect();
        assert_eq!(got, [0, 1, 2, 3, 2, 1, 0, 1, 2, 3, 2, 1, 0, 1, 2, 3]);
        assert_eq!(Boundary::Reflect.source(-3, 1), Some(0));
        assert_eq!(Boundary::Replicate.source(-3, 4), Some(0));
        assert_eq!(Boundary::Replicate.source(9, 4), Some(3));
        assert_eq!(Boundary::Zero.source(-1, 4), None);
    }
}
