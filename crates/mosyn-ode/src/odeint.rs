//! `odeint`: the public entry point (torchdiffeq's `odeint`), differentiable through every step.

use candle_core::{DType, Result, Tensor};

use crate::dopri5::solve_dopri5;
use crate::error::OdeError;
use crate::fixed::solve_fixed;
use crate::func::OdeFunc;
use crate::norm::Norm;
use crate::options::{Method, Solution, SolveOptions, SolveStats};
use crate::system::System;
use crate::tableau;

/// The direction of `ts` (+1 increasing, -1 decreasing) after checking it is strictly monotonic and finite.
pub(crate) fn direction(ts: &[f64]) -> Result<f64> {
    let bad = |m: String| Err(OdeError::InvalidTimes(m).into_candle());
    if ts.is_empty() {
        return bad("no output times".into());
    }
    if let Some(t) = ts.iter().find(|t| !t.is_finite()) {
        return bad(format!("output time {t} is not finite"));
    }
    if ts.len() == 1 {
        return Ok(1.0);
    }
    let dir = if ts[1] > ts[0] { 1.0 } else { -1.0 };
    if let Some(i) = (1..ts.len()).find(|&i| dir * (ts[i] - ts[i - 1]) <= 0.0) {
        return bad(format!(
            "output times must be strictly increasing or strictly decreasing: ts[{}] = {}, ts[{i}] = {}",
            i - 1,
            ts[i - 1],
            ts[i]
        ));
    }
    Ok(dir)
}

/// The solver core shared by [`odeint`] and the adjoint: states at every output time, in order.
pub(crate) fn solve_states(
    f: &dyn OdeFunc,
    y0: &Tensor,
    ts: &[f64],
    opts: &SolveOptions,
    norm: &Norm,
) -> Result<(Vec<Tensor>, SolveStats)> {
    opts.validate().map_err(OdeError::into_candle)?;
    if !matches!(y0.dtype(), DType::F32 | DType::F64) {
        return Err(OdeError::InvalidOptions(format!("the state must be f32 or f64, not {:?}", y0.dtype()))
            .into_candle());
    }
    let dir = direction(ts)?;
    if ts.len() == 1 {
        return Ok((vec![y0.clone()], SolveStats::default()));
    }
    let s: Vec<f64> = ts.iter().map(|t| dir * t).collect();
    let sys = System::new(f, dir, y0.dtype());
    let tab = match opts.method {
        Method::Dopri5 => return solve_dopri5(&sys, y0, &s, opts, norm),
        Method::Euler => &tableau::EULER,
        Method::Midpoint => &tableau::MIDPOINT,
        Method::Rk4 => &tableau::RK4,
    };
    let (ys, steps) = solve_fixed(&sys, tab, y0, &s, opts)?;
    Ok((ys, SolveStats { nfe: sys.nfe(), accepted: steps, rejected: 0 }))
}

/// Solves `dy/dt = f(t, y)` from `y(ts[0]) = y0` and returns `y` at every time in `ts`, stacked:
/// `ys` has shape `(ts.len(), ..y0.dims())` and `ys[0] == y0`.
///
/// `ts` must be strictly increasing, or strictly decreasing to integrate backwards. `y0` may have any shape and
/// dtype f32 or f64 (kept). Every operation on the state is a candle op, so `loss.backward()` reaches `y0` and
/// every `Var` that `f` uses (discretise-then-optimise); see [`crate::odeint_adjoint`] for O(1)-memory gradients.
///
/// Errors: `InvalidTimes`, `InvalidOptions`, `StepSizeTooSmall { t, dt }`, `MaxStepsExceeded { t, steps }`,
/// `NonFinite { t }`, and `Tensor` for a failure of the field or of the state's arithmetic.
pub fn odeint(
    f: &dyn OdeFunc,
    y0: &Tensor,
    ts: &[f64],
    opts: &SolveOptions,
) -> std::result::Result<Solution, OdeError> {
    let (ys, stats) = solve_states(f, y0, ts, opts, &Norm::Rms)?;
    Ok(Solution { ys: Tensor::stack(&ys, 0)?, stats })
}
