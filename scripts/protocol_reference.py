#!/usr/bin/env python3
"""Reference values for the CMU motion-prediction protocol (fixtures/reference/protocol.json), from numpy:

- randint: numpy's legacy RandomState(seed).randint(low, high) draws for several seeds and ranges (32-bit and
  64-bit paths), which mosyn-eval's MT19937 must reproduce exactly;
- windows: per published test action of the embedded set (fixtures/cmu, already downsampled by 2), the 8 window starts of
  the published protocol: a fresh RandomState(1234567890) per action, start = randint(0, n - 75);
- npss: Gopalakrishnan et al.'s NPSS of three predictions of a smooth signal (the formula, quirk included);
- zero_velocity: the Euler-angle error of repeating the last of the 50 context frames over the 25 predicted
  ones, averaged over those 8 windows, at every predicted frame: Martinez et al.'s expmap2rotmat / rotmat2euler
  (as in scripts/reference_values.py), the first 6 Euler values zeroed, dimensions whose ground-truth std over
  the 75-frame window exceeds 1e-4.

Usage: .venv/bin/python scripts/protocol_reference.py   (needs numpy)
"""
import json
from pathlib import Path

import numpy as np

from reference_values import expmap2rotmat, read_rows, rotmat2euler

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "fixtures" / "reference" / "protocol.json"
SEED = 1234567890
# The published CMU benchmark's test actions (Li et al. 2018); basketball_signal and directing_traffic have no
# test file here and are reported absent. walking_extra is extra walking data, not a benchmark action.
ACTIONS = ["basketball", "basketball_signal", "directing_traffic", "jumping", "running", "soccer", "walking",
           "washwindow"]


def randint_cases():
    cases = []
    for seed in [0, 1, 42, SEED, 2**32 - 1]:
        for low, high in [(0, 1), (0, 2), (0, 7), (0, 100), (5, 17), (0, 2**31), (0, 2**32 - 1), (0, 2**32),
                          (0, 2**32 + 5), (-3, 10**12)]:
            rng = np.random.RandomState(seed)
            draws = [int(rng.randint(low, high)) for _ in range(20)]
            cases.append({"seed": seed, "low": low, "high": high, "draws": draws})
    return cases


def to_euler(frames):
    """(T, 117) expmap rows -> (T, 117) Euler values as the benchmark scores them."""
    out = np.array(frames, dtype=np.float64)
    for t in range(out.shape[0]):
        for k in range(3, out.shape[1], 3):
            out[t, k:k + 3] = rotmat2euler(expmap2rotmat(frames[t, k:k + 3]))
    out[:, 0:6] = 0
    return out


def npss(gt, pred):
    """Gopalakrishnan et al.'s reference NPSS on (S, T, D) arrays. Their code assigns np.fft.fft's complex result
    to a real array, which keeps the real part (with a ComplexWarning); np.real does the same here."""
    gt_power = np.square(np.abs(np.real(np.fft.fft(gt, axis=1))))
    pred_power = np.square(np.abs(np.real(np.fft.fft(pred, axis=1))))
    gt_total = gt_power.sum(axis=1, keepdims=True)
    pred_total = pred_power.sum(axis=1, keepdims=True)
    gt_norm = np.divide(gt_power, gt_total, out=np.zeros_like(gt_power), where=gt_total != 0)
    pred_norm = np.divide(pred_power, pred_total, out=np.zeros_like(pred_power), where=pred_total != 0)
    emd = np.abs(np.cumsum(pred_norm, axis=1) - np.cumsum(gt_norm, axis=1)).sum(axis=1)
    return float(np.average(emd, weights=gt_power.sum(axis=1)))


def npss_cases():
    """Smooth deterministic signals (S=2, T=25, D=3) and their NPSS: a math check of the formula."""
    t = np.arange(25)[None, :, None]
    s = np.arange(2)[:, None, None]
    d = np.arange(3)[None, None, :]
    gt = np.sin(0.2 * (d + 1) * t + s) + 0.3 * d
    cases = []
    for k, pred in enumerate([gt, np.sin(0.35 * (d + 1) * t + s) + 0.3 * d, np.zeros_like(gt) + gt[:, :1, :]]):
        cases.append({"gt": gt.tolist(), "pred": pred.tolist(), "npss": npss(gt, pred)})
    return cases


def main():
    windows, zero_velocity, absent = {}, {}, []
    for action in ACTIONS:
        path = ROOT / f"fixtures/cmu/test/{action}/{action}_1.txt.gz"
        if not path.exists():
            absent.append(action)
            continue
        x = read_rows(path)
        n = x.shape[0]
        rng = np.random.RandomState(SEED)
        starts = [int(rng.randint(0, n - 75)) for _ in range(8)]
        windows[action] = {"frames": n, "starts": starts}
        errs = []
        for s in starts:
            w = x[s:s + 75]
            gt = to_euler(w)
            pred = to_euler(np.repeat(w[49:50], 25, axis=0))
            use = np.where(np.std(gt, 0) > 1e-4)[0]
            errs.append(np.sqrt(np.sum((pred[:, use] - gt[50:, use]) ** 2, axis=1)))
        zero_velocity[action] = np.mean(errs, axis=0).tolist()
    OUT.write_text(json.dumps({"seed": SEED, "context": 50, "horizon": 25, "randint": randint_cases(),
                               "windows": windows, "absent": absent, "zero_velocity": zero_velocity,
                               "npss": npss_cases()}, indent=1))
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
