"""Entry point of `ros2 run puma_sim puma_sim_node`: every node's main (node_support.run_node).

The node itself is sim_node.PumaSimNode; it is imported inside main() so that a SIGINT or
SIGTERM during the (second-long) imports still ends the process with 0 and no traceback.
"""

import signal
import sys


def _exit_quietly(_signum, _frame):
    sys.exit(0)


def main(args: list[str] | None = None) -> None:
    signal.signal(signal.SIGINT, _exit_quietly)
    signal.signal(signal.SIGTERM, _exit_quietly)
    from peg_align_common.node_support import run_node
    from puma_sim.sim_node import PumaSimNode

    signal.signal(signal.SIGINT, signal.default_int_handler)  # rclpy installs its own handlers
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    sys.exit(run_node(PumaSimNode, args, threads=3))


if __name__ == '__main__':
    main()
