//! The layers' and kernels' failures as structured variants. Layers are candle modules and the fused ops
//! candle custom ops, which return `candle_core::Error`, so these travel inside it: [`NnError::into_candle`]
//! wraps one (it displays as one line), [`NnError::find`] gets it back.

use std::sync::Arc;

/// What failed in a layer or a fused op.
#[derive(Debug, Clone, thiserror::Error)]
pub enum NnError {
    /// An op's inputs of shapes it cannot use (or a layer built with none).
    #[error("{op}: {message}")]
    Shape {
        /// The op or layer.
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
    /// A tensor operation of candle's that failed.
    #[error("tensor operation: {0}")]
    Tensor(Arc<candle_core::Error>),
}

impl NnError {
    /// Into a `candle_core::Error` that displays as this error's one-line message and that [`NnError::find`]
    /// gets back ([`mosyn_elbo::carry_in_candle`], as the contract's `ElboError` travels). [`NnError::Tensor`] becomes the candle error it holds.
    pub fn into_candle(self) -> candle_core::Error {
        if let NnError::Tensor(inner) = self {
            return Arc::try_unwrap(inner).unwrap_or_else(|a| candle_core::Error::Msg(a.to_string()));
        }
        mosyn_elbo::carry_in_candle(self)
    }

    /// The `NnError` inside a candle error, looking through context and backtrace wrappers.
    pub fn find(e: &candle_core::Error) -> Option<&NnError> {
        mosyn_elbo::find_in_candle(e)
    }

    /// [`NnError::Shape`] of `op`, as a candle error.
    pub fn shape(op: impl Into<String>, message: impl Into<String>) -> candle_core::Error {
        NnError::Shape { op: op.into(), message: message.into() }.into_candle()
    }

    /// [`NnError::Dtype`] of `op`, as a candle error.
    pub fn dtype(op: impl Into<String>, got: impl std::fmt::Debug) -> candle_core::Error {
        NnError::Dtype { op: op.into(), got: format!("{got:?}") }.into_candle()
    }
}

impl From<candle_core::Error> for NnError {
    /// The layer failure inside `e` when there is one (see [`NnError::find`]), else [`NnError::Tensor`].
    fn from(e: candle_core::Error) -> NnError {
        match NnError::find(&e) {
            Some(inner) => inner.clone(),
            None => NnError::Tensor(Arc::new(e)),
        }
    }
}

impl From<NnError> for candle_core::Error {
    fn from(e: NnError) -> candle_core::Error {
        e.into_candle()
    }
}

#[cfg(test)]
mod tests {
    use candle_core::{DType, Device, Tensor};

    use super::*;
    use crate::{Activation, BandMlp};

    /// A layer's failure comes out of candle as its variant, on one line, through a context added on the way;
    /// candle's own errors come back as `Tensor`.
    #[test]
    fn a_layer_failure_is_its_variant() {
        let store = mosyn_elbo::ParamStore::new(1);
        let mlp = BandMlp::new(2, &[3, 4, 1], Activation::Tanh, store.var_builder(DType::F64, &Device::Cpu))
            .unwrap();
        let x = Tensor::zeros((2, 5, 3), DType::U8, &Device::Cpu).unwrap();
        let e = mlp.forward_fused(&x).unwrap_err();
        let e = candle_core::Error::Context { inner: Box::new(e), context: Box::new("while decoding") };
        assert!(matches!(NnError::find(&e), Some(NnError::Dtype { .. })), "{e}");
        let e = NnError::from(e);
        assert_eq!(e.to_string(), "fused MLP: f32 or f64 only, got U8");
        let plain = candle_core::Error::Msg("plain".into());
        assert!(NnError::find(&plain).is_none());
        assert!(matches!(NnError::from(plain), NnError::Tensor(_)));
    }
}
