#!/usr/bin/env bash
# The main job of the README: sets up the environment if needed, then runs `remobot demo`
# (sim bridge + ReMoBot policy on the shipped demonstrations). Arguments go to `remobot demo`.
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$repo/scripts/bootstrap.sh"
venv=${VENV:-$repo/.venv}
cd "$repo"
exec "$venv/bin/remobot" demo "$@"
