#!/usr/bin/env python3
"""PyTorch peer of `cargo bench -p mosyn-train --bench recurrent_step`: one training step (band ELBO forward +
backward) of the banded VRNN and STORN at the `small` sizes (GRU 64, latent 8, features and MLPs 32) and the
DVAE-style ones (GRU 64, latent 16, features and MLPs 64), 1 or 3 bands: cases `small/1 ... dvae/3`.

Written the way a strong PyTorch user would:
- VRNN: the bands batched through per-band linear layers (baddbmm), a GRU cell in the same equations as
  nn.GRUCell (nn.GRUCell cannot batch over bands), the encoder, sample, phi_z and GRU inside the time loop, the
  prior and decoder over all frames after it.
- STORN: one nn.GRU per band (PyTorch's native CPU kernel) for the inference network and one for the generative
  network over [z_t, x_{t-1}], per-band linear layers for the posterior and the decoder; the generative path fed
  the previous frames plus noise (mosyn's `input_noise`, 0.5 of each band's RMS frame-to-frame change).
- Both: the residual decoder with mosyn's learned carry (the mean starts from c * x_{t-1}, c = [base band] + w);
  the VRNN's carry starts from the noisy previous frames (its `input_noise` on the base band, none on the textures:
  `texture_input_noise` 0), its recurrence reads the data.
Same batches as the Rust side: it reads `target/bench/recurrent_batch_k{1,3}.npy` (+ .json), which the Rust bench
writes, so run that first.

Usage: .venv/bin/python scripts/peer/recurrent_torch.py [--threads 1] [--repeat 20] [--cases small/1,dvae/3]
"""
import argparse
import json
import math
import pathlib
import sys
import time

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from torch_layers import BandLinear, BandMlp  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]
FLOOR = 1e-4
INPUT_NOISE = 0.5


def head(raw):
    mean, r = raw.chunk(2, dim=-1)
    return mean, F.softplus(r) + FLOOR


def per_frame(f, x):  # (K, T, N, in) -> (K, T, N, out)
    k, t, n, w = x.shape
    y = f(x.reshape(k, t * n, w))
    return y.reshape(k, t, n, -1)


class Carry(torch.nn.Module):
    """The residual decoder's offset c * x_{t-1}: c = 1 for the base band (band 0), 0 for textures, plus w."""

    def __init__(self, k, d):
        super().__init__()
        self.w = torch.nn.Parameter(torch.zeros(k, 1, 1, d))
        base = torch.zeros(k, 1, 1, d)
        base[0] = 1.0
        self.register_buffer("base", base)

    def forward(self, prev):  # (K, T, N, D) previous frames
        return (self.base + self.w) * prev


def previous(xs):  # (K, T, N, D) -> the frames before each, zeros first
    return torch.cat([xs.new_zeros(xs.shape[0], 1, *xs.shape[2:]), xs[:, :-1]], 1)


def noisy(xs, texture_noise=INPUT_NOISE):
    """(K, T, N, D) plus noise of INPUT_NOISE (the base band) or `texture_noise` (the others) x each band's and
    dim's RMS frame-to-frame change."""
    per_band = xs.new_tensor([INPUT_NOISE] + [texture_noise] * (xs.shape[0] - 1)).view(-1, 1, 1, 1)
    scale = (xs[:, 1:] - xs[:, :-1]).pow(2).mean((1, 2), keepdim=True).sqrt() * per_band
    return xs + torch.randn_like(xs) * scale


def log_density(x, m, v):
    return -0.5 * (math.log(2 * math.pi) + v.log() + (x - m) ** 2 / v)


def loss_from(xs, mean, var, kl):  # band-major (K, T, N, .)
    k, t, n, d = xs.shape
    recon = log_density(xs, mean, var).sum((1, 3)).mean(1)
    return -(recon.sum() - kl.sum((1, 3)).mean(1).sum()) / (t * d)


