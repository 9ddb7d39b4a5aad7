#!/usr/bin/env python3
"""Rebuild fixtures/ from ../shared/data (standard library only).

- fixtures/cmu/: the CMU motion-prediction subset downsampled by 2 (frames 0, 2, 4, ... as the benchmark does),
  every train and test file, values at 6 significant digits ('%.6g'), gzip'd, with manifest.json,
  skeleton.json, MISSING.txt and an attribution README.
- fixtures/bvh/: two short BVH files (a CMU walk and a Bandai Namco walk) cut to their first frames.

Usage: python3 scripts/build_fixtures.py [--shared ../shared/data] [--out fixtures]
The output is byte-for-byte reproducible (gzip mtime 0, sorted traversal).
"""
import argparse
import gzip
import io
import json
import shutil
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def fmt(v: float) -> str:
    s = "%.6g" % v
    return "0" if s in ("0", "-0") else s


def write_gz(path: Path, text: str) -> None:
    buf = io.BytesIO()
    with gzip.GzipFile(filename="", mode="wb", fileobj=buf, mtime=0, compresslevel=9) as g:
        g.write(text.encode())
    path.write_bytes(buf.getvalue())


def build_cmu(src: Path, out: Path) -> None:
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    frames = {"train": 0, "test": 0}
    files = 0
    for split in ("train", "test"):
        for f in sorted((src / split).glob("*/*.txt")):
            rows = [l for l in f.read_text().splitlines() if l.strip()]
            kept = rows[::2]
            text = "".join(",".join(fmt(float(v)) for v in r.split(",")) + "\n" for r in kept)
            dst = out / split / f.parent.name / (f.name + ".gz")
            dst.parent.mkdir(parents=True, exist_ok=True)
            write_gz(dst, text)
            frames[split] += len(kept)
            files += 1
    shutil.copy(src / "skeleton.json", out / "skeleton.json")
    shutil.copy(src / "MISSING.txt", out / "MISSING.txt")
    manifest = {
        "name": "cmu-mocap-subset",
        "fps": 60.0,
        "source_fps": 120.0,
        "downsampled_by": 2,
        "format": "expmap-text",
        "skeleton": "cmu",
        "digits": 6,
        "source": "CMU Graphics Lab Motion Capture Database, motion-prediction subset of Li et al. (CVPR 2018)",
        "files": files,
        "frames": frames,
    }
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")
    (out / "README.md").write_text(CMU_README.format(files=files, train=frames["train"], test=frames["test"]))
    print(f"fixtures/cmu: {files} files, {frames['train']} train + {frames['test']} test frames")


def cut_bvh(src: Path, dst: Path, frames: int) -> None:
    text = src.read_text().replace("\r\n", "\n")
    head, motion = text.split("MOTION\n", 1)
    lines = [l for l in motion.split("\n") if l.strip()]
    frame_time = lines[1]
    rows = lines[2 : 2 + frames]
    dst.write_text(head + "MOTION\n" + f"Frames: {len(rows)}\n" + frame_time + "\n" + "\n".join(rows) + "\n")


def build_bvh(shared: Path, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    cut_bvh(shared / "bvh-samples" / "cmu_02_01.bvh", out / "cmu_02_01_first120.bvh", 120)
    bandai = shared / "bandai-namco-1" / "data" / "dataset-1_walk_normal_001"
    cut_bvh(bandai.with_suffix(".bvh"), out / "bandai_walk_normal_001_first60.bvh", 60)
    shutil.copy(bandai.with_suffix(".json"), out / "bandai_walk_normal_001_first60.json")
    (out / "README.md").write_text(BVH_README)
    print("fixtures/bvh: 2 files")


CMU_README = """# Embedded CMU motion-prediction data

Every train and test file of the CMU motion-prediction subset, downsampled by 2 (frames 0, 2, 4, ... of the
120 frames/s source, as the benchmark does; stored rate 60 frames/s), each value written with 6 significant digits
('%.6g'), one gzip'd file per take: {files} files, {train} training and {test} test frames.
Layout as the source: `train/<action>/<action>_<n>.txt.gz`, `test/<action>/<action>_1.txt.gz`; 117 values per row
(3 root positions, then 38 joints x 3 exponential-map values). `skeleton.json` is the 38-joint tree,
`MISSING.txt` lists the files of the published set that are absent (washwindow has no training take;
basketball_signal and directing_traffic have no test take).

Rebuild with `python3 scripts/build_fixtures.py` (needs `../shared/data`).

## Attribution
Source: CMU Graphics Lab Motion Capture Database, http://mocap.cs.cmu.edu, in the form used by the CMU
motion-prediction benchmark of Li et al., "Convolutional Sequence to Sequence Model for Human Dynamics",
CVPR 2018. The database was created with funding from NSF EIA-0196217. CMU's terms: free for research and may
be included in products; the data itself may not be resold.
"""

BVH_README = """# Small BVH fixtures

- `cmu_02_01_first120.bvh`: the first 120 frames (1 s at 120 frames/s) of CMU subject 02, trial 01 (walk), as in
  `../shared/data/bvh-samples/cmu_02_01.bvh` (31 joints, 96 channels). Source: CMU Graphics Lab Motion Capture
  Database, http://mocap.cs.cmu.edu (created with funding from NSF EIA-0196217); free for research, may be
  included in products, may not be resold.
- `bandai_walk_normal_001_first60.bvh` (+ `.json` labels): the first 60 frames (2 s at 30 frames/s) of
  `dataset-1_walk_normal_001.bvh` of the Bandai Namco Research Motion Dataset 1 (22 joints, 6 channels each).
  Source: Bandai Namco Research Inc., https://github.com/BandaiNamcoResearchInc/Bandai-Namco-Research-Motiondataset.
  License: Creative Commons Attribution-NonCommercial 4.0 International (CC BY-NC 4.0): attribution required,
  no commercial use.

Line endings were normalised to LF; the values are unchanged. Rebuild with `python3 scripts/build_fixtures.py`.
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", type=Path, default=ROOT.parent / "shared" / "data")
    ap.add_argument("--out", type=Path, default=ROOT / "fixtures")
    a = ap.parse_args()
    build_cmu(a.shared / "cmu-mocap-subset", a.out / "cmu")
    build_bvh(a.shared, a.out / "bvh")


if __name__ == "__main__":
    main()
