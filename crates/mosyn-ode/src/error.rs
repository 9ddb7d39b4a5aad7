//! Solver failures as structured variants, carried inside `candle_core::Error` so the public API keeps candle's
//! `Result` (downstream code composes solver calls with tensor code) and callers can still match on them.

/// Why a solve stopped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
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
}

impl OdeError {
    /// Into the `candle_core::Error` the public functions return (its `WrappedContext` variant, which keeps the
    /// error downcastable; the context is this error's message).
    pub fn into_candle(self) -> candle_core::Error {
        let context = self.to_string();
        candle_core::Error::WrappedContext { wrapped: Box::new(self), context }
    }

    /// The `OdeError` inside a candle error, looking through context and backtrace wrappers.
    pub fn find(e: &candle_core::Error) -> Option<&OdeError> {
        match e {
            candle_core::Error::WrappedContext { wrapped, .. } => wrapped.downcast_ref::<OdeError>(),
            candle_core::Error::WithBacktrace { inner, .. } => OdeError::find(inner),
            candle_core::Error::Context { inner, .. } => OdeError::find(inner),
            _ => None,
        }
    }
}
