"""Entry point of `ros2 run puma_sim puma_sim_node`: init, construct, spin, Jazzy shutdown.

The node itself is sim_node.PumaSimNode; it is imported inside main() so that a SIGINT or
SIGTERM during the (second-long) imports still ends the process with 0 and no traceback.
"""

import signal
import sys


def _exit_quietly(_signum, _frame):
    sys.exit(0)


def main(args=None):
    signal.signal(signal.SIGINT, _exit_quietly)
    signal.signal(signal.SIGTERM, _exit_quietly)
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor

    from peg_align_common.node_support import BAD_PARAMETERS_EXIT, init_rclpy
    from puma_sim.sim_node import PumaSimNode

    signal.signal(signal.SIGINT, signal.default_int_handler)  # rclpy installs its own handlers
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if not init_rclpy(args):
        sys.exit(BAD_PARAMETERS_EXIT)
    node, code = None, 0
    try:
        # The executor first: a SIGTERM right after the node's ready line must not land in its
        # construction (rclpy's handler invalidates the context a half-made executor needs).
        executor = MultiThreadedExecutor(num_threads=3)
        node = PumaSimNode()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, ParameterException) as err:  # bad parameters: say which, no traceback
        print(f'[puma_sim_node] ERROR: {err}', file=sys.stderr)
        code = 2
    except RuntimeError as err:
        if rclpy.ok():  # rcl refused the node (e.g. an rmw without DDS-Security)
            print(f'[puma_sim_node] ERROR: {err}', file=sys.stderr)
            code = 1
        # else: SIGTERM shut the context down under the spin (an RCLError): a clean exit
    finally:
        if node is not None:
            node.shutdown()
            node.destroy_node()
        rclpy.try_shutdown()
    sys.exit(code)


if __name__ == '__main__':
    main()
