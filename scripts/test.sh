#!/usr/bin/env bash
# The test command of the README: sets up the environment if needed, then runs the suite.
# Extra arguments go to pytest (e.g. scripts/test.sh -k retrieval -x). The tests run in
# parallel, one pytest-xdist worker per core, each test file on one worker (its module
# fixtures, e.g. an emulator process, start once), each worker in its own DDS domain:
#   REMOBOT_TEST_WORKERS=N  N workers (0: in this process, as plain pytest); a -n of
#                           your own, --pdb or --trace also run it your way
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$repo/scripts/bootstrap.sh"
venv=${VENV:-$repo/.venv}
cd "$repo"
set +e
parallel=(-n "${REMOBOT_TEST_WORKERS:-auto}" --dist loadfile)
for arg in "$@"; do
  case "$arg" in -n | -n* | --numprocesses* | --pdb | --trace) parallel=() ;; esac
done
"$venv/bin/python" -m pytest "${parallel[@]}" "$@"
rc=$?
set -e
if [ "$rc" = 5 ]; then
  echo "test.sh: pytest collected no tests: that is a failure here" >&2
  exit 1
fi
exit "$rc"
