#!/usr/bin/env bash
# Create (or reuse) the project's virtual environment and install remobot_ros into it.
#   VENV=path  where the environment lives (default: .venv in the repository)
#   FRESH=1    delete it first (CI does this)
# torch is pinned to 2.13.0 (the CPU wheel this project is tested with); see README.
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv=${VENV:-$repo/.venv}
python=${PYTHON:-python3}
if [ "${FRESH:-0}" = 1 ]; then rm -rf "$venv"; fi
stamp="$venv/.remobot-installed"
if [ -f "$stamp" ] && [ "$stamp" -nt "$repo/setup.py" ]; then
  exit 0
fi
echo "bootstrap: creating $venv and installing remobot_ros[all] (a few minutes the first time)" >&2
"$python" -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --upgrade pip
# torch first and alone, so no other requirement can pull a CUDA build
"$venv/bin/python" -m pip install --quiet "torch==2.13.0"
"$venv/bin/python" -m pip install --quiet -e "$repo[all]"
touch "$stamp"
