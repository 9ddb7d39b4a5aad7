#!/usr/bin/env python3
"""PyTorch + torchdiffeq peer of `cargo bench -p mosyn-ode`: dopri5 on the MLP field 96 -> 128 -> 128 -> 96 (ELU),
batch 64, 512 output times t = i / 100, rtol 1e-5, atol 1e-7, float32: forward, forward + backward through the
solver, and odeint_adjoint forward + backward. The weights are drawn from the same SplitMix64 stream (seed 7) as
mosyn-ode's `problems::Mlp::seeded`, and y0[b, d] = sin(0.1 b + 0.37 d), so both sides solve the same problem.

Usage: .venv/bin/python scripts/peer/ode_torchdiffeq.py [--threads 1] [--repeat 10]
"""
import argparse
import math
import time

import torch
import torchdiffeq

MASK = (1 << 64) - 1


class SplitMix:
    def __init__(self, seed):
        self.state = seed

    def next(self):
        self.state = (self.state + 0x9E3779B97F4A7C15) & MASK
        z = self.state
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
        z ^= z >> 31
        return (z >> 11) / float(1 << 53)


class Mlp(torch.nn.Module):
    def __init__(self, sizes, seed):
        super().__init__()
        rng = SplitMix(seed)
        self.ws, self.bs = torch.nn.ParameterList(), torch.nn.ParameterList()
        for fi, fo in zip(sizes[:-1], sizes[1:]):
            bound = 1 / math.sqrt(fi)
            w = [(2 * rng.next() - 1) * bound for _ in range(fi * fo)]
            b = [(2 * rng.next() - 1) * bound for _ in range(fo)]
            self.ws.append(torch.nn.Parameter(torch.tensor(w, dtype=torch.float64).reshape(fi, fo).float()))
            self.bs.append(torch.nn.Parameter(torch.tensor(b, dtype=torch.float64).float()))
        self.nfe = 0

    def forward(self, t, y):
        self.nfe += 1
        h = y
        for i, (w, b) in enumerate(zip(self.ws, self.bs)):
            h = h @ w + b
            if i + 1 < len(self.ws):
                h = torch.nn.functional.elu(h)
        return h


def median_time(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    times.sort()
    return times[len(times) // 2]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=10)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    f = Mlp([96, 128, 128, 96], 7)
    y0 = torch.tensor([[math.sin(0.1 * b + 0.37 * d) for d in range(96)] for b in range(64)], dtype=torch.float64).float()
    t = torch.arange(512, dtype=torch.float64) / 100
    g = torch.cos(torch.arange(512 * 64 * 96, dtype=torch.float32) * 1e-3).reshape(512, 64, 96)
    opts = dict(rtol=1e-5, atol=1e-7, method="dopri5")

    def forward():
        with torch.no_grad():
            return torchdiffeq.odeint(f, y0, t, **opts)

    def forward_backward():
        y = y0.clone().requires_grad_(True)
        (torchdiffeq.odeint(f, y, t, **opts) * g).sum().backward()

    def adjoint():
        y = y0.clone().requires_grad_(True)
        (torchdiffeq.odeint_adjoint(f, y, t, adjoint_params=tuple(f.parameters()), **opts) * g).sum().backward()

    f.nfe = 0
    forward()
    print(f"torchdiffeq dopri5 forward: nfe {f.nfe}")
    f.nfe = 0
    adjoint()
    print(f"torchdiffeq adjoint: nfe forward+backward {f.nfe}")
    for name, fn in [("forward (no grad)", forward), ("forward+backward", forward_backward), ("adjoint forward+backward", adjoint)]:
        fn()
        print(f"torch threads={a.threads} {name}: median {median_time(fn, a.repeat) * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
