#!/usr/bin/env bash
# Create .venv and install safeguard_nn with its dev extra. torch is installed first with a CPU
# pin (2.13.0) so that pip does not pull a multi-GB CUDA build; pyproject.toml keeps a range.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
. .venv/bin/activate
python -m pip install --quiet --upgrade pip
python -m pip install --quiet "torch==${TORCH_VERSION:-2.13.0}"
python -m pip install --quiet -e ".[dev]"
