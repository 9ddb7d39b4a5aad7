//! Solver choice, tolerances and limits; what a solve returns.

use candle_core::Tensor;

use crate::error::OdeError;

/// Integration method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Method {
    /// Forward Euler (order 1, fixed step).
    Euler,
    /// Explicit midpoint (order 2, fixed step).
    Midpoint,
    /// Classic Runge–Kutta (order 4, weights 1/6, 1/3, 1/3, 1/6; fixed step).
    Rk4,
    /// Dormand–Prince 5(4), adaptive, with torchdiffeq's step control and dense output.
    #[default]
    Dopri5,
}

impl Method {
    /// The order of accuracy.
    pub fn order(self) -> usize {
        match self {
            Method::Euler => 1,
            Method::Midpoint => 2,
            Method::Rk4 => 4,
            Method::Dopri5 => 5,
        }
    }

    /// True for the fixed-step methods.
    pub fn is_fixed_step(self) -> bool {
        self != Method::Dopri5
    }
}

impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "euler" => Ok(Method::Euler),
            "midpoint" => Ok(Method::Midpoint),
            "rk4" => Ok(Method::Rk4),
            "dopri5" => Ok(Method::Dopri5),
            _ => Err(format!("unknown ODE method '{s}': expected euler, midpoint, rk4 or dopri5")),
        }
    }
}

/// How to solve.
#[derive(Debug, Clone, PartialEq)]
pub struct SolveOptions {
    /// The method.
    pub method: Method,
    /// Relative tolerance (dopri5).
    pub rtol: f64,
    /// Absolute tolerance (dopri5).
    pub atol: f64,
    /// Fixed-step methods: the grid step (outputs by linear interpolation); `None` steps from output time to
    /// output time. Dopri5: the first step (instead of Hairer's selection).
    pub step_size: Option<f64>,
    /// The most step attempts (accepted + rejected) in one solve.
    pub max_steps: usize,
    /// Dopri5: a step the controller wants below this fails with `StepSizeTooSmall` (`None`: only a step that no
    /// longer moves `t` fails).
    pub min_step: Option<f64>,
    /// Dopri5: the largest step.
    pub max_step: Option<f64>,
    /// Dopri5 step control: safety factor, largest growth and largest shrink per step.
    pub safety: f64,
    /// See `safety`.
    pub ifactor: f64,
    /// See `safety`.
    pub dfactor: f64,
}

impl Default for SolveOptions {
    /// Dopri5 with torchdiffeq's defaults: rtol 1e-7, atol 1e-9, safety 0.9, growth at most 10x, shrink at most 5x.
    fn default() -> Self {
        SolveOptions {
            method: Method::Dopri5,
            rtol: 1e-7,
            atol: 1e-9,
            step_size: None,
            max_steps: 100_000,
            min_step: None,
            max_step: None,
            safety: 0.9,
            ifactor: 10.0,
            dfactor: 0.2,
        }
    }
}

impl SolveOptions {
    /// Options for `method` with the default tolerances.
    pub fn method(method: Method) -> Self {
        SolveOptions { method, ..SolveOptions::default() }
    }

    /// Dopri5 with these tolerances.
    pub fn dopri5(rtol: f64, atol: f64) -> Self {
        SolveOptions { rtol, atol, ..SolveOptions::default() }
    }

    /// A fixed-step method on a grid of `step`.
    pub fn fixed(method: Method, step: f64) -> Self {
        SolveOptions { method, step_size: Some(step), ..SolveOptions::default() }
    }

    /// Checks the options before a solve.
    pub fn validate(&self) -> Result<(), OdeError> {
        let bad = |m: String| Err(OdeError::InvalidOptions(m));
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !(self.rtol.is_finite() && self.rtol >= 0.0 && self.atol.is_finite() && self.atol >= 0.0) {
            return bad(format!("rtol ({}) and atol ({}) must be finite and >= 0", self.rtol, self.atol));
        }
        if self.method == Method::Dopri5 && self.rtol == 0.0 && self.atol == 0.0 {
            return bad("rtol and atol cannot both be 0".into());
        }
        if let Some(h) = self.step_size
            && !positive(h)
        {
            return bad(format!("step_size must be positive, got {h}"));
        }
        for (name, v) in [("min_step", self.min_step), ("max_step", self.max_step)] {
            if let Some(v) = v
                && !positive(v)
            {
                return bad(format!("{name} must be positive, got {v}"));
            }
        }
        if let (Some(lo), Some(hi)) = (self.min_step, self.max_step)
            && lo > hi
        {
            return bad(format!("min_step {lo} > max_step {hi}"));
        }
        if self.max_steps == 0 {
            return bad("max_steps must be at least 1".into());
        }
        if !(positive(self.safety)
            && self.safety <= 1.0
            && self.ifactor >= 1.0
            && positive(self.dfactor)
            && self.dfactor <= 1.0)
        {
            return bad("need 0 < safety <= 1, ifactor >= 1, 0 < dfactor <= 1".into());
        }
        Ok(())
    }
}

/// Work done by a solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SolveStats {
    /// Evaluations of `f`.
    pub nfe: usize,
    /// Accepted steps.
    pub accepted: usize,
    /// Rejected steps (dopri5).
    pub rejected: usize,
}

/// The result of [`crate::odeint`].
#[derive(Debug, Clone)]
pub struct Solution {
    /// The state at every output time: `(ts.len(), ..y0.dims())`, `ys[0] == y0`.
    pub ys: Tensor,
    /// Work done.
    pub stats: SolveStats,
}
