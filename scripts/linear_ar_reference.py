#!/usr/bin/env python3
"""A linear reference predictor for the CMU protocol: a per-dimension autoregression fitted by least squares.

Each kept expmap value of the embedded training takes (fixtures/cmu/train, the rest pose dropped) is normalised
and fitted on its own: x_t = sum_{i=1..P} phi_i x_{t-i}, over every frame of the 32-frame windows (stride 8)
that has P frames before it, at the rate the models train at (every 2nd fixture frame, 30 frames/s). A
continuation iterates it 13 frames from the context's every 2nd frame (ending at the last) and is interpolated
back to the protocol's 25 frames, as `mosyn benchmark` does for a run trained with `--downsample 2`. Scored as
in scripts/protocol_reference.py (Euler-angle error, 8 windows per action, action average), with zero velocity
beside it. Also prints each P's draws, driven by Gaussian noise of the fit's residual variance, converted to
joint positions by `mosyn convert` when a built binary is given: the root-relative joints' acceleration energy
over their velocity energy (the report's jitter) against the test takes'.

Usage: .venv/bin/python scripts/linear_ar_reference.py [path/to/mosyn]   (needs numpy)
       .venv/bin/python scripts/linear_ar_reference.py --json fixtures/reference/linear.json   (AR(8)'s
       per-frame errors per action: the reference values of `mosyn_eval::linear`)
"""
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from protocol_reference import to_euler
from reference_values import read_rows

ROOT = Path(__file__).resolve().parent.parent
HORIZONS = [1, 3, 7, 9, 13, 24]  # 80, 160, 320, 400, 560, 1000 ms


def data():
    train = [read_rows(p)[1:] for p in sorted((ROOT / "fixtures/cmu/train").glob("*/*.txt.gz"))]
    stacked = np.concatenate(train)
    keep = [c for c in range(6, 117) if stacked[:, c].std() > 1e-6]
    mu, sd = stacked[:, keep].mean(0), stacked[:, keep].std(0)
    return train, keep, mu, sd


def fit(train, keep, mu, sd, p, window=32, stride=8):
    coarse = [((t[::2][:, keep] - mu) / sd) for t in train]
    phi, resid = np.zeros((len(keep), p)), np.zeros(len(keep))
    for d in range(len(keep)):
        xs, ys = [], []
        for t in coarse:
            for s in range(0, len(t) - window + 1, stride):
                w = t[s:s + window, d]
                xs.append(np.stack([w[p - j - 1:window - j - 1] for j in range(p)], 1))
                ys.append(w[p:])
        x, y = np.concatenate(xs), np.concatenate(ys)
        phi[d] = np.linalg.solve(x.T @ x + 1e-6 * np.eye(p), x.T @ y)
        resid[d] = np.std(y - x @ phi[d])
    return phi, resid


def continuation(ctx, phi, keep, mu, sd):
    p = phi.shape[1]
    z = list((ctx[(len(ctx) - 1) % 2::2][:, keep] - mu) / sd)
    coarse = []
    for _ in range(13):
        z.append(sum(phi[:, j] * z[-1 - j] for j in range(p)))
        coarse.append(z[-1])
    coarse = np.array(coarse) * sd + mu
    fine = []
    for i in range(1, 26):
        lo, frac = divmod(i, 2)
        a = ctx[-1, keep] if lo == 0 else coarse[lo - 1]
        fine.append(a * (1 - frac / 2) + coarse[min(lo, 12)] * (frac / 2))
    rows = np.repeat(ctx[-1:], 25, 0)
    rows[:, keep] = np.array(fine)
    return rows


def errors(predict):
    """Per action, the mean Euler-angle error of each of the 25 predicted frames."""
    protocol = json.loads((ROOT / "fixtures/reference/protocol.json").read_text())
    out = {}
    for action, w in protocol["windows"].items():
        x = read_rows(ROOT / f"fixtures/cmu/test/{action}/{action}_1.txt.gz")
        errs = []
        for s in w["starts"]:
            gt = to_euler(x[s:s + 75])
            pred = to_euler(predict(x[s:s + 50]))
            use = np.where(np.std(gt, 0) > 1e-4)[0]
            errs.append(np.sqrt(np.sum((pred[:, use] - gt[50:, use]) ** 2, axis=1)))
        out[action] = np.mean(errs, axis=0)
    return out


