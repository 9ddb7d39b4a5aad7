//! The adjoint method (Chen et al. 2018, as torchdiffeq's `odeint_adjoint`): gradients with memory that does not
//! grow with the number of steps. The forward solve keeps no graph; the backward pass solves the augmented system
//! `[y, a, a_θ]' = [f, -aᵀ ∂f/∂y, -aᵀ ∂f/∂θ]` backwards between consecutive output times, adding `dL/dy(t_i)`
//! at each, with vector-Jacobian products from candle's autograd.

use std::sync::{Arc, Mutex};

use candle_core::{CpuStorage, CustomOp1, Layout, Result, Shape, Storage, Tensor, Var};

use crate::error::OdeError;
use crate::func::{AdjointOdeFunc, OdeFunc};
use crate::norm::Norm;
use crate::odeint::solve_states;
use crate::options::{Method, SolveOptions, SolveStats};

/// How the backward (adjoint) solve runs; `None` fields take the forward solve's value.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct AdjointOptions {
    /// Relative tolerance of the backward solve.
    pub rtol: Option<f64>,
    /// Absolute tolerance of the backward solve.
    pub atol: Option<f64>,
    /// Method of the backward solve.
    pub method: Option<Method>,
    /// Leave the parameter adjoints out of the error norm (Kidger et al. 2021's seminorm: fewer steps, the
    /// parameter gradients are integrated on the steps the state and its adjoint need).
    pub seminorm: bool,
}

/// The gradients an adjoint solve found.
#[derive(Debug, Clone)]
pub struct AdjointGrads {
    /// `dL/dy0`, shaped like `y0`.
    pub y0: Tensor,
    /// `dL/dθ` for each of `f.params()`, in order, shaped like the parameter.
    pub params: Vec<Tensor>,
    /// Work done by the backward solves.
    pub stats: SolveStats,
}

/// The augmented dynamics of the backward solve, over one flat state `[y, a, a_θ...]`.
struct Augmented<'a> {
    f: &'a dyn AdjointOdeFunc,
    params: Vec<Tensor>,
    shape: Shape,
    n: usize,
}

impl OdeFunc for Augmented<'_> {
    fn eval(&self, t: f64, state: &Tensor) -> Result<Tensor> {
        let y = state.narrow(0, 0, self.n)?.reshape(self.shape.clone())?;
        let a = state.narrow(0, self.n, self.n)?.reshape(self.shape.clone())?;
        let yv = Var::from_tensor(&y)?;
        let fy = self.f.eval(t, yv.as_tensor())?;
        // vjp with -a: d/dt a = -aᵀ ∂f/∂y, d/dt a_θ = -aᵀ ∂f/∂θ.
        let grads = (&fy * a.neg()?)?.sum_all()?.backward()?;
        let mut parts = vec![fy.detach().flatten_all()?];
        // Gradients from candle's backward carry a graph of their own (they are computed with tracked ops on
        // the parameters): detach them, or every later evaluation would walk all earlier ones.
        let grad_or_zero = |v: &Tensor| -> Result<Tensor> {
            match grads.get(v) {
                Some(g) => g.detach().flatten_all(),
                None => v.zeros_like()?.flatten_all(),
            }
        };
        parts.push(grad_or_zero(yv.as_tensor())?);
        for p in &self.params {
            parts.push(grad_or_zero(p)?);
        }
        Tensor::cat(&parts, 0)
    }
}

