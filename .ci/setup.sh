#!/usr/bin/env bash
# Create .venv and install the locked environment: every package at the exact version in
# .ci/requirements-lock.txt (written by `bash .ci/lock.sh`), then safeguard_nn itself, editable,
# without resolving anything again. torch comes first with its CPU pin so that pip never pulls a
# multi-GB CUDA build; pyproject.toml keeps the ranges a library user gets.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
LOCK=.ci/requirements-lock.txt
[ -x .venv/bin/python ] || "$PY" -m venv .venv
. .venv/bin/activate
pin() { grep -E "^$1==" "$LOCK"; }
python -m pip install --quiet "$(pin pip)"
python -m pip install --quiet "$(pin torch)"
python -m pip install --quiet --no-deps -r "$LOCK"
python -m pip install --quiet --no-deps --no-build-isolation -e .
python -m pip check