def score(predict):
    e = np.mean(list(errors(predict).values()), axis=0)
    return " ".join(f"{e[h]:.3f}" for h in HORIZONS)


def jitter(mosyn, rows_list):
    """Mean acceleration energy over mean velocity energy of the root-relative joint positions."""
    acc, vel = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i, rows in enumerate(rows_list):
            txt, npy = Path(tmp) / f"m{i}.txt", Path(tmp) / f"m{i}.npy"
            txt.write_text("\n".join(",".join(f"{v:.6g}" for v in r) for r in rows) + "\n")
            subprocess.run([mosyn, "convert", str(txt), "--to", "positions", "--out", str(npy)], check=True,
                           capture_output=True)
            pos = np.load(npy)
            pos = pos.reshape(len(pos), -1, 3)
            pos = (pos - pos[:, :1]).reshape(len(pos), -1)
            for s in range(0, len(pos) - 127, 64):
                w = pos[s:s + 128]
                vel.append(np.mean(np.diff(w, axis=0) ** 2))
                acc.append(np.mean(np.diff(w, 2, axis=0) ** 2))
    return np.mean(acc) / np.mean(vel)


def draws(train, keep, mu, sd, phi, resid, n=16, frames=256, seed=0):
    rng = np.random.RandomState(seed)
    const = [c for c in range(6, 117) if c not in keep]
    stacked = np.concatenate(train)
    out = []
    for _ in range(n):
        take = train[rng.randint(len(train))][::2]
        s = rng.randint(len(take) - phi.shape[1])
        z = list((take[s:s + phi.shape[1]][:, keep] - mu) / sd)
        for _ in range(frames + 64):
            z.append(sum(phi[:, j] * z[-1 - j] for j in range(phi.shape[1])) + resid * rng.randn(len(keep)))
        rows = np.zeros((frames, 117))
        rows[:, keep] = np.array(z[-frames:]) * sd + mu
        rows[:, const] = stacked[:, const].mean(0)
        rows[:, :6] = 0
        out.append(rows)
    return out


def main():
    if sys.argv[1:2] == ["--json"]:
        # The reference values of mosyn-eval's linear reference (crates/mosyn-eval/tests/linear.rs).
        train, keep, mu, sd = data()
        phi, _ = fit(train, keep, mu, sd, 8)
        e = errors(lambda ctx: continuation(ctx, phi, keep, mu, sd))
        record = {"lags": 8, "step": 2, "window": 32, "stride": 8,
                  "errors": {a: [float(v) for v in x] for a, x in e.items()}}
        Path(sys.argv[2]).write_text(json.dumps(record, indent=1) + "\n")
        return
    mosyn = sys.argv[1] if len(sys.argv) > 1 else None
    train, keep, mu, sd = data()
    print("method: error at 80 160 320 400 560 1000 ms (action average)")
    print("zero velocity:", score(lambda ctx: np.repeat(ctx[-1:], 25, 0)))
    tests = [read_rows(p)[1:][::2] for p in sorted((ROOT / "fixtures/cmu/test").glob("*/*.txt.gz"))]
    if mosyn:
        for t in tests:
            t[:, :6] = 0
        print(f"test takes' jitter (30 frames/s, root-relative positions): {jitter(mosyn, tests):.3f}")
    for p in [1, 2, 4, 8, 12]:
        phi, resid = fit(train, keep, mu, sd, p)
        line = f"AR({p}): " + score(lambda ctx: continuation(ctx, phi, keep, mu, sd))
        if mosyn:
            line += f"; draws' jitter {jitter(mosyn, draws(train, keep, mu, sd, phi, resid)):.3f}"
        print(line)


if __name__ == "__main__":
    main()
