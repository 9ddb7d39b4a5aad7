#!/usr/bin/env bash
# Installs the PyTorch peers' environment into .venv (PyPI: torch with its full dependency set, ~5 GB and about a
# minute; torchdiffeq, numpy, scipy). `cargo xtask bench --peer` uses .venv/bin/python.
set -euo pipefail
cd "$(dirname "$0")/../.."
python3 -m venv .venv
.venv/bin/pip install --quiet --upgrade pip
.venv/bin/pip install --quiet torch torchdiffeq numpy scipy
.venv/bin/python -c "import torch, torchdiffeq, numpy, scipy; print('peer environment ready: torch', torch.__version__)"
