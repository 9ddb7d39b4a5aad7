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
    /// Mirror about the end sample, which is not repeated: `x[-i] = x[i]` (numpy.pad "reflect"). A signal at
    /// rest stays smooth across the edge; a moving one is bent back (see [`Boundary::Odd`]).
    Reflect,
    /// Repeat the end sample: `x[-i] = x[0]`.
    Replicate,
    /// Point reflection through the end sample: `x[-i] = 2 x[0] - x[i]` (numpy.pad "reflect" with
    /// `reflect_type="odd"`). A signal that moves at a steady rate keeps that rate across the edge, so the
    /// smoothing of a linear trend is the trend itself and the edge frames' bands are like interior frames'.
    /// `Reflect` instead bends every moving signal back at the edge: the last frame's base band lags the motion
    /// and its textures carry the lag, which is what a model that continues the last frames then starts from.
    /// Beyond a whole signal's length the mirror stops at the far end. The default: a model conditioned on a
    /// context continues from its last frames, and with `Reflect` the banded models' first predicted frame paid
    /// for the lag (docs/decomposition.md).
    #[default]
    Odd,
}

/// What an index outside the signal reads, in terms of samples inside it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// A zero.
    Zero,
    /// Sample `i`.
    Sample(usize),
    /// `2 x[end] - x[mirror]`.
    Odd {
        /// The end sample the signal is reflected through.
        end: usize,
        /// The sample reflected.
        mirror: usize,
    },
}

impl Boundary {
    /// What (possibly out-of-range) index `i` of a signal of `n > 0` samples reads.
    pub fn source(self, i: isize, n: usize) -> Source {
        let Some(last) = isize::try_from(n).ok().map(|n| n - 1).filter(|&l| l >= 0) else {
            return Source::Zero;
        };
        let at = |j: isize| usize::try_from(j).unwrap_or(0);
        if (0..=last).contains(&i) {
            return Source::Sample(at(i));
        }
        match self {
            Boundary::Zero => Source::Zero,
            Boundary::Replicate => Source::Sample(at(i.clamp(0, last))),
            Boundary::Reflect => {
                if last == 0 {
                    return Source::Sample(0);
                }
                let period = 2 * last;
                let m = i.rem_euclid(period);
                Source::Sample(at(if m > last { period - m } else { m }))
            }
            Boundary::Odd => {
                let (end, mirror) = if i < 0 { (0, (-i).min(last)) } else { (last, (2 * last - i).max(0)) };
                Source::Odd { end: at(end), mirror: at(mirror) }
            }
        }
    }

    /// The value index `i` of `x` reads under this rule.
    pub fn value<F: num_traits::Float>(self, x: &[F], i: isize) -> F {
        match self.source(i, x.len()) {
            Source::Zero => F::zero(),
            Source::Sample(s) => x[s],
            Source::Odd { end, mirror } => x[end] + x[end] - x[mirror],
        }
    }
}

impl fmt::Display for Boundary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Boundary::Zero => "zero",
            Boundary::Reflect => "reflect",
            Boundary::Replicate => "replicate",
            Boundary::Odd => "odd",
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
            "odd" => Ok(Boundary::Odd),
            _ => Err(BandError::InvalidSpec(format!(
                "unknown boundary '{s}': expected zero, reflect, replicate or odd"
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
        let x: Vec<f64> = (0..4).map(f64::from).collect();
        let got: Vec<f64> = (-6..10).map(|i| Boundary::Reflect.value(&x, i)).collect();
        assert_eq!(got, [0., 1., 2., 3., 2., 1., 0., 1., 2., 3., 2., 1., 0., 1., 2., 3.]);
        assert_eq!(Boundary::Reflect.source(-3, 1), Source::Sample(0));
        assert_eq!(Boundary::Replicate.source(-3, 4), Source::Sample(0));
        assert_eq!(Boundary::Replicate.source(9, 4), Source::Sample(3));
        assert_eq!(Boundary::Zero.source(-1, 4), Source::Zero);
    }

    #[test]
    fn odd_matches_numpy_pad_and_continues_a_line() {
        // numpy.pad([1, 2, 4, 7], 2, "reflect", reflect_type="odd") == [-2, 0, | 1, 2, 4, 7, | 10, 12]
        let x = [1.0f64, 2.0, 4.0, 7.0];
        let got: Vec<f64> = (-2..6).map(|i| Boundary::Odd.value(&x, i)).collect();
        assert_eq!(got, [-2.0, 0.0, 1.0, 2.0, 4.0, 7.0, 10.0, 12.0]);
        // a line continues as itself on both sides
        let line = [3.0f64, 5.0, 7.0];
        assert_eq!(Boundary::Odd.value(&line, -1), 1.0);
        assert_eq!(Boundary::Odd.value(&line, 4), 11.0);
        // past the whole signal the mirror stops at the far end
        assert_eq!(Boundary::Odd.source(-9, 3), Source::Odd { end: 0, mirror: 2 });
        assert_eq!(Boundary::Odd.source(9, 3), Source::Odd { end: 2, mirror: 0 });
    }
}
