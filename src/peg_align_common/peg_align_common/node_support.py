"""Wiring shared by the nodes: parameters with descriptors and ranges, throttled warnings, main(),
service calls that survive a lost first response."""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import MISSING, dataclass, fields
from typing import TYPE_CHECKING, Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future

if TYPE_CHECKING:
    from builtin_interfaces.msg import Time
    from rclpy.client import Client
    from rclpy.impl.rcutils_logger import RcutilsLogger
    from rclpy.node import Node

BAD_PARAMETERS_EXIT = 2

# The newest message kept for a subscriber that joins later (a result, the self-mask).
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
# /rosout as a reader of another node's log needs it: rcl's publisher keeps a transient-local history,
# so a refusal logged just before the reader matched still arrives.
ROSOUT_READER = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)


@dataclass(frozen=True)
class Spec:
    name: str
    default: object
    description: str
    low: float | None = None
    high: float | None = None
    step: int = 0  # integer parameters only: 2 with an odd low keeps values odd
    read_only: bool = False


@dataclass(frozen=True)
class Described:
    """A parameter taken from a field of a config dataclass: all but its default, which is the field's."""
    description: str
    low: float | None = None
    high: float | None = None
    step: int = 0
    read_only: bool = False


def config_specs(config_cls: type, described: Mapping[str, Described], prefix: str = '') -> tuple[Spec, ...]:
    """One parameter per field of `config_cls`, named prefix + field name, its default the field's.

    The dataclass is the one source of the defaults; `described` must describe every field and
    nothing else (ValueError naming the difference otherwise)."""
    names = [f.name for f in fields(config_cls)]
    missing, extra = sorted(set(names) - set(described)), sorted(set(described) - set(names))
    if missing or extra:
        raise ValueError(f'{config_cls.__name__}: parameters not described: {missing}, '
                         f'described but not fields: {extra}')
    specs = []
    for f in fields(config_cls):
        if f.default is MISSING:
            raise ValueError(f'{config_cls.__name__}.{f.name} has no plain default to declare')
        d = described[f.name]
        specs.append(Spec(prefix + f.name, f.default, d.description, d.low, d.high, d.step, d.read_only))
    return tuple(specs)


def declare(node: Node, specs: Iterable[Spec]) -> dict:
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

    def __init__(self, logger: RcutilsLogger, period_s: float = 5.0):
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


def relative(name: str) -> str:
    """A name as the nodes create it: relative, so that a namespace (`__ns:=`, PushRosNamespace,
    two cells on one network) applies. The constants spell the names in the root namespace,
    which is what a bag records and what the docs show."""
    return name.lstrip('/')


def private(name: str) -> str:
    """A node's own interface ('/tracker/select' on node 'tracker') as it creates it: '~/select'."""
    return '~/' + name.rsplit('/', 1)[1]


# Simulated time starts near 0 and wall time is near 1.8e9 s: a gap this large is two clocks.
TIME_BASE_GAP_S = 1e6


class TimeBaseCheck:
    """Says once per topic, in one log line, when a topic's stamps and this node's clock are on
    different time bases (a simulator's /clock against the wall). The usual cause is a node
    started by hand (`ros2 run`) without `use_sim_time:=true` while the simulator runs: stamps
    then never match the node's clock, and goals would time out with no other hint."""

    def __init__(self, node: Node):
        self._node, self._told = node, set()

    def check(self, stamp: Time, topic: str) -> None:
        if topic in self._told:
            return
        stamped = stamp.sec + stamp.nanosec * 1e-9
        now = self._node.get_clock().now().nanoseconds * 1e-9
        if stamped == 0.0 or abs(now - stamped) < TIME_BASE_GAP_S:
            return
        self._told.add(topic)
        sim = bool(self._node.get_parameter('use_sim_time').value)
        if not sim and stamped < now:
            fix = 'its publisher runs on simulated time (/clock): start this node with -p use_sim_time:=true'
        elif sim and stamped > now:
            fix = 'its publisher runs on wall time: start this node with -p use_sim_time:=false'
        else:
            fix = "check the publisher's clock"
        topic = self._node.resolve_topic_name(relative(topic))
        self._node.get_logger().error(
            f'{topic} is stamped {stamped:.1f} s but this node\'s clock reads {now:.1f} s '
            f'(use_sim_time is {str(sim).lower()}): two different clocks, so stamps will not match; {fix}')


RESEND_S = 1.5


