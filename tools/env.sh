# Source this file (bash) to use the project's environment in the current shell:
#   source tools/env.sh            # venv + ROS 2 Jazzy + the built workspace
#   source tools/env.sh --no-workspace   # venv + ROS 2 only (used by setup.sh before building)
# It does not build anything: run tools/setup.sh first.
_pa_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
_pa_venv="$_pa_root/ros_ws/.venv"
if [ ! -x "$_pa_venv/bin/python" ]; then
  echo "[env] $_pa_venv is missing: run tools/setup.sh first" >&2
  return 1 2>/dev/null || exit 1
fi
export VIRTUAL_ENV="$_pa_venv"
case ":$PATH:" in *":$_pa_venv/bin:"*) ;; *) export PATH="$_pa_venv/bin:$PATH" ;; esac
if [ "${ROS_DISTRO:-}" != jazzy ] || [ -z "${AMENT_PREFIX_PATH:-}" ] || [ "${_PA_WHEELS:-0}" = 1 ]; then
  # ROS 2 from the venv's wheels: the ament index and CMake configs live at the venv root.
  export _PA_WHEELS=1 ROS_DISTRO=jazzy ROS_VERSION=2 ROS_PYTHON_VERSION=3
  case ":${AMENT_PREFIX_PATH:-}:" in *":$_pa_venv:"*) ;; *) export AMENT_PREFIX_PATH="$_pa_venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;; esac
  case ":${CMAKE_PREFIX_PATH:-}:" in *":$_pa_venv:"*) ;; *) export CMAKE_PREFIX_PATH="$_pa_venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}" ;; esac
fi
export RMW_IMPLEMENTATION=${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}
if [ "${1:-}" != --no-workspace ]; then
  if [ -f "$_pa_root/ros_ws/install/setup.bash" ]; then
    # shellcheck source=/dev/null
    source "$_pa_root/ros_ws/install/setup.bash"
  else
    echo "[env] the workspace is not built: run tools/setup.sh" >&2
    return 1 2>/dev/null || exit 1
  fi
fi
unset _pa_root _pa_venv
