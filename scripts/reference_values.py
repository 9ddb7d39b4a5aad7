#!/usr/bin/env python3
"""Reference values from numpy/scipy that the Rust tests compare against (fixtures/reference/*.json).

- rotations.json: Euler angles (intrinsic, BVH channel order) -> matrix, quaternion and rotation vector
  (= exponential map) by scipy.spatial.transform.Rotation, for every one of the six orders.
- benchmark.json: the motion-prediction benchmark's expmap2rotmat / rotmat2euler (Martinez et al. 2017,
  data_utils.py, written out again here in numpy) on real rows of fixtures/cmu/test/walking/walking_1.txt.gz.
- bands.json: Eq. 1-2 on a real signal (the first 40 frames of 4 channels of the same take), with the smoothing
  done by scipy.ndimage.convolve1d (modes: constant = zero, mirror = reflect, nearest = replicate), and the seed
  code's np.convolve(x, f, 'same') for the zero boundary.

Usage: .venv/bin/python scripts/reference_values.py   (needs numpy and scipy)
"""
import gzip
import json
from pathlib import Path

import numpy as np
from scipy.ndimage import convolve1d
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "fixtures" / "reference"


def rotations():
    rng = np.random.RandomState(7)
    cases = []
    triples = [rng.uniform(-np.pi, np.pi, 3) for _ in range(6)]
    triples[1][1] = rng.uniform(-np.pi / 2, np.pi / 2)
    for order in ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"]:
        for angles in triples:
            r = Rotation.from_euler(order, angles)  # upper case: intrinsic
            q = r.as_quat()  # x, y, z, w
            cases.append({
                "order": order,
                "angles": list(map(float, angles)),
                "matrix": r.as_matrix().tolist(),
                "quat_wxyz": [float(q[3]), float(q[0]), float(q[1]), float(q[2])],
                "expmap": r.as_rotvec().tolist(),
            })
    return {"source": "scipy.spatial.transform.Rotation (intrinsic upper-case orders)", "cases": cases}


def expmap2rotmat(r):
    theta = np.linalg.norm(r)
    r0 = np.divide(r, theta + np.finfo(np.float32).eps)
    r0x = np.array([0, -r0[2], r0[1], 0, 0, -r0[0], 0, 0, 0]).reshape(3, 3)
    r0x = r0x - r0x.T
    return np.eye(3, 3) + np.sin(theta) * r0x + (1 - np.cos(theta)) * (r0x).dot(r0x)


def rotmat2euler(R):
    if R[0, 2] == 1 or R[0, 2] == -1:
        E3 = 0
        dlta = np.arctan2(R[0, 1], R[0, 2])
        if R[0, 2] == -1:
            E2 = np.pi / 2
            E1 = E3 + dlta
        else:
            E2 = -np.pi / 2
            E1 = -E3 + dlta
    else:
        E2 = -np.arcsin(R[0, 2])
        E1 = np.arctan2(R[1, 2] / np.cos(E2), R[2, 2] / np.cos(E2))
        E3 = np.arctan2(R[0, 1] / np.cos(E2), R[0, 0] / np.cos(E2))
    return np.array([E1, E2, E3])


def read_rows(path):
    with gzip.open(path, "rt") as f:
        return np.array([[float(v) for v in l.split(",")] for l in f if l.strip()])


def benchmark():
    rows = read_rows(ROOT / "fixtures/cmu/test/walking/walking_1.txt.gz")[:6]
    out = []
    for row in rows:
        eul = []
        for k in range(3, 117, 3):
            eul.extend(rotmat2euler(expmap2rotmat(row[k:k + 3])).tolist())
        out.append({"row": row.tolist(), "euler": eul})
    gimbal = []
    for R in [np.array([[0, 0, 1.0], [0, 1, 0], [-1, 0, 0]]), np.array([[0, 0, -1.0], [0, 1, 0], [1, 0, 0]]),
              np.array([[0, 0.6, -1.0], [0, 0.8, 0], [0.8, -0.6, 0]])]:
        gimbal.append({"matrix": R.tolist(), "euler": rotmat2euler(R).tolist()})
    return {"source": "Martinez et al. data_utils expmap2rotmat / rotmat2euler", "frames": out, "gimbal": gimbal}


def decompose(x, taps, k, smooth):
    us = [x]
    for _ in range(k - 1):
        us.append(smooth(us[-1], taps))
    bands = [us[k - 1]] + [us[k - 1 - i] - us[k - i] for i in range(1, k)]
    return np.stack(bands)


def bands():
    x = read_rows(ROOT / "fixtures/cmu/test/walking/walking_1.txt.gz")[:40, [0, 9, 10, 11]]
    out = {"x": x.tolist(), "cases": []}
    filters = {
        "box3": np.ones(3) / 3,
        "binomial5": np.array([1, 4, 6, 4, 1]) / 16,
        "gaussian:2": (lambda t: t / t.sum())(np.exp(-np.arange(-6, 7) ** 2 / (2 * 2.0 ** 2))),
    }
    modes = {"zero": "constant", "reflect": "mirror", "replicate": "nearest"}
    for fname, taps in filters.items():
        for boundary, mode in modes.items():
            b = decompose(x, taps, 4, lambda u, t: convolve1d(u, t, axis=0, mode=mode, cval=0.0))
            out["cases"].append({"filter": fname, "boundary": boundary, "bands": 4, "result": b.tolist()})
    seed = decompose(x, np.ones(3) / 3, 4,
                     lambda u, t: np.stack([np.convolve(u[:, d], t, "same") for d in range(u.shape[1])], axis=1))
    out["seed_np_convolve_same_box3_bands4"] = seed.tolist()
    return out


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    for name, fn in [("rotations", rotations), ("benchmark", benchmark), ("bands", bands)]:
        (OUT / f"{name}.json").write_text(json.dumps(fn()) + "\n")
        print(f"fixtures/reference/{name}.json")


if __name__ == "__main__":
    main()
