#!/usr/bin/env bash
# Set up (the locked environment), print the tool versions, lint (ruff check + format check),
# type-check (mypy), then run the default test suite on two pytest-xdist workers, one file per
# worker at a time (pytest arguments are passed on and come last: `-n 0` runs in one process,
# `-m slow` the slow tier; docs/benchmarks.md, "The test suite's budget").
set -euo pipefail
cd "$(dirname "$0")/.."
bash .ci/setup.sh
echo "setup: ${SECONDS} s"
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
SAFEGUARD_LOCKED=1 pytest -n "${SAFEGUARD_TEST_WORKERS:-2}" --dist loadfile "$@"
