//! The one error type of `mosyn-bands`.

/// What can go wrong when decomposing.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BandError {
    /// A spec, filter or boundary that is not valid (the message says why).
    #[error("invalid band spec: {0}")]
    InvalidSpec(String),
    /// The input has no frames or no dimensions.
    #[error("cannot decompose an empty signal ({frames} frames x {dims} dims)")]
    Empty {
        /// Frames.
        frames: usize,
        /// Dimensions.
        dims: usize,
    },
    /// The input holds NaN or infinity.
    #[error("frame {frame}, dimension {dim}: value is not finite")]
    NonFinite {
        /// Frame index.
        frame: usize,
        /// Dimension index.
        dim: usize,
    },
    /// A prefix longer than the signal.
    #[error("prefix of {prefix} frames asked of a signal of {frames}")]
    PrefixTooLong {
        /// Requested prefix length.
        prefix: usize,
        /// Frames available.
        frames: usize,
    },
}

/// `Result` with [`BandError`].
pub type Result<T, E = BandError> = std::result::Result<T, E>;
