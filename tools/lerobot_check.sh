#!/usr/bin/env bash
# Check DQ's LeRobot export/import against LeRobot 0.4.4 itself.
#
#   tools/lerobot_check.sh [FILE.hdf5]
#
# Builds (once, cached in ~/.cache/dq/lerobot-venv/<hash of tools/lerobot_requirements.txt>) the
# isolated LeRobot environment, then runs the tests marked `lerobot` with the project's venv:
# LeRobotDataset(repo_id, root=OUT) and episodes=[...] on our exports (frame counts, episode
# boundaries, shapes, values, stats, quantile normalisation), and our importer on a dataset
# written by LeRobot's create/add_frame/save_episode/finalize. With FILE, its export is checked too.
# `make test` runs the same tests (they fail if the environment cannot be built, unless
# DQ_SKIP_LEROBOT=1).
set -euo pipefail
cd "$(dirname "$0")/.."
py="${DQ_PYTHON:-.venv/bin/python}"
start=$(date +%s)
venv="$(bash tools/lerobot_env.sh)"
echo "lerobot env: $venv ($(cat "$venv/.complete"); ready after $(( $(date +%s) - start ))s)"
if [ $# -ge 1 ]; then
  export DQ_LEROBOT_CHECK_FILE="$(cd "$(dirname "$1")" && pwd)/$(basename "$1")"
fi
exec "$py" -m pytest -q -p no:cacheprovider -m lerobot tests/dq_datasets/test_lerobot_real.py
