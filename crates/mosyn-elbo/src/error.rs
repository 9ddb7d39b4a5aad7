//! The contract's failures as structured variants. The trait and the ops return `candle_core::Error` (candle's
//! custom ops must), so these travel inside it: [`ElboError::into_candle`] wraps one, [`ElboError::find`] gets
//! it back, and `ElboError::from` turns any candle error into one.

use std::path::PathBuf;
use std::sync::Arc;

/// What failed in a model's configuration, parameters, batch or ops.
#[derive(Debug, Clone, thiserror::Error)]
pub enum ElboError {
    /// A model configuration that does not validate: the model, and what is wrong (`ModelConfig::validate`'s
    /// message, which names the model, the field and the reason).
    #[error("{reason}")]
    Config {
        /// The model (`BandElbo::NAME`).
        model: &'static str,
        /// The model, the field and why.
        reason: String,
    },
    /// A weights file that cannot be written, read or used (its names or shapes do not match the model).
    #[error("{}: {message}", path.display())]
    Weights {
        /// The file.
        path: PathBuf,
        /// What failed.
        message: String,
    },
    /// A parameter asked for with another shape than it has, or one that does not exist.
    #[error("parameter {name}: {message}")]
    Parameter {
        /// The parameter.
        name: String,
        /// What does not match.
        message: String,
    },
    /// A model larger than the limit it was counted against (before anything is allocated).
    #[error("the model asks for more than {limit} parameters (at {name}, shape {shape:?})")]
    TooLarge {
        /// The limit.
        limit: usize,
        /// The parameter that passes it.
        name: String,
        /// Its shape.
        shape: Vec<usize>,
    },
    /// Windows that cannot make a batch (none, or of different shapes), or a window the batch does not have.
    #[error("batch: {0}")]
    Batch(String),
    /// The decomposition refused the windows.
    #[error("decomposition: {0}")]
    Decomposition(String),
    /// An op's inputs of shapes it cannot use.
    #[error("{op}: {message}")]
    Shape {
        /// The op.
        op: String,
        /// Which shapes.
        message: String,
    },
    /// An op's inputs in a dtype other than f32 or f64.
    #[error("{op}: f32 or f64 only, got {got}")]
    Dtype {
        /// The op.
        op: String,
        /// What it got.
        got: String,
    },
    /// A lock that a panicking thread left poisoned.
    #[error("{0} is poisoned")]
    Poisoned(&'static str),
    /// A tensor operation of candle's that failed.
    #[error("tensor operation: {0}")]
    Tensor(Arc<candle_core::Error>),
}

impl ElboError {
    /// Into a `candle_core::Error` that displays as this error's one-line message and that [`ElboError::find`]
    /// gets back: candle's `Io` variant around `std::io::Error::other(self)`, the only candle variant that holds
    /// a downcastable error and shows its `Display` (`WrappedContext` shows the `Debug` form, on two lines).
    /// [`ElboError::Tensor`] becomes the candle error it holds.
    pub fn into_candle(self) -> candle_core::Error {
        if let ElboError::Tensor(inner) = self {
            return Arc::try_unwrap(inner).unwrap_or_else(|a| candle_core::Error::Msg(a.to_string()));
        }
        carry_in_candle(self)
    }

    /// The `ElboError` inside a candle error, looking through context and backtrace wrappers.
    pub fn find(e: &candle_core::Error) -> Option<&ElboError> {
        find_in_candle(e)
    }

    /// [`ElboError::Shape`] of `op`, as a candle error.
    pub fn shape(op: impl Into<String>, message: impl Into<String>) -> candle_core::Error {
        ElboError::Shape { op: op.into(), message: message.into() }.into_candle()
    }

    /// [`ElboError::Dtype`] of `op`, as a candle error.
    pub fn dtype(op: impl Into<String>, got: impl std::fmt::Debug) -> candle_core::Error {
        ElboError::Dtype { op: op.into(), got: format!("{got:?}") }.into_candle()
    }
}

/// `e` inside a `candle_core::Error` that displays as `e`'s one-line message and that [`find_in_candle`] gets
/// back: candle's `Io` variant around `std::io::Error::other(e)`, the only candle variant that holds a
/// downcastable error and shows its `Display`. How the contract's errors and the layers' travel through candle's
/// ops.
pub fn carry_in_candle<E: std::error::Error + Send + Sync + 'static>(e: E) -> candle_core::Error {
    candle_core::Error::Io(std::io::Error::other(e))
}

/// The `E` that [`carry_in_candle`] put inside a candle error, looking through context and backtrace wrappers.
pub fn find_in_candle<E: std::error::Error + 'static>(e: &candle_core::Error) -> Option<&E> {
    match e {
        candle_core::Error::Io(io) => io.get_ref()?.downcast_ref::<E>(),
        candle_core::Error::WithBacktrace { inner, .. } | candle_core::Error::Context { inner, .. } => {
            find_in_candle(inner)
        }
        _ => None,
    }
}

impl From<candle_core::Error> for ElboError {
    /// The contract failure inside `e` when there is one (see [`ElboError::find`]), else [`ElboError::Tensor`].
    fn from(e: candle_core::Error) -> ElboError {
        match ElboError::find(&e) {
            Some(inner) => inner.clone(),
            None => ElboError::Tensor(Arc::new(e)),
        }
    }
}

impl From<ElboError> for candle_core::Error {
    fn from(e: ElboError) -> candle_core::Error {
        e.into_candle()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A variant survives the trip through candle's error (and a context added on the way); candle's own
    /// errors come back as `Tensor`.
    #[test]
    fn variants_travel_inside_candle_errors() {
        let e: candle_core::Error = ElboError::Batch("a batch needs at least one window".into()).into();
        let e = candle_core::Error::Context { inner: Box::new(e), context: Box::new("while batching") };
        assert!(matches!(ElboError::find(&e), Some(ElboError::Batch(_))));
        assert!(matches!(ElboError::from(e), ElboError::Batch(_)));
        let plain = candle_core::Error::Msg("plain".into());
        assert!(ElboError::find(&plain).is_none());
        assert!(matches!(ElboError::from(plain), ElboError::Tensor(_)));
        // Through candle, the message is still one line.
        let e = ElboError::dtype("fused MLP", candle_core::DType::U8);
        assert_eq!(e.to_string(), "fused MLP: f32 or f64 only, got U8");
    }
}
