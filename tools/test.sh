#!/usr/bin/env bash
# The README's test command: sets everything up (tools/setup.sh), then runs the unit tests of
# every package (no ROS running) and the system tests in tests/ (real node processes over DDS).
# Extra arguments go to pytest, e.g. tools/test.sh -k ellipse
set -euo pipefail
# shellcheck source=tools/prepare.sh
source "$(dirname "${BASH_SOURCE[0]}")/prepare.sh"  # sets ROOT, sets up, takes the environment
cd "$ROOT"
echo "[test] ruff check src tests benchmarks tools"
ruff check src tests benchmarks tools
echo "[test] mypy (the ROS-free cores, mypy.ini)"
mypy
echo "[test] pytest"
exec python -m pytest "$@"