def call_with_resend(client: Client, request: object, timeout_s: float,
                     wait: Callable[[object, float], bool], resend_s: float | None = RESEND_S) -> Any:
    """client.call_async(request) and wait for the answer: the response, or TimeoutError after timeout_s.

    `wait(future, seconds) -> bool` waits for a future: on an event set by an executor spinning
    in another thread, or by spinning the node itself.

    Why resend: a client is "ready" once the server's request reader has matched it, but the
    server's response writer may not yet have matched the client's response reader; the rmw then
    drops the response ("failed to send response (timeout)"). That happens on a fresh client and
    again on an old one whose server was restarted (a respawned tracker), so an unanswered
    request is sent again after resend_s, then after twice that, and so on, the earlier ones
    left pending: a server that is only slow (a loaded machine) answers the first, and that
    answer is taken, while the doubling keeps a slow server from being flooded. The server may
    run the request more than once: resend_s=None for a request that must not run twice.
    """
    deadline = time.monotonic() + timeout_s
    answered = Future()  # done with the first response to any of the requests
    pending: list = []

    def send():
        future = client.call_async(request)
        future.add_done_callback(lambda done: answered.done() or answered.set_result(done.result()))
        pending.append(future)

    try:
        send()
        interval = resend_s
        while True:
            left = max(0.0, deadline - time.monotonic())
            wait(answered, left if interval is None else min(left, interval))
            if answered.done():
                return answered.result()
            if interval is None or time.monotonic() >= deadline:
                raise TimeoutError(f'service {client.srv_name}: no answer within {timeout_s:g} s '
                                   f'({len(pending)} request{"s" if len(pending) > 1 else ""} sent)')
            send()
            interval *= 2
    finally:
        for future in pending:
            if not future.done():
                client.remove_pending_request(future)


# rcl refuses ROS arguments it cannot parse (an unreadable parameters file, a list of mixed
# types, a malformed remap) with an RCLError, a RuntimeError: one line on stderr, not a traceback.

def _bad_ros_arguments(err: Exception) -> None:
    text = ' '.join(str(err).split())
    if 'SECURITY' in text:  # rcl's SROS2 checks (ROS_SECURITY_*, docs/security.md)
        print(f'ERROR: ROS security refused to start: {text}', file=sys.stderr)
    else:
        print(f'ERROR: bad ROS arguments: {text}', file=sys.stderr)


def init_rclpy(args: list[str] | None = None, **kwargs: Any) -> bool:
    """rclpy.init(); False (said on stderr) when rcl cannot parse the ROS arguments."""
    import rclpy

    try:
        rclpy.init(args=args, **kwargs)
    except RuntimeError as err:
        _bad_ros_arguments(err)
        return False
    return True


def user_args(argv: list[str]) -> list[str] | None:
    """argv (program name first) without its ROS arguments; None (said on stderr) when rcl
    cannot parse them."""
    import rclpy.utilities

    try:
        return rclpy.utilities.remove_ros_args(argv)[1:]
    except RuntimeError as err:
        _bad_ros_arguments(err)
        return None


def run_node(make_node: Callable[[], Node], args: list[str] | None = None, threads: int = 1) -> int:
    """A node's main(): init, construct, spin until Ctrl-C or shutdown, clean up; the exit code.

    A parameter refused at start-up (out of range, wrong type, inconsistent) is one line on
    stderr and exit code 2, not a traceback.
    """
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor

    if not init_rclpy(args):
        return BAD_PARAMETERS_EXIT
    node = None
    try:
        # The executor first: a SIGTERM right after the node's ready line must not land in its
        # construction (rclpy's handler invalidates the context a half-made executor needs).
        executor = MultiThreadedExecutor(num_threads=threads) if threads > 1 else SingleThreadedExecutor()
        try:
            node = make_node()
        except (ParameterException, ValueError) as err:
            print(f'ERROR: bad parameter: {err}', file=sys.stderr)
            return BAD_PARAMETERS_EXIT
        except RuntimeError as err:  # rcl refused the node (e.g. an rmw without DDS-Security)
            if not rclpy.ok():
                return 0  # a SIGTERM during start-up
            print(f'ERROR: the node could not be created: {" ".join(str(err).split())}', file=sys.stderr)
            return 1
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        # SIGTERM: rclpy's handler shuts the context down under a running spin, which can end in
        # an RCLError ('the given context is not valid') rather than ExternalShutdownException.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
