#!/usr/bin/env bash
# Sets up everything the project needs, from a fresh clone, and builds the colcon workspace.
#   - ROS 2 Jazzy from apt already sourced (ROS_DISTRO=jazzy): a venv of the Python that ROS
#     was built for (3.12 on Jazzy) that sees the system site-packages gets only the project's
#     Python dependencies, less numpy, OpenCV and PyYAML (the system's, which cv_bridge and the
#     ROS tools are built against, must not be shadowed: rosdep installs them); colcon builds
#     against /opt/ros.
#   - otherwise: a venv gets the pinned ROS 2 Jazzy wheel set from PyPI plus the Python deps,
#     and the wheels' CMake files are repaired (see shared notes: hard-coded build paths).
# Idempotent: each step leaves a stamp keyed on its inputs, so a second run takes seconds.
# Used by tools/test.sh and tools/demo.sh (through tools/prepare.sh); can be run on its own.
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
WS="$ROOT/ros_ws"
VENV="$WS/.venv"
REQ="$ROOT/requirements.txt"
# A shell that sourced tools/env.sh has this venv on PATH and ROS_DISTRO set by it: undo that,
# so the venv is built from the machine's Python and the wheels are not taken for an apt ROS.
PATH=$(printf '%s' "$PATH" | tr ':' '\n' | grep -vxF "$VENV/bin" | paste -sd: -)
if [ "${_PA_WHEELS:-0}" = 1 ]; then unset ROS_DISTRO AMENT_PREFIX_PATH CMAKE_PREFIX_PATH _PA_WHEELS; fi
PYTHON=${PYTHON:-python3}

say() { printf '[setup] %s\n' "$*"; }
die() { printf '[setup] ERROR: %s\n' "$*" >&2; exit 1; }

# --- 1. the machine: fail early, naming the missing piece -----------------------------------
command -v "$PYTHON" >/dev/null || die "no '$PYTHON' found: install CPython 3.10-3.13 (or set PYTHON=/path/to/python3)"
pyver=$("$PYTHON" -c 'import sys; print("%d.%d" % sys.version_info[:2])')
case "$pyver" in
  3.10|3.11|3.12|3.13) ;;
  *) die "Python $pyver is not supported: the ROS 2 Jazzy wheels exist for CPython 3.10 to 3.13 (set PYTHON=...)" ;;
esac
"$PYTHON" -c 'import venv, ensurepip' 2>/dev/null \
  || die "Python $pyver lacks venv/ensurepip: install the python3-venv package"
"$PYTHON" -c 'import sysconfig, os, sys; sys.exit(not os.path.exists(os.path.join(sysconfig.get_paths()["include"], "Python.h")))' \
  || die "the Python $pyver headers (Python.h) are missing: install python3-dev"
command -v cmake >/dev/null || die "no 'cmake' found: install cmake (3.22 or newer)"
command -v make >/dev/null || die "no 'make' found: install make"
{ command -v cc >/dev/null || command -v gcc >/dev/null; } || die "no C compiler found: install gcc (build-essential)"
{ command -v c++ >/dev/null || command -v g++ >/dev/null; } || die "no C++ compiler found: install g++ (build-essential)"
[ "$(uname -m)" = x86_64 ] || [ "${ROS_DISTRO:-}" = jazzy ] \
  || die "the ROS 2 Jazzy PyPI wheels are x86_64 only; on $(uname -m) source a ROS 2 Jazzy install first"

APT_ROS=0
if [ "${ROS_DISTRO:-}" = jazzy ] && [ -n "${AMENT_PREFIX_PATH:-}" ]; then
  APT_ROS=1
  say "ROS 2 Jazzy is sourced (AMENT_PREFIX_PATH=$AMENT_PREFIX_PATH): building against it"
  # rclpy's C extension is built for one Python: the venv (and so every node) must run that one.
  ros_rclpy=$(IFS=:; for prefix in $AMENT_PREFIX_PATH; do ls -d "$prefix"/lib/python3.*/site-packages/rclpy 2>/dev/null || true; done | head -n 1)
  [ -n "$ros_rclpy" ] || die "no rclpy under AMENT_PREFIX_PATH ($AMENT_PREFIX_PATH): install ros-jazzy-rclpy, or open a clean shell to use the PyPI wheels"
  ros_py=$(printf '%s' "$ros_rclpy" | sed -E 's#.*/lib/python(3\.[0-9]+)/site-packages/rclpy#\1#')
  [ "$pyver" = "$ros_py" ] \
    || die "this ROS 2 Jazzy install was built for Python $ros_py ($ros_rclpy), but $PYTHON is Python $pyver: run with PYTHON=/usr/bin/python$ros_py"
  "$PYTHON" -c 'import numpy, cv2, yaml' 2>/dev/null \
    || die "the system's numpy, OpenCV or PyYAML is missing: rosdep install --from-paths src --ignore-src -y (or apt install python3-numpy python3-opencv python3-yaml)"
  "$PYTHON" -c 'import importlib.util as u; exit(u.find_spec("colcon.__main__") is None)' 2>/dev/null \
    || die "colcon is missing: apt install python3-colcon-common-extensions"
