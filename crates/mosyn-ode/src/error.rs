//! Solver failures as structured variants: the public solvers return them directly, and they convert into
//! `candle_core::Error` (and back) so solver calls compose with tensor code through `?`.

use std::sync::Arc;

/// Why a solve stopped.
#[derive(Debug, Clone, thiserror::Error)]
pub enum OdeError {
    /// The step-size controller asked for a step below `min_step` (or one that no longer moves `t`).
    #[error("step size too small at t = {t}: dt = {dt:e}")]
    StepSizeTooSmall {
        /// Where the solver stood.
        t: f64,
        /// The step it wanted.
        dt: f64,
    },
    /// More step attempts than `max_steps`.
    #[error("more than {steps} steps, stopped at t = {t}")]
    MaxStepsExceeded {
        /// Where the solver stood.
        t: f64,
        /// The limit.
        steps: usize,
    },
    /// The state or its derivative became NaN or infinite.
    #[error("non-finite state or derivative at t = {t}")]
    NonFinite {
        /// The last time at which the state was finite.
        t: f64,
    },
    /// The output times are not strictly monotonic (or fewer than one).
    #[error("invalid output times: {0}")]
    InvalidTimes(String),
    /// An option that cannot be used (the message says which and why).
    #[error("invalid solver options: {0}")]
    InvalidOptions(String),
    /// A tensor operation failed: the field's evaluation, or the solver's own arithmetic on the state (shapes,
    /// dtypes, devices).
    #[error("tensor operation: {0}")]
    Tensor(Arc<candle_core::Error>),
}

impl From<candle_core::Error> for OdeError {
    /// The solver failure inside `e` when there is one (see [`OdeError::find`]), else [`OdeError::Tensor`].
    fn from(e: candle_core::Error) -> OdeError {
        match OdeError::find(&e) {
            Some(inner) => inner.clone(),
            None => OdeError::Tensor(Arc::new(e)),
        }
    }
}

impl From<OdeError> for candle_core::Error {
    /// A tensor failure as the candle error it was; a solver failure wrapped so that [`OdeError::find`] finds it.
    fn from(e: OdeError) -> candle_core::Error {
        match e {
            OdeError::Tensor(inner) => {
                Arc::try_unwrap(inner).unwrap_or_else(|a| candle_core::Error::Msg(a.to_string()))
            }
            other => other.into_candle(),
        }
    }
}

impl OdeError {
    /// Into a `candle_core::Error`, carried as the source of an I/O-kind error: it stays downcastable
    /// ([`OdeError::find`]) and displays as this error's one line (candle's `WrappedContext` prints its
    /// context and the error again, on two lines).
    pub fn into_candle(self) -> candle_core::Error {
        candle_core::Error::Io(std::io::Error::other(self))
    }

    /// The `OdeError` inside a candle error, looking through context and backtrace wrappers.
    pub fn find(e: &candle_core::Error) -> Option<&OdeError> {
        match e {
            candle_core::Error::Io(io) => io.get_ref()?.downcast_ref::<OdeError>(),
            candle_core::Error::WrappedContext { wrapped, .. } => wrapped.downcast_ref::<OdeError>(),
            candle_core::Error::WithBacktrace { inner, .. } => OdeError::find(inner),
            candle_core::Error::Context { inner, .. } => OdeError::find(inner),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A solver failure carried through candle reads as its one line and comes back as the variant it was,
    /// also under a context; a tensor failure comes back as the candle error it was.
    #[test]
    fn a_solver_failure_survives_candle_as_one_line() {
        let e: candle_core::Error = OdeError::MaxStepsExceeded { t: 0.5, steps: 10 }.into();
        assert_eq!(e.to_string(), "more than 10 steps, stopped at t = 0.5");
        assert!(matches!(OdeError::find(&e), Some(OdeError::MaxStepsExceeded { steps: 10, .. })));
        let wrapped = e.context("solving the field");
        assert!(matches!(OdeError::from(wrapped), OdeError::MaxStepsExceeded { steps: 10, .. }));
        let tensor: candle_core::Error =
            OdeError::Tensor(Arc::new(candle_core::Error::Msg("shape".into()))).into();
        assert_eq!(tensor.to_string(), "shape");
        assert!(OdeError::find(&tensor).is_none());
    }
}
