#!/usr/bin/env python3
"""The decomposition (Eq. 1-2) in numpy/scipy on the whole CMU training set: the peer of
`cargo bench -p mosyn-bands`. Smoothing by scipy.ndimage.convolve1d along time (mode 'mirror' = mosyn's
reflect, 'constant' = zero), every take, all bands written into one (K, T, D) array per take.

Usage: .venv/bin/python scripts/peer/bands_scipy.py [--data ../shared/data/cmu-mocap-subset] [--bands 4]
       [--filter box3|binomial5|gaussian:2] [--boundary reflect|zero] [--repeat 20] [--keep]
Prints the median time and throughput (frames/s, GB/s of float64 input).
"""
import argparse
import gzip
import time
from pathlib import Path

import numpy as np
from scipy.ndimage import convolve1d

ROOT = Path(__file__).resolve().parents[2]


def taps(name):
    if name.startswith("box"):
        w = int(name[3:])
        return np.ones(w) / w
    if name.startswith("binomial"):
        n = int(name[8:])
        row = np.array([1.0])
        for _ in range(n - 1):
            row = np.convolve(row, [1.0, 1.0])
        return row / row.sum()
    sigma = float(name.split(":")[1])
    h = int(np.ceil(3 * sigma))
    t = np.exp(-np.arange(-h, h + 1) ** 2 / (2 * sigma ** 2))
    return t / t.sum()


def load(data):
    takes = []
    for f in sorted((data / "train").glob("*/*.txt*")):
        opener = gzip.open if f.suffix == ".gz" else open
        with opener(f, "rt") as fh:
            takes.append(np.loadtxt(fh, delimiter=","))
    return takes


def decompose(x, f, k, mode):
    out = np.empty((k,) + x.shape)
    cur = x
    for step in range(1, k):
        nxt = convolve1d(cur, f, axis=0, mode=mode, cval=0.0)
        out[k - step] = cur - nxt
        cur = nxt
    out[0] = cur
    return out


def main():
    ap = argparse.ArgumentParser()
    default = ROOT.parent / "shared/data/cmu-mocap-subset"
    ap.add_argument("--data", type=Path, default=default if default.exists() else ROOT / "fixtures/cmu")
    ap.add_argument("--bands", type=int, default=4)
    ap.add_argument("--filter", default="box3")
    ap.add_argument("--boundary", default="reflect", choices=["reflect", "zero", "replicate"])
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--keep", action="store_true",
                    help="hold every take's bands until the round ends, as mosyn's decompose_batch returns them "
                         "all (without it each take's array is freed before the next, and its memory reused)")
    a = ap.parse_args()
    takes = load(a.data)
    f = taps(a.filter)
    mode = {"reflect": "mirror", "zero": "constant", "replicate": "nearest"}[a.boundary]
    frames = sum(t.shape[0] for t in takes)
    nbytes = sum(t.size * 8 for t in takes)
    times = []
    for _ in range(a.repeat):
        kept = []
        t0 = time.perf_counter()
        for t in takes:
            out = decompose(t, f, a.bands, mode)
            if a.keep:
                kept.append(out)
        times.append(time.perf_counter() - t0)
        del kept, out
    med = float(np.median(times))
    held = " (all outputs held)" if a.keep else ""
    print(f"scipy {a.filter} {a.boundary} bands={a.bands}{held}: {len(takes)} takes, {frames} frames; "
          f"median {med * 1e3:.2f} ms, {frames / med / 1e6:.2f} Mframes/s, {nbytes / med / 1e9:.3f} GB/s")


if __name__ == "__main__":
    main()
