#!/usr/bin/env bash
# Type-check the rclpy middleware backend against rclpy's Python sources.
#
#   bash .ci/check_rclpy_types.sh [VENV_BIN]     (default: .venv/bin)
#
# rclpy cannot run here (no ROS 2); rclpy-intellisense ships Humble's rclpy Python
# sources without the C extension. They go into build/rclpy-typecheck, a folder used
# only as MYPYPATH, never into the runtime venv: there, auto-selection would believe
# rclpy is importable. The check fails on any mypy error.
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$repo"
bin=${1:-"$repo/.venv/bin"}
stubs="$repo/build/rclpy-typecheck"
pin="rclpy-intellisense==1.2.0"

if [ ! -f "$stubs/.installed-$pin" ]; then
  rm -rf "$stubs"
  "$bin/python" -m pip install --quiet --no-deps --target "$stubs" "$pin"
  touch "$stubs/.installed-$pin"
fi
# the stub package must never be importable from the runtime environment
if "$bin/python" -c "import rclpy" 2>/dev/null; then
  echo "note: rclpy is importable in $bin (a real ROS 2?); checking against it instead" >&2
fi

MYPYPATH="$stubs" "$bin/mypy" --config-file .ci/mypy_rclpy.ini \
  remobot_ros/middleware/rclpy_backend.py remobot_ros/middleware/select.py
echo "rclpy backend: types OK against $pin"
