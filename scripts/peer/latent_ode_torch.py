#!/usr/bin/env python3
"""PyTorch + torchdiffeq peer of `cargo bench -p mosyn-latent-ode`: one training step (band ELBO forward +
backward) of the banded latent ODE at mosyn's `paper` and `small` presets, written the way a PyTorch user would:
one nn.GRU per band (PyTorch's fused CPU kernel) over the band reversed in time, batched per-band linear layers
(baddbmm) for the posterior, the block-diagonal dynamics (fixed oscillator blocks + an MLP, tanh, with the
field's component along z removed: the norm-preserving flow both presets use) and the decoders, learned per-band
output variances, torchdiffeq.odeint. Sizes per band:
- paper: GRU 128, latent 96, field 96 -> 128 -> 96, decoder 96 -> 128 -> D;
- small: GRU 64, latent 16, field 16 -> 64 -> 64 -> 16, decoder 16 -> 64 -> D.
Same batch as the Rust side: it reads `target/bench/latent_ode_batch_k{1,3}.npy` (+ .json), which the Rust
bench writes, so run that first.

Usage: .venv/bin/python scripts/peer/latent_ode_torch.py [--threads 1] [--repeat 10] [--presets paper,small]
    [--bands 1,3]
"""
import argparse
import json
import math
import pathlib
import sys
import time

import numpy as np
import torch
import torchdiffeq

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from torch_layers import BandLinear, BandMlp  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]


def oscillators(k, l, lo, hi):
    r = torch.zeros(l, l)
    pairs = l // 2
    for p in range(pairs):
        f = lo * (hi / lo) ** (p / (pairs - 1))
        w = 2 * math.pi * f
        r[2 * p, 2 * p + 1] = w
        r[2 * p + 1, 2 * p] = -w
    return r.expand(k, l, l).contiguous()


# Per preset: latent, GRU, field hidden widths, decoder hidden.
PRESETS = {"paper": (96, 128, [128], 128), "small": (16, 64, [64, 64], 64)}


class Dynamics(torch.nn.Module):
    def __init__(self, k, l, hidden):
        super().__init__()
        self.mlp = BandMlp(k, [l, *hidden, l])
        self.register_buffer("rot", oscillators(k, l, 0.25, 4.0))
        self.nfe = 0

    def forward(self, t, z):  # (K, N, L)
        self.nfe += 1
        f = torch.bmm(z, self.rot) + self.mlp(z)
        # Norm-preserving: f less its component along z.
        zz = (z * z).sum(-1, keepdim=True) + 1e-6
        return f - z * ((f * z).sum(-1, keepdim=True) / zz)


class LatentOde(torch.nn.Module):
    def __init__(self, k, d, preset):
        super().__init__()
        latent, gru, field, dec = PRESETS[preset]
        self.k, self.l = k, latent
        self.enc = torch.nn.ModuleList(torch.nn.GRU(d, gru, batch_first=True) for _ in range(k))
        self.post = BandLinear(k, gru, 2 * latent)
        self.dyn = Dynamics(k, latent, field)
        self.dec = BandMlp(k, [latent, dec, d])
        self.raw_var = torch.nn.Parameter(torch.zeros(k, 1, d))

    def loss(self, bands, ts, method, options):
        b, k, t, d = bands.shape
        h = torch.stack([self.enc[j](bands[:, j].flip(1))[1][0] for j in range(k)])  # (K, B, H)
        mu, logvar = self.post(h).chunk(2, dim=-1)
        z0 = mu + torch.exp(0.5 * logvar) * torch.randn_like(mu)
        zs = torchdiffeq.odeint(self.dyn, z0, ts, method=method, **options)  # (T, K, B, L)
        mean = self.dec(zs.permute(1, 0, 2, 3).reshape(k, t * b, self.l)).reshape(k, t, b, d).permute(2, 0, 1, 3)
        var = torch.nn.functional.softplus(self.raw_var) + 1e-4  # (K, 1, D), broadcast over B, T
        x = bands
        ll = -0.5 * (math.log(2 * math.pi) + var.log() + (x - mean) ** 2 / var)
        recon = ll.sum((2, 3)).mean(0)  # (K)
        kl = (0.5 * (logvar.exp() + mu**2 - 1 - logvar)).sum(2).mean(1)
        return -(recon.sum() - kl.sum()) / (t * d)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=10)
    ap.add_argument("--bands", default="1,3")
    ap.add_argument("--presets", default="paper,small")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(1)
    for preset in a.presets.split(","):
        for bands_k in a.bands.split(","):
            run(a, preset, int(bands_k))


def run(a, preset, bands_k):
    meta = json.loads((ROOT / f"target/bench/latent_ode_batch_k{bands_k}.json").read_text())
    b, k, t, d = meta["batch"], meta["bands"], meta["frames"], meta["dims"]
    raw = np.load(ROOT / f"target/bench/latent_ode_batch_k{bands_k}.npy")
    bands = torch.from_numpy(raw).float().reshape(b, k, t, d)
    ts = torch.arange(t, dtype=torch.float32) / meta["fps"]
    model = LatentOde(k, d, preset)
    params = sum(p.numel() for p in model.parameters())
    for name, method, options in [
        ("rk4", "rk4", dict(options=dict(step_size=1 / meta["fps"]))),
        ("dopri5", "dopri5", dict(rtol=1e-3, atol=1e-4)),
    ]:
        times = []
        for i in range(a.repeat + 2):
            model.zero_grad()
            model.dyn.nfe = 0
            t0 = time.perf_counter()
            loss = model.loss(bands, ts, method, options)
            nfe = model.dyn.nfe
            loss.backward()
            if i >= 2:
                times.append(time.perf_counter() - t0)
        print(
            f"torch {name} {preset}/{k} threads {a.threads}: {params} parameters, loss {loss.item():.4f}, nfe {nfe}, "
            f"fwd+bwd median {1e3 * np.median(times):.1f} ms (min {1e3 * min(times):.1f})"
        )


if __name__ == "__main__":
    main()
