#!/usr/bin/env bash
# Set up (the locked environment), print the tool versions, lint (ruff check + format check),
# type-check (mypy), then run the default test suite (pytest arguments are passed on).
set -euo pipefail
cd "$(dirname "$0")/.."
bash .ci/setup.sh
. .venv/bin/activate
python - <<'PY'
import importlib.metadata as md
import platform

names = ("torch", "numpy", "ruff", "mypy", "pytest")
print("locked environment: python " + platform.python_version() + ", "
      + ", ".join(f"{n} {md.version(n)}" for n in names))
PY
ruff check .
ruff format --check .
mypy
SAFEGUARD_LOCKED=1 pytest "$@"
