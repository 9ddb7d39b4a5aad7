//! The vector field as the solvers see it: in "solver time" `s = direction * t`, which always increases, with
//! evaluations counted and checked.

use std::cell::Cell;

use candle_core::{DType, Result, Tensor};

use crate::error::OdeError;
use crate::func::OdeFunc;

/// `g(s, y) = direction * f(direction * s, y)`.
pub(crate) struct System<'a> {
    f: &'a dyn OdeFunc,
    /// +1 forward in time, -1 backward.
    pub direction: f64,
    dtype: DType,
    nfe: Cell<usize>,
}

impl<'a> System<'a> {
    pub(crate) fn new(f: &'a dyn OdeFunc, direction: f64, dtype: DType) -> Self {
        System { f, direction, dtype, nfe: Cell::new(0) }
    }

    /// Evaluations so far.
    pub(crate) fn nfe(&self) -> usize {
        self.nfe.get()
    }

    /// The real time of solver time `s`.
    pub(crate) fn time(&self, s: f64) -> f64 {
        self.direction * s
    }

    /// `g(s, y)`. `just_before` evaluates at the float just below `s` (torchdiffeq does this for stages at the
    /// step's end, in case `f` is discontinuous there). As in torchdiffeq, time is rounded to the state's
    /// precision (f32 states see f32 times).
    pub(crate) fn eval(&self, s: f64, y: &Tensor, just_before: bool) -> Result<Tensor> {
        self.nfe.set(self.nfe.get() + 1);
        let s = if self.dtype == DType::F32 {
            #[allow(clippy::cast_possible_truncation)]
            let r = s as f32;
            f64::from(if just_before { r.next_down() } else { r })
        } else if just_before {
            s.next_down()
        } else {
            s
        };
        let d = self.f.eval(self.direction * s, y)?;
        if d.shape() != y.shape() || d.dtype() != y.dtype() {
            return Err(OdeError::InvalidOptions(format!(
                "f(t, y) returned {:?} {:?} for a state of {:?} {:?}: dy/dt must have the state's shape and dtype",
                d.dims(),
                d.dtype(),
                y.dims(),
                y.dtype()
            ))
            .into_candle());
        }
        if self.direction < 0.0 { d.neg() } else { Ok(d) }
    }
}
