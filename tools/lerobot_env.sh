#!/usr/bin/env bash
# Build (once) and print the path of the isolated LeRobot 0.4.4 environment.
#
#   tools/lerobot_env.sh            -> prints e.g. ~/.cache/dq/lerobot-venv/3f2a9c1b7e40
#
# The venv lives outside the clone, in $DQ_LEROBOT_CACHE (default ~/.cache/dq/lerobot-venv),
# in a folder named by the hash of tools/lerobot_requirements.txt and the Python version, so
# CI runs reuse it and a change of requirements builds a new one. A build that did not finish
# (no .complete stamp) is removed and redone; concurrent callers wait on a lock.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
req="$here/lerobot_requirements.txt"
python="${DQ_LEROBOT_PYTHON:-python3.11}"
cache="${DQ_LEROBOT_CACHE:-$HOME/.cache/dq/lerobot-venv}"
pyver="$("$python" -c 'import sys; print("%d.%d" % sys.version_info[:2])')"
key="$( (cat "$req"; echo "$pyver") | sha256sum | cut -c1-12)"
venv="$cache/$key"
mkdir -p "$cache"
exec 9>"$cache/$key.lock"
flock 9
if [ ! -f "$venv/.complete" ]; then
  rm -rf "$venv"
  start=$(date +%s)
  echo "lerobot_env: building $venv (first use; several GB from PyPI)" >&2
  "$python" -m venv "$venv"
  "$venv/bin/python" -m pip install --quiet --upgrade pip >&2
  "$venv/bin/python" -m pip install --quiet -r "$req" >&2
  "$venv/bin/python" -c "import lerobot.datasets.lerobot_dataset" >&2
  secs=$(( $(date +%s) - start ))
  size="$(du -sh "$venv" | cut -f1)"
  echo "built in ${secs}s, ${size}" > "$venv/.complete"
  echo "lerobot_env: built in ${secs}s (${size})" >&2
fi
echo "$venv"
