#!/usr/bin/env bash
# The README's test command: sets everything up (tools/setup.sh), then runs the unit tests of
# every package (no ROS running) and the system tests in tests/ (real node processes over DDS).
# Extra arguments go to pytest, e.g. tools/test.sh -k ellipse
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$ROOT/tools/setup.sh"
set +u
# shellcheck source=/dev/null
source "$ROOT/tools/env.sh"
set -u
cd "$ROOT"
echo "[test] ruff check src tests benchmarks tools"
ruff check src tests benchmarks tools
echo "[test] pytest"
exec python -m pytest "$@"