/// The backward pass on its own: given the forward solution `ys` (`(N, ..y0.dims())`) at times `ts` and the
/// loss gradient `grad_ys` of the same shape, returns `dL/dy0` and `dL/dθ` for `f.params()`.
pub fn adjoint_backward(
    f: &dyn AdjointOdeFunc,
    ys: &Tensor,
    ts: &[f64],
    grad_ys: &Tensor,
    opts: &SolveOptions,
    adjoint: &AdjointOptions,
) -> std::result::Result<AdjointGrads, OdeError> {
    if ys.dims() != grad_ys.dims() || ys.dim(0)? != ts.len() || ts.is_empty() {
        return Err(OdeError::InvalidOptions(format!(
            "adjoint: ys {:?}, grad_ys {:?} and {} times do not match",
            ys.dims(),
            grad_ys.dims(),
            ts.len()
        )));
    }
    let params = f.params();
    let shape = Shape::from_dims(&ys.dims()[1..]);
    let n = shape.elem_count();
    let sizes: Vec<usize> = params.iter().map(Tensor::elem_count).collect();
    let mut groups = vec![(0, n), (n, n)];
    if !adjoint.seminorm {
        let mut at = 2 * n;
        for &s in &sizes {
            groups.push((at, s));
            at += s;
        }
    }
    let norm = Norm::Groups(groups);
    let back = SolveOptions {
        method: adjoint.method.unwrap_or(opts.method),
        rtol: adjoint.rtol.unwrap_or(opts.rtol),
        atol: adjoint.atol.unwrap_or(opts.atol),
        ..opts.clone()
    };
    let aug = Augmented { f, params: params.clone(), shape: shape.clone(), n };
    let last = ts.len() - 1;
    let mut a = grad_ys.get(last)?.detach();
    let mut a_params: Vec<Tensor> = params.iter().map(Tensor::zeros_like).collect::<Result<_>>()?;
    let mut stats = SolveStats::default();
    for i in (1..=last).rev() {
        let mut parts = vec![ys.get(i)?.detach().flatten_all()?, a.flatten_all()?];
        parts.extend(a_params.iter().map(|p| p.flatten_all()).collect::<Result<Vec<_>>>()?);
        let state = Tensor::cat(&parts, 0)?;
        let (states, s) = solve_states(&aug, &state, &[ts[i], ts[i - 1]], &back, &norm)?;
        stats.nfe += s.nfe;
        stats.accepted += s.accepted;
        stats.rejected += s.rejected;
        let end = &states[1];
        a = (end.narrow(0, n, n)?.reshape(shape.clone())? + grad_ys.get(i - 1)?.detach())?;
        let mut at = 2 * n;
        for (k, &size) in sizes.iter().enumerate() {
            a_params[k] = end.narrow(0, at, size)?.reshape(params[k].shape())?;
            at += size;
        }
    }
    Ok(AdjointGrads { y0: a, params: a_params, stats })
}

/// The result of [`odeint_adjoint`].
pub struct AdjointSolution {
    /// `(ts.len(), ..y0.dims())`, connected in candle's graph to `y0` and to every parameter of the field:
    /// `loss.backward()` runs the adjoint solve and delivers `dL/dy0` and `dL/dθ` like any other op.
    pub ys: Tensor,
    /// Work done by the forward solve.
    pub stats: SolveStats,
    found: Arc<Mutex<Option<SolveStats>>>,
}

impl std::fmt::Debug for AdjointSolution {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AdjointSolution")
            .field("ys", &self.ys.shape())
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

impl AdjointSolution {
    /// The work of the backward (adjoint) solve, once a backward pass has reached this solution; `None` before.
    pub fn backward_stats(&self) -> Option<SolveStats> {
        self.found.lock().ok().and_then(|g| *g)
    }
}

/// The custom op that stands for the solve in candle's graph: its input is `y0` and every parameter, flattened
/// and joined; its output the forward solution.
struct AdjointOp<F> {
    f: Arc<F>,
    ys: Tensor,
    ts: Vec<f64>,
    opts: SolveOptions,
    adjoint: AdjointOptions,
    found: Arc<Mutex<Option<SolveStats>>>,
}

impl<F: AdjointOdeFunc + Send + Sync + 'static> CustomOp1 for AdjointOp<F> {
    fn name(&self) -> &'static str {
        "odeint-adjoint"
    }

    fn cpu_fwd(&self, _storage: &CpuStorage, _layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let ys = self.ys.contiguous()?;
        let (storage, layout) = ys.storage_and_layout();
        match &*storage {
            Storage::Cpu(cpu) if layout.start_offset() == 0 => Ok((cpu.clone(), ys.shape().clone())),
            _ => Err(candle_core::Error::Msg("odeint_adjoint runs on the CPU".into())),
        }
    }

    fn bwd(&self, arg: &Tensor, _res: &Tensor, grad_res: &Tensor) -> Result<Option<Tensor>> {
        let g = adjoint_backward(self.f.as_ref(), &self.ys, &self.ts, grad_res, &self.opts, &self.adjoint)?;
        if let Ok(mut slot) = self.found.lock() {
            *slot = Some(g.stats);
        }
        // The gradient of the op's input: `dL/dy0`, then each parameter's, in the order they were packed.
        let mut parts = vec![g.y0.flatten_all()?];
        parts.extend(g.params.iter().map(Tensor::flatten_all).collect::<Result<Vec<_>>>()?);
        let packed = Tensor::cat(&parts, 0)?;
        debug_assert_eq!(packed.elem_count(), arg.elem_count());
        Ok(Some(packed))
    }
}

