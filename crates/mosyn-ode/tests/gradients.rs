//! Gradients: through the solver and by the adjoint method, against central finite differences (f64, rtol 1e-10),
//! against each other, and against torchdiffeq's own gradients (through `odeint` and `odeint_adjoint`).

use std::path::PathBuf;
use std::sync::Arc;

use candle_core::backprop::GradStore;
use candle_core::{DType, Device, Result, Tensor, Var};
use mosyn_ode::problems::Mlp;
use mosyn_ode::{AdjointOdeFunc, AdjointOptions, SolveOptions, odeint, odeint_adjoint};

fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/ode")
}

fn mlp() -> Mlp {
    Mlp::from_named(&Tensor::read_npz(fixtures().join("mlp_4_16_16_4.npz")).unwrap(), DType::F64).unwrap()
}

/// `loss = sum(ys * g)` by `odeint` (through the solver).
fn loss_direct(f: &Mlp, y0: &Tensor, ts: &[f64], g: &Tensor, opts: &SolveOptions) -> Result<Tensor> {
    (odeint(f, y0, ts, opts)?.ys * g)?.sum_all()
}

fn to_vec(t: &Tensor) -> Vec<f64> {
    t.flatten_all().unwrap().to_vec1::<f64>().unwrap()
}

fn rel_err(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-300);
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max) / scale
}

struct Grads {
    y0: Vec<f64>,
    params: Vec<Vec<f64>>,
}

/// The gradients of `y` and of every parameter of `f` in `grads`.
fn collect(grads: &GradStore, y: &Var, f: &Mlp) -> Grads {
    Grads {
        y0: to_vec(grads.get(y.as_tensor()).unwrap()),
        params: f.params().iter().map(|p| to_vec(grads.get(p).unwrap())).collect(),
    }
}

fn direct_grads(f: &Mlp, y0: &Tensor, ts: &[f64], g: &Tensor, opts: &SolveOptions) -> Grads {
    let y = Var::from_tensor(y0).unwrap();
    let grads = loss_direct(f, y.as_tensor(), ts, g, opts).unwrap().backward().unwrap();
    collect(&grads, &y, f)
}

fn adjoint_grads(
    f: &Mlp,
    y0: &Tensor,
    ts: &[f64],
    g: &Tensor,
    opts: &SolveOptions,
    a: &AdjointOptions,
) -> (Grads, usize, usize) {
    let y = Var::from_tensor(y0).unwrap();
    let sol = odeint_adjoint(Arc::new(f.clone()), y.as_tensor(), ts, opts, a).unwrap();
    let grads = (&sol.ys * g).unwrap().sum_all().unwrap().backward().unwrap();
    let back = sol.backward_stats().expect("the backward pass ran the adjoint solve");
    let out = collect(&grads, &y, f);
    (out, sol.stats.nfe, back.nfe)
}

fn problem() -> (Tensor, Vec<f64>, Tensor) {
    let dev = Device::Cpu;
    let y0 = Tensor::new(&[[0.3f64, -1.2, 0.8, 0.1], [1.0, 0.5, -0.4, -0.9]], &dev).unwrap();
    let ts = vec![0.0, 0.4, 1.1, 2.0];
    let g = Tensor::arange(0f64, 32.0, &dev)
        .unwrap()
        .affine(0.37, 0.0)
        .unwrap()
        .sin()
        .unwrap()
        .reshape((4, 2, 4))
        .unwrap();
    (y0, ts, g)
}

