#!/usr/bin/env bash
# The test command of the README: sets up the environment if needed, then runs the suite.
# Extra arguments go to pytest (e.g. scripts/test.sh -k retrieval -x).
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$repo/scripts/bootstrap.sh"
venv=${VENV:-$repo/.venv}
cd "$repo"
set +e
"$venv/bin/python" -m pytest "$@"
rc=$?
set -e
if [ "$rc" = 5 ]; then
  echo "test.sh: pytest collected no tests: that is a failure here" >&2
  exit 1
fi
exit "$rc"
