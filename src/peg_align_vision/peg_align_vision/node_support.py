"""Wiring shared by the nodes: parameters with descriptors and ranges, throttled warnings, main()."""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

BAD_PARAMETERS_EXIT = 2


@dataclass(frozen=True)
class Spec:
    name: str
    default: object
    description: str
    low: float | None = None
    high: float | None = None
    step: int = 0  # integer parameters only: 2 with an odd low keeps values odd
    read_only: bool = False


def declare(node, specs) -> dict:
    """Declare every spec on the node; return {name: current value}."""
    values = {}
    for spec in specs:
        descriptor = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
        if spec.low is not None and isinstance(spec.default, bool):
            raise TypeError(f'{spec.name}: a bool has no range')
        if spec.low is not None and isinstance(spec.default, int):
            descriptor.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high),
                                                     step=spec.step)]
        elif spec.low is not None:
            descriptor.floating_point_range = [FloatingPointRange(from_value=float(spec.low),
                                                                  to_value=float(spec.high))]
        values[spec.name] = node.declare_parameter(spec.name, spec.default, descriptor).value
    return values


class ThrottledWarnings:
    """Log each distinct reason at once, then at most every period_s (per reason, wall clock).

    rclpy's throttle_duration_sec is per call site, which would hide a second, different
    reason (rgb8 then 16UC1) behind the first.
    """

    def __init__(self, logger, period_s: float = 5.0):
        self._logger, self._period_s = logger, period_s
        self._last: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}

    def warn(self, reason: str, key: str | None = None) -> None:
        key = key or reason
        now = time.monotonic()
        if now - self._last.get(key, -math.inf) < self._period_s:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return
        self._last[key] = now
        repeats = self._suppressed.pop(key, 0)
        note = f' ({repeats} more like this since the last report)' if repeats else ''
        self._logger.warning(reason + note)


def run_node(make_node, args=None, threads: int = 1) -> int:
    """A node's main(): init, construct, spin until Ctrl-C or shutdown, clean up; the exit code.

    A parameter refused at start-up (out of range, wrong type, inconsistent) is one line on
    stderr and exit code 2, not a traceback.
    """
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor

    rclpy.init(args=args)
    node = None
    try:
        try:
            node = make_node()
        except (ParameterException, ValueError) as err:
            print(f'ERROR: bad parameter: {err}', file=sys.stderr)
            return BAD_PARAMETERS_EXIT
        executor = MultiThreadedExecutor(num_threads=threads) if threads > 1 else SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
