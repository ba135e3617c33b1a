# Sourced (bash) by tools/test.sh and tools/demo.sh under `set -euo pipefail`: sets ROOT to the
# repository, sets everything up (tools/setup.sh: idempotent, seconds when nothing changed) and
# takes the project's environment (tools/env.sh) into the calling script. A failure ends it.
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$ROOT/tools/setup.sh"
set +u  # the ROS setup scripts env.sh sources read unset variables
# shellcheck source=/dev/null
source "$ROOT/tools/env.sh"
set -u