class Vrnn(torch.nn.Module):
    def __init__(self, k, d, h=64, z=16, f=64, m=64):
        super().__init__()
        self.h, self.z, self.m = h, z, m
        self.phi_x = BandMlp(k, [d, f, f])
        self.phi_z = BandMlp(k, [z, f])
        self.from_x = BandLinear(k, f, m + 3 * h)
        self.from_h = BandLinear(k, h, m + 3 * h)
        self.from_z = BandLinear(k, f, 3 * h)
        self.enc_out = BandLinear(k, m, 2 * z)
        self.prior = BandMlp(k, [h, m, 2 * z])
        self.dec = BandMlp(k, [f + h, m, 2 * d])
        self.carry = Carry(k, d)

    def loss(self, xs):  # (K, T, N, D)
        k, t, n, d = xs.shape
        h = xs.new_zeros(k, n, self.h)
        eps = torch.randn(k, t, n, self.z)
        hs, fzs, mus, vs = [], [], [], []
        m, g = self.m, 3 * self.h
        for i in range(t):
            a = self.from_x(torch.tanh(self.phi_x(xs[:, i])))
            hh = self.from_h(h)
            e = torch.tanh(a[..., :m] + hh[..., :m])
            mu, v = head(self.enc_out(e))
            zt = mu + v.sqrt() * eps[:, i]
            fz = torch.tanh(self.phi_z(zt))
            gi = a[..., m:] + self.from_z(fz)
            gh = hh[..., m:]
            rz = torch.sigmoid(gi[..., : 2 * self.h] + gh[..., : 2 * self.h])
            r, u = rz.chunk(2, dim=-1)
            nn_ = torch.tanh(gi[..., 2 * self.h :] + r * gh[..., 2 * self.h :])
            hs.append(h)
            fzs.append(fz)
            mus.append(mu)
            vs.append(v)
            h = nn_ + u * (h - nn_)
        hp, fz, mu, v = (torch.stack(c, 1) for c in (hs, fzs, mus, vs))
        mean, var = head(per_frame(self.dec, torch.cat([fz, hp], -1)))
        mean = mean + self.carry(previous(noisy(xs, texture_noise=0.0)))
        pm, pv = head(per_frame(self.prior, hp))
        kl = 0.5 * (pv.log() - v.log() + (v + (mu - pm) ** 2) / pv - 1)
        return loss_from(xs, mean, var, kl)


class Storn(torch.nn.Module):
    def __init__(self, k, d, h=64, hq=64, z=16, m=64):
        super().__init__()
        self.z = z
        self.inf = torch.nn.ModuleList(torch.nn.GRU(d, hq, batch_first=True) for _ in range(k))
        self.post = BandLinear(k, hq, 2 * z)
        self.gen = torch.nn.ModuleList(torch.nn.GRU(z + d, h, batch_first=True) for _ in range(k))
        self.dec = BandMlp(k, [h, m, 2 * d])
        self.carry = Carry(k, d)

    def loss(self, xs):  # (K, T, N, D)
        k, t, n, d = xs.shape
        xb = xs.permute(0, 2, 1, 3)  # (K, N, T, D): batch-first per band
        s = torch.stack([self.inf[j](xb[j])[0] for j in range(k)]).permute(0, 2, 1, 3)  # (K, T, N, Hq)
        mu, v = head(per_frame(self.post, s))
        zt = mu + v.sqrt() * torch.randn_like(mu)
        prev = previous(noisy(xs))
        inp = torch.cat([zt, prev], -1).permute(0, 2, 1, 3)
        hs = torch.stack([self.gen[j](inp[j])[0] for j in range(k)]).permute(0, 2, 1, 3)  # (K, T, N, H)
        mean, var = head(per_frame(self.dec, hs))
        mean = mean + self.carry(prev)
        kl = 0.5 * (v + mu**2 - 1 - v.log())
        return loss_from(xs, mean, var, kl)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--models", default="vrnn,storn")
    ap.add_argument("--cases", default="small/1,small/3,dvae/1,dvae/3")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(1)
    sizes = {
        "vrnn": {"small": dict(h=64, z=8, f=32, m=32), "dvae": dict(h=64, z=16, f=64, m=64)},
        "storn": {"small": dict(h=64, hq=64, z=8, m=32), "dvae": dict(h=64, hq=64, z=16, m=64)},
    }
    for name in a.models.split(","):
        for case in a.cases.split(","):
            preset, bands = case.split("/")
            meta = json.loads((ROOT / f"target/bench/recurrent_batch_k{bands}.json").read_text())
            b, k, t, d = meta["batch"], meta["bands"], meta["frames"], meta["dims"]
            raw = np.load(ROOT / f"target/bench/recurrent_batch_k{bands}.npy")
            bands_t = torch.from_numpy(raw).float().reshape(b, k, t, d)
            xs = bands_t.permute(1, 2, 0, 3).contiguous()  # (K, T, B, D)
            model = {"vrnn": Vrnn, "storn": Storn}[name](k, d, **sizes[name][preset])
            params = sum(p.numel() for p in model.parameters())
            times = []
            for i in range(a.repeat + 2):
                model.zero_grad()
                t0 = time.perf_counter()
                loss = model.loss(xs)
                loss.backward()
                if i >= 2:
                    times.append(time.perf_counter() - t0)
            print(
                f"torch {name} {case} threads {a.threads}: {params} parameters, loss {loss.item():.4f}, "
                f"fwd+bwd median {1e3 * np.median(times):.2f} ms (min {1e3 * min(times):.2f})"
            )


if __name__ == "__main__":
    main()
