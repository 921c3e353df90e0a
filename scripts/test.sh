#!/usr/bin/env bash
# The test command of the README: sets up the environment if needed, then runs the suite.
# Extra arguments go to pytest (e.g. scripts/test.sh -k retrieval -x). The tests run in
# parallel, one pytest-xdist worker per core (at most 8: each worker builds its own colcon
# workspace for the ROS 2 tests), each test file on one worker (its module fixtures, e.g.
# an emulator process, start once), each worker in its own DDS domain:
#   REMOBOT_TEST_WORKERS=N  N workers (0: in this process, as plain pytest); a -n of
#                           your own, --pdb or --trace also run it your way, and so
#                           does a single test file
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$repo/scripts/bootstrap.sh"
venv=${VENV:-$repo/.venv}
cd "$repo"
set +e
cores=$(nproc 2>/dev/null || echo 2)
parallel=(-n "${REMOBOT_TEST_WORKERS:-$((cores < 8 ? cores : 8))}" --dist loadfile)
files=0
for arg in "$@"; do
  case "$arg" in -n | -n* | --numprocesses* | --pdb | --trace) parallel=() ;; esac
  case "$arg" in test/* | *.py | *.py::*) files=$((files + 1)) ;; esac
done
# one test file runs on one worker anyway: no workers to start
if [ "$files" = 1 ]; then parallel=(); fi
"$venv/bin/python" -m pytest "${parallel[@]}" "$@"
rc=$?
set -e
if [ "$rc" = 5 ]; then
  echo "test.sh: pytest collected no tests: that is a failure here" >&2
  exit 1
fi
exit "$rc"