/// A field whose evaluations are detached, so that the forward solve of the adjoint method keeps no graph.
struct Detached<'a, F>(&'a F);

impl<F: OdeFunc> OdeFunc for Detached<'_, F> {
    fn eval(&self, t: f64, y: &Tensor) -> Result<Tensor> {
        Ok(self.0.eval(t, y)?.detach())
    }
}

/// Like [`crate::odeint`], with gradients by the adjoint method: the forward solve keeps no graph (memory does
/// not grow with the number of steps), and `loss.backward()` solves the adjoint system backwards, giving `dL/dy0`
/// to whatever computed `y0` and `dL/dθ` to each of `f.params()`: the op's input is `y0` and the parameters,
/// flattened and joined, so candle routes both as it routes any op's input gradients.
///
/// ```
/// use std::sync::Arc;
/// use mosyn_ode::candle_core::{Device, Result, Tensor, Var};
/// use mosyn_ode::{AdjointOdeFunc, AdjointOptions, OdeFunc, SolveOptions, odeint_adjoint};
///
/// /// y' = -k y: y(1) = y0 e^-k, so d y(1) / dk = -y0 e^-k.
/// struct Decay(Var);
/// impl OdeFunc for Decay {
///     fn eval(&self, _t: f64, y: &Tensor) -> Result<Tensor> {
///         y.broadcast_mul(self.0.as_tensor())?.neg()
///     }
/// }
/// impl AdjointOdeFunc for Decay {
///     fn params(&self) -> Vec<Tensor> {
///         vec![self.0.as_tensor().clone()]
///     }
/// }
///
/// let k = Var::new(&[0.5f64], &Device::Cpu)?;
/// let y0 = Tensor::new(&[2.0f64], &Device::Cpu)?;
/// let f = Arc::new(Decay(k.clone()));
/// let sol = odeint_adjoint(f, &y0, &[0.0, 1.0], &SolveOptions::dopri5(1e-10, 1e-12), &AdjointOptions::default())?;
/// let grads = sol.ys.get(1)?.sum_all()?.backward()?; // loss.backward() alone, as for any op
/// let dk = grads.get(k.as_tensor()).unwrap().to_vec1::<f64>()?[0];
/// assert!((dk - (-2.0 * (-0.5f64).exp())).abs() < 1e-7, "{dk}");
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn odeint_adjoint<F: AdjointOdeFunc + Send + Sync + 'static>(
    f: Arc<F>,
    y0: &Tensor,
    ts: &[f64],
    opts: &SolveOptions,
    adjoint: &AdjointOptions,
) -> std::result::Result<AdjointSolution, OdeError> {
    let (ys, stats) = solve_states(&Detached(f.as_ref()), &y0.detach(), ts, opts, &Norm::Rms)?;
    let ys = Tensor::stack(&ys, 0)?;
    let found = Arc::new(Mutex::new(None));
    let params = f.params();
    if let Some(p) = params.iter().find(|p| p.dtype() != y0.dtype()) {
        return Err(OdeError::InvalidOptions(format!(
            "adjoint: a parameter is {:?}, the state {:?}",
            p.dtype(),
            y0.dtype()
        )));
    }
    let mut parts = vec![y0.flatten_all()?];
    parts.extend(params.iter().map(Tensor::flatten_all).collect::<Result<Vec<_>>>()?);
    let packed = Tensor::cat(&parts, 0)?;
    let op = AdjointOp {
        f,
        ys,
        ts: ts.to_vec(),
        opts: opts.clone(),
        adjoint: adjoint.clone(),
        found: found.clone(),
    };
    // The op must be tracked even when nothing it reads is (a constant y0, a field without parameters), or
    // backward would never reach it.
    let anchor = if packed.track_op() { packed } else { Var::from_tensor(&packed)?.as_tensor().clone() };
    let ys = anchor.apply_op1(op)?;
    Ok(AdjointSolution { ys, stats, found })
}
