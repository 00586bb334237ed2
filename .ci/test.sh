#!/usr/bin/env bash
# Set up, lint (ruff check + format check), type-check (mypy), then run the default test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash .ci/setup.sh
. .venv/bin/activate
ruff check .
ruff format --check .
mypy
pytest "$@"
