#!/usr/bin/env python3
"""Reference solutions from torchdiffeq for mosyn-ode's tests (fixtures/ode/).

Runs torchdiffeq's odeint (dopri5, euler, midpoint) and odeint_adjoint on problems both sides can rebuild:
exponential decay, a damped rotation, y' = cos(t) y, and a 4 -> 16 -> 16 -> 4 ELU MLP whose weights are written to
fixtures/ode/mlp_4_16_16_4.npz (w_i: (in, out), b_i: (out,)). For every case it stores y0, ts, tolerances, the
solution at every output time and the number of function evaluations; for the MLP also the gradients of
loss = sum(ys * G) (G stored too) with respect to y0 and every weight, through the solver and by the adjoint
method, with the backward pass's evaluations.

Usage: .venv/bin/python scripts/torchdiffeq_reference.py   (needs torch and torchdiffeq from PyPI)
"""
import json
from pathlib import Path

import numpy as np
import torch
import torchdiffeq

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "fixtures" / "ode"
torch.set_num_threads(1)


class Counted(torch.nn.Module):
    def __init__(self, f):
        super().__init__()
        self.f = f
        self.nfe = 0

    def forward(self, t, y):
        self.nfe += 1
        return self.f(t, y)


class Decay(torch.nn.Module):
    def __init__(self, rates):
        super().__init__()
        self.rates = rates

    def forward(self, t, y):
        return -(y * self.rates)


class Rotation(torch.nn.Module):
    def __init__(self, alpha, omega):
        super().__init__()
        self.a = torch.tensor([[-alpha, -omega], [omega, -alpha]], dtype=torch.float64)

    def forward(self, t, y):
        return y @ self.a.T.to(y.dtype)


class Cos(torch.nn.Module):
    def forward(self, t, y):
        return torch.cos(t) * y


class Mlp(torch.nn.Module):
    def __init__(self, weights, dtype):
        super().__init__()
        self.w = torch.nn.ParameterList([torch.nn.Parameter(torch.tensor(w, dtype=dtype)) for w in weights[0::2]])
        self.b = torch.nn.ParameterList([torch.nn.Parameter(torch.tensor(b, dtype=dtype)) for b in weights[1::2]])

    def forward(self, t, y):
        h = y
        for i, (w, b) in enumerate(zip(self.w, self.b)):
            h = h @ w + b
            if i + 1 < len(self.w):
                h = torch.nn.functional.elu(h)
        return h


def solve(f, y0, ts, method, rtol, atol, options=None):
    c = Counted(f)
    t = torch.tensor(ts, dtype=torch.float64)
    with torch.no_grad():
        ys = torchdiffeq.odeint(c, y0, t, rtol=rtol, atol=atol, method=method, options=options)
    return ys, c.nfe


def case(name, f, y0, ts, method="dopri5", rtol=1e-7, atol=1e-9, options=None, problem=None):
    ys, nfe = solve(f, y0, ts, method, rtol, atol, options)
    return {
        "name": name, "problem": problem, "method": method, "rtol": rtol, "atol": atol,
        "step_size": (options or {}).get("step_size"), "dtype": str(y0.dtype).replace("torch.", ""),
        "shape": list(y0.shape), "y0": y0.double().flatten().tolist(), "ts": list(ts),
        "ys": ys.double().flatten().tolist(), "nfe": nfe,
    }