#[test]
fn both_gradients_match_central_differences() {
    let f = mlp();
    let (y0, ts, g) = problem();
    let opts = SolveOptions::dopri5(1e-10, 1e-12);
    let direct = direct_grads(&f, &y0, &ts, &g, &opts);
    let (adjoint, _, _) = adjoint_grads(&f, &y0, &ts, &g, &opts, &AdjointOptions::default());
    // An adaptive solver's result jumps by about its tolerance where a perturbation flips a step decision, and a
    // small h amplifies that into the difference quotient (a 2-point quotient with h = 1e-4 is off by 5e-5 here).
    // So: a large h = 1e-2 and the 4-point stencil, whose truncation error is O(h^4).
    let h = 1e-2;
    let quotient = |l: &dyn Fn(f64) -> f64| (8.0 * (l(h) - l(-h)) - (l(2.0 * h) - l(-2.0 * h))) / (12.0 * h);
    let loss_at =
        |f: &Mlp, y: &Tensor| loss_direct(f, y, &ts, &g, &opts).unwrap().to_scalar::<f64>().unwrap();
    // dL/dy0, every element.
    let y0v = to_vec(&y0);
    let mut fd = Vec::new();
    for i in 0..y0v.len() {
        let at = |d: f64| {
            let mut v = y0v.clone();
            v[i] += d;
            loss_at(&f, &Tensor::from_vec(v, y0.shape(), &Device::Cpu).unwrap())
        };
        fd.push(quotient(&at));
    }
    assert!(rel_err(&direct.y0, &fd) < 1e-5, "through the solver vs FD: {:e}", rel_err(&direct.y0, &fd));
    assert!(rel_err(&adjoint.y0, &fd) < 1e-5, "adjoint vs FD: {:e}", rel_err(&adjoint.y0, &fd));
    // dL/dθ for a spread of entries of every parameter.
    let vars: Vec<Var> = f.layers.iter().flat_map(|(w, b)| [w.clone(), b.clone()]).collect();
    for (k, var) in vars.iter().enumerate() {
        let base = to_vec(var.as_tensor());
        let mut fd = Vec::new();
        let picks: Vec<usize> = (0..base.len()).step_by((base.len() / 5).max(1)).collect();
        for &i in &picks {
            let shifted = |d: f64| {
                let mut v = base.clone();
                v[i] += d;
                var.set(&Tensor::from_vec(v, var.as_tensor().shape(), &Device::Cpu).unwrap()).unwrap();
                let l = loss_at(&f, &y0);
                var.set(&Tensor::from_vec(base.clone(), var.as_tensor().shape(), &Device::Cpu).unwrap())
                    .unwrap();
                l
            };
            fd.push(quotient(&shifted));
        }
        let d: Vec<f64> = picks.iter().map(|&i| direct.params[k][i]).collect();
        let a: Vec<f64> = picks.iter().map(|&i| adjoint.params[k][i]).collect();
        assert!(rel_err(&d, &fd) < 1e-5, "param {k}: through the solver vs FD {:e}", rel_err(&d, &fd));
        assert!(rel_err(&a, &fd) < 1e-5, "param {k}: adjoint vs FD {:e}", rel_err(&a, &fd));
    }
    // With each other, everywhere, and with a much tighter solve.
    let truth = direct_grads(&f, &y0, &ts, &g, &SolveOptions::dopri5(1e-13, 1e-15));
    assert!(
        rel_err(&adjoint.y0, &direct.y0) < 1e-5,
        "adjoint vs direct {:e}",
        rel_err(&adjoint.y0, &direct.y0)
    );
    assert!(rel_err(&direct.y0, &truth.y0) < 5e-6 && rel_err(&adjoint.y0, &truth.y0) < 5e-6);
    for ((a, d), t) in adjoint.params.iter().zip(&direct.params).zip(&truth.params) {
        assert!(rel_err(a, d) < 1e-5, "adjoint vs direct {:e}", rel_err(a, d));
        assert!(
            rel_err(d, t) < 5e-6 && rel_err(a, t) < 5e-6,
            "vs a 1e-13 solve: {:e} {:e}",
            rel_err(d, t),
            rel_err(a, t)
        );
    }
}

/// torch's `Mlp.parameters()` order (`w0, w1, w2, b0, b1, b2`: the weight list is registered before the bias
/// list) rearranged to ours (`w0, b0, w1, b1, ...`).
fn torch_order(g: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let n = g.len() / 2;
    (0..n).flat_map(|i| [g[i].clone(), g[n + i].clone()]).collect()
}

#[derive(serde::Deserialize)]
struct TorchGrads {
    forward_nfe: usize,
    backward_nfe: usize,
    grad_y0: Vec<f64>,
    grad_params: Vec<Vec<f64>>,
}

