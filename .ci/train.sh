#!/usr/bin/env bash
# Set up, then run the main job: a short default training run (pass Hydra overrides to change it).
set -euo pipefail
cd "$(dirname "$0")/.."
bash .ci/setup.sh
. .venv/bin/activate
python train.py "${@:-optim.max_iterations=5}"
