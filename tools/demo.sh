#!/usr/bin/env bash
# The README's demo command: set up if needed, start the whole graph headless (simulator,
# tracker, fitter, align server), align the peg with the default scene's target hole (start
# ~100 mm away, as in the paper) and insert it, then print the positions table, the simulator's
# verdict and where the figures are. Everything it starts is stopped when it ends (Ctrl-C too).
#   bash tools/demo.sh                      the default scene
#   bash tools/demo.sh -p puma_sim_node.seed=3 [-- align_client options...]
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$ROOT/tools/setup.sh"
set +u
# shellcheck source=/dev/null
source "$ROOT/tools/env.sh"
set -u
# A DDS domain of its own, discovery on this machine only: no cross-talk with other ROS nodes.
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-77} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
unset ROS_LOCALHOST_ONLY
OUT="$ROOT/out/demo"
rm -rf "$OUT" && mkdir -p "$OUT"
launcher_args=()
while [ $# -gt 0 ] && [ "$1" != -- ]; do launcher_args+=("$1"); shift; done
[ "${1:-}" = -- ] && shift
BIN="$ROOT/ros_ws/install/peg_align_control/lib/peg_align_control"
echo "[demo] starting the graph (logs in $OUT/logs) and aligning with the target hole"
exec "$BIN/launcher" --log-dir "$OUT/logs" "${launcher_args[@]}" -- \
  "$BIN/align_client" --sim-target --sim-truth --figures "$OUT/figures" --json "$OUT/result.json" "$@"