#[derive(serde::Deserialize)]
struct GradCase {
    name: String,
    rtol: f64,
    atol: f64,
    ts: Vec<f64>,
    shape: Vec<usize>,
    y0: Vec<f64>,
    g: Vec<f64>,
    direct: TorchGrads,
    adjoint: TorchGrads,
}

#[derive(serde::Deserialize)]
struct Reference {
    gradients: Vec<GradCase>,
}

#[test]
fn gradients_match_torchdiffeq() {
    let r: Reference =
        serde_json::from_str(&std::fs::read_to_string(fixtures().join("torchdiffeq.json")).unwrap()).unwrap();
    let f = mlp();
    for c in &r.gradients {
        let dev = Device::Cpu;
        let y0 = Tensor::from_vec(c.y0.clone(), c.shape.clone(), &dev).unwrap();
        let mut gshape = vec![c.ts.len()];
        gshape.extend(&c.shape);
        let g = Tensor::from_vec(c.g.clone(), gshape, &dev).unwrap();
        let opts = SolveOptions::dopri5(c.rtol, c.atol);
        // torchdiffeq's first step size is a differentiable function of y0 (its initial-step selection runs
        // with autograd on; later steps are chosen under no_grad), so its gradient carries that one extra term;
        // ours treats every step size as a constant. The difference is of the order of the tolerance.
        let d = direct_grads(&f, &y0, &c.ts, &g, &opts);
        let tol = 20.0 * c.rtol;
        assert!(
            rel_err(&d.y0, &c.direct.grad_y0) < tol,
            "{}: direct dL/dy0 {:e}",
            c.name,
            rel_err(&d.y0, &c.direct.grad_y0)
        );
        for (ours, theirs) in d.params.iter().zip(&torch_order(&c.direct.grad_params)) {
            assert!(rel_err(ours, theirs) < tol, "{}: direct dL/dθ {:e}", c.name, rel_err(ours, theirs));
        }
        let (a, fwd, bwd) = adjoint_grads(&f, &y0, &c.ts, &g, &opts, &AdjointOptions::default());
        assert_eq!(
            (fwd, bwd),
            (c.adjoint.forward_nfe, c.adjoint.backward_nfe),
            "{}: adjoint NFE forward/backward",
            c.name
        );
        assert_eq!(fwd, c.direct.forward_nfe);
        assert!(
            rel_err(&a.y0, &c.adjoint.grad_y0) < 1e-6,
            "{}: adjoint dL/dy0 {:e}",
            c.name,
            rel_err(&a.y0, &c.adjoint.grad_y0)
        );
        for (ours, theirs) in a.params.iter().zip(&torch_order(&c.adjoint.grad_params)) {
            assert!(rel_err(ours, theirs) < 1e-6, "{}: adjoint dL/dθ {:e}", c.name, rel_err(ours, theirs));
        }
    }
}

#[test]
fn seminorm_takes_fewer_steps_and_agrees() {
    let f = mlp();
    let (y0, ts, g) = problem();
    let opts = SolveOptions::dopri5(1e-7, 1e-9);
    let (full, _, nfe_full) = adjoint_grads(&f, &y0, &ts, &g, &opts, &AdjointOptions::default());
    let (semi, _, nfe_semi) = adjoint_grads(
        &f,
        &y0,
        &ts,
        &g,
        &opts,
        &AdjointOptions { seminorm: true, ..AdjointOptions::default() },
    );
    let truth = direct_grads(&f, &y0, &ts, &g, &SolveOptions::dopri5(1e-13, 1e-15));
    assert!(nfe_semi < nfe_full, "seminorm {nfe_semi} vs {nfe_full}");
    // Leaving the parameter adjoints out of the error control costs accuracy in them (here 2e-5 to 6e-5 against
    // 1e-6 to 6e-6 relative at rtol 1e-7), for 45% fewer evaluations.
    assert!(rel_err(&semi.y0, &truth.y0) < 1e-4 && rel_err(&full.y0, &truth.y0) < 1e-5);
    for ((s, fl), t) in semi.params.iter().zip(&full.params).zip(&truth.params) {
        assert!(rel_err(s, t) < 2e-4 && rel_err(fl, t) < 2e-5, "{:e} {:e}", rel_err(s, t), rel_err(fl, t));
    }
}
