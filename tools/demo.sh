#!/usr/bin/env bash
# The README's demo command: set up if needed, start the whole graph headless (simulator,
# tracker, fitter, align server), align the peg with the default scene's target hole (start
# ~100 mm away, as in the paper) and insert it, then print the positions table, the simulator's
# verdict and where the figures are. Everything it starts is stopped when it ends (Ctrl-C too).
#   bash tools/demo.sh                      the default scene
#   bash tools/demo.sh -p puma_sim_node.seed=3 [-- align_client options...]
#   bash tools/demo.sh --preset realistic   the realistic scene and camera (any launcher option works)
#   bash tools/demo.sh --record run1        also record the run into the rosbag2 bag run1/
#   bash tools/demo.sh --console            the graph and the operator console (motion enabled, on the
#                                           simulator) at http://127.0.0.1:8080/, until Ctrl-C: click a hole
set -euo pipefail
# shellcheck source=tools/prepare.sh
source "$(dirname "${BASH_SOURCE[0]}")/prepare.sh"  # sets ROOT, sets up, takes the environment
# A DDS domain of its own, discovery on this machine only: no cross-talk with other ROS nodes.
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-77} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
unset ROS_LOCALHOST_ONLY
OUT="$ROOT/out/demo"
rm -rf "$OUT" && mkdir -p "$OUT"
launcher_args=()
record=""
console=0
while [ $# -gt 0 ] && [ "$1" != -- ]; do
  if [ "$1" = --console ]; then console=1; shift; continue; fi
  if [ "$1" = --record ]; then
    [ $# -ge 2 ] || { echo "[demo] ERROR: --record needs a bag path" >&2; exit 2; }
    record=$(realpath -m "$2"); shift 2; continue
  fi
  launcher_args+=("$1"); shift
done
if [ -n "$record" ] && [ -e "$record" ]; then
  echo "[demo] ERROR: $record exists already: choose a new bag path" >&2; exit 2
fi
[ "${1:-}" = -- ] && shift
lib() { echo "$ROOT/ros_ws/install/$1/lib/$1/$2"; }  # where `ros2 run <package> <executable>` looks
if [ "$console" = 1 ]; then
  [ -z "$record" ] || { echo "[demo] ERROR: --record goes with an alignment run, not with --console" >&2; exit 2; }
  [ $# -eq 0 ] || { echo "[demo] ERROR: align_client options ($*) go with an alignment run, not with --console" >&2; exit 2; }
  echo "[demo] starting the graph and the operator console (logs in $OUT/logs): open the address below," \
       "click a hole to align with it; Ctrl-C stops everything"
  exec "$(lib peg_align_bringup launcher)" --log-dir "$OUT/logs" --console -p console.enable_motion=true \
    "${launcher_args[@]}"
fi
echo "[demo] starting the graph (logs in $OUT/logs) and aligning with the target hole"
client=("$(lib peg_align_control align_client)" --sim-target --sim-truth --figures "$OUT/figures" --json "$OUT/result.json" "$@")
if [ -z "$record" ]; then
  exec "$(lib peg_align_bringup launcher)" --log-dir "$OUT/logs" "${launcher_args[@]}" -- "${client[@]}"
fi
# The recorder is one more process against the graph: started first (topic discovery takes a
# second or two), stopped with SIGINT after the client, which closes the bag complete.
echo "[demo] recording the run into $record"
exec "$(lib peg_align_bringup launcher)" --log-dir "$OUT/logs" "${launcher_args[@]}" -- bash -c \
  '"$1" -o "$2" & rec=$!; sleep 3; "${@:3}"; code=$?; kill -INT $rec; wait $rec; exit $code' \
  _ "$(lib peg_align_bag_tools bag_record)" "$record" "${client[@]}"