def gradient_case(name, mlp, y0, ts, rtol, atol, seed):
    g = torch.tensor(np.random.RandomState(seed).randn(len(ts), *y0.shape), dtype=y0.dtype)
    out = {"name": name, "rtol": rtol, "atol": atol, "ts": list(ts), "shape": list(y0.shape),
           "y0": y0.double().flatten().tolist(), "g": g.double().flatten().tolist()}
    t = torch.tensor(ts, dtype=torch.float64)
    for mode in ["direct", "adjoint"]:
        c = Counted(mlp)
        y = y0.clone().requires_grad_(True)
        for p in mlp.parameters():
            p.grad = None
        if mode == "direct":
            ys = torchdiffeq.odeint(c, y, t, rtol=rtol, atol=atol, method="dopri5")
        else:
            ys = torchdiffeq.odeint_adjoint(c, y, t, rtol=rtol, atol=atol, method="dopri5",
                                            adjoint_params=tuple(mlp.parameters()))
        forward_nfe = c.nfe
        loss = (ys * g).sum()
        loss.backward()
        out[mode] = {
            "loss": loss.item(), "forward_nfe": forward_nfe, "backward_nfe": c.nfe - forward_nfe,
            "grad_y0": y.grad.double().flatten().tolist(),
            "grad_params": [p.grad.double().flatten().tolist() for p in mlp.parameters()],
        }
    return out


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    rng = np.random.RandomState(20261212)
    sizes = [4, 16, 16, 4]
    weights = []
    for fi, fo in zip(sizes[:-1], sizes[1:]):
        bound = 1 / np.sqrt(fi)
        weights.append(rng.uniform(-bound, bound, (fi, fo)))
        weights.append(rng.uniform(-bound, bound, (fo,)))
    np.savez(OUT / "mlp_4_16_16_4.npz", **{**{f"w{i}": weights[2 * i] for i in range(3)},
                                           **{f"b{i}": weights[2 * i + 1] for i in range(3)}})
    f64 = torch.float64
    cases = []
    rates = torch.tensor([0.5, 1.0, 3.0], dtype=f64)
    y_decay = torch.tensor([[1.0, 2.0, -1.0], [0.5, 0.5, 0.5]], dtype=f64)
    for rtol, atol in [(1e-7, 1e-9), (1e-4, 1e-6)]:
        cases.append(case(f"decay rtol={rtol}", Decay(rates), y_decay, [0.0, 0.3, 1.0, 2.5, 5.0], rtol=rtol, atol=atol,
                          problem={"kind": "decay", "rates": rates.tolist()}))
    y_rot = torch.tensor([[1.0, 0.0], [0.3, -0.7], [-2.0, 0.5]], dtype=f64)
    for rtol, atol in [(1e-7, 1e-9), (1e-5, 1e-7)]:
        cases.append(case(f"rotation rtol={rtol}", Rotation(0.1, 2.0), y_rot, [0.0, 0.5, 1.0, 3.0, 10.0], rtol=rtol,
                          atol=atol, problem={"kind": "rotation", "alpha": 0.1, "omega": 2.0}))
    y_cos = torch.tensor([1.0, -0.5, 2.0], dtype=f64)
    cases.append(case("cos forward", Cos(), y_cos, [0.0, 1.0, 2.0, 4.0, 8.0], problem={"kind": "cos"}))
    cases.append(case("cos backward", Cos(), y_cos, [4.0, 2.0, 0.5, -1.0], rtol=1e-6, atol=1e-8, problem={"kind": "cos"}))
    y_mlp = torch.tensor(rng.randn(8, 4), dtype=f64)
    ts_mlp = [i / 10 for i in range(21)]
    mlp_problem = {"kind": "mlp", "weights": "mlp_4_16_16_4.npz"}
    for rtol, atol in [(1e-7, 1e-9), (1e-5, 1e-7), (1e-3, 1e-5)]:
        cases.append(case(f"mlp f64 rtol={rtol}", Mlp(weights, f64), y_mlp, ts_mlp, rtol=rtol, atol=atol, problem=mlp_problem))
    cases.append(case("mlp f32 rtol=1e-5", Mlp(weights, torch.float32), y_mlp.float(), ts_mlp, rtol=1e-5, atol=1e-7,
                      problem=mlp_problem))
    cases.append(case("mlp f64 backward", Mlp(weights, f64), y_mlp, ts_mlp[::-1], rtol=1e-6, atol=1e-8, problem=mlp_problem))
    for method in ["euler", "midpoint"]:
        cases.append(case(f"mlp {method} grid", Mlp(weights, f64), y_mlp, ts_mlp, method=method, problem=mlp_problem))
        cases.append(case(f"mlp {method} step 0.03", Mlp(weights, f64), y_mlp, ts_mlp, method=method,
                          options={"step_size": 0.03}, problem=mlp_problem))
    grads = [gradient_case("mlp gradients rtol=1e-7", Mlp(weights, f64), y_mlp, [0.0, 0.5, 1.0, 1.5, 2.0], 1e-7, 1e-9, 5),
             gradient_case("mlp gradients rtol=1e-5", Mlp(weights, f64), y_mlp, ts_mlp, 1e-5, 1e-7, 6)]
    meta = {"torch": torch.__version__, "torchdiffeq": torchdiffeq.__version__}
    (OUT / "torchdiffeq.json").write_text(json.dumps({"meta": meta, "cases": cases, "gradients": grads}) + "\n")
    print(f"fixtures/ode/torchdiffeq.json: {len(cases)} solves, {len(grads)} gradient cases ({meta})")
    for c in cases:
        print(f"  {c['name']:<28} nfe {c['nfe']}")
    for g in grads:
        print(f"  {g['name']:<28} direct fwd/bwd nfe {g['direct']['forward_nfe']}/{g['direct']['backward_nfe']}, "
              f"adjoint {g['adjoint']['forward_nfe']}/{g['adjoint']['backward_nfe']}")


if __name__ == "__main__":
    main()