elif [ -n "${ROS_DISTRO:-}" ] && [ "${ROS_DISTRO}" != jazzy ]; then
  die "ROS_DISTRO=$ROS_DISTRO is sourced; this project targets Jazzy: open a clean shell or source Jazzy"
fi

stamp_of() { cat "$@" | sha256sum | cut -c1-16; }

# --- 2. the virtual environment and the pinned packages -------------------------------------
req_key="$(stamp_of "$REQ")-py$pyver-apt$APT_ROS"
if [ -f "$WS/.setup-stamp-venv" ] && [ "$(cat "$WS/.setup-stamp-venv")" = "$req_key" ] && [ -x "$VENV/bin/python" ]; then
  say "virtual environment up to date ($VENV)"
else
  say "creating the virtual environment $VENV (Python $pyver)"
  rm -rf "$VENV"
  if [ "$APT_ROS" = 1 ]; then
    "$PYTHON" -m venv --system-site-packages "$VENV"
    # Only the project's Python dependencies: apt already provides the ROS section, and the
    # system's numpy, OpenCV and PyYAML stay the ones imported (--no-deps: the list is complete).
    sed -n '/^# --- project Python dependencies/,$p' "$REQ" \
      | grep -viE '^(numpy|opencv-python-headless|PyYAML)==' > "$WS/.req-python.txt"
    req_file="$WS/.req-python.txt" pip_deps=--no-deps
  else
    "$PYTHON" -m venv "$VENV"
    req_file="$REQ" pip_deps=
  fi
  say "installing the pinned packages from $(basename "$REQ") (first time: a minute or two)"
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check $pip_deps -r "$req_file" \
    || die "pip could not install the pinned requirements (see the pip output above)"
  if [ "$APT_ROS" = 0 ]; then
    # The wheels' exported CMake targets name the wheel builder's interpreter paths; point them
    # at this interpreter, or CMake stops with "Imported target ... includes non-existent path".
    py_inc=$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')
    np_inc=$("$VENV/bin/python" -c 'import numpy; print(numpy.get_include())')
    say "repairing the wheels' CMake include paths -> $py_inc, $np_inc"
    grep -rlE '/opt/python/cp3[0-9]+-cp3[0-9]+' "$VENV/share" --include='*.cmake' 2>/dev/null \
      | while read -r f; do
          sed -i -E \
            -e "s#/opt/python/cp3[0-9]+-cp3[0-9]+/lib/python3\.[0-9]+/site-packages/numpy/_core/include#$np_inc#g" \
            -e "s#/opt/python/cp3[0-9]+-cp3[0-9]+/include/python3\.[0-9]+#$py_inc#g" "$f"
        done
    if grep -rqE '/opt/python/cp3' "$VENV/share" --include='*.cmake'; then
      die "some CMake files still name /opt/python/...: the wheel layout changed; see $VENV/share"
    fi
  fi
  rm -f "$WS/.setup-stamp-build"
  echo "$req_key" > "$WS/.setup-stamp-venv"
fi

# --- 3. the colcon workspace ----------------------------------------------------------------
# shellcheck source=/dev/null
source "$ROOT/tools/env.sh" --no-workspace
# Rebuild only when the build can change: with --symlink-install, edits to Python modules and
# data files are live, so the key is the list of files plus the contents of the build inputs.
src_key=$(cd "$ROOT" && { find src -type f -not -path '*/__pycache__/*' -not -name '*.pyc' | LC_ALL=C sort;
  find src -type f \( -name package.xml -o -name setup.py -o -name setup.cfg -o -name CMakeLists.txt \
    -o -name '*.msg' -o -name '*.srv' -o -name '*.action' \) | LC_ALL=C sort | xargs cat; } \
  | sha256sum | cut -c1-16)
if [ -f "$WS/.setup-stamp-build" ] && [ "$(cat "$WS/.setup-stamp-build")" = "$src_key" ] && [ -f "$WS/install/setup.bash" ]; then
  say "workspace build up to date ($WS/install)"
else
  say "colcon build in $WS"
  # --symlink-install: Python edits take effect without a rebuild. flock: concurrent set-ups
  # (parallel test runs) must not build the same workspace at once. colcon runs under the
  # venv's interpreter, which it builds the Python packages with: their executables' shebangs
  # name the venv (the system colcon would write /usr/bin/python3, which lacks pybullet).
  (cd "$WS" && flock "$WS/.build.lock" "$VENV/bin/python" -m colcon build --symlink-install --base-paths "$ROOT/src" \
      --event-handlers console_cohesion- summary+ --cmake-args -DBUILD_TESTING=OFF -Wno-dev) \
    || die "colcon build failed: see the output above and $WS/log/latest_build"
  echo "$src_key" > "$WS/.setup-stamp-build"
fi
# --- 4. a browser for the operator console's system test (tests/test_console.py) ------------
# Debian's chromium, driven over its DevTools protocol: nothing downloaded by a test library.
if ! command -v chromium >/dev/null && ! command -v chromium-browser >/dev/null; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    say "installing Debian's chromium (the console's browser test)"
    { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium; } \
      >/dev/null || die "apt-get could not install chromium (needed by tests/test_console.py)"
  else
    say "WARNING: no chromium found and not root: tests/test_console.py will be skipped (apt install chromium)"
  fi
fi
say "ready: source tools/env.sh to use the workspace in this shell"
