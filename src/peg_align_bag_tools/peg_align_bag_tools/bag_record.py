"""bag_record: record topics into a rosbag2 bag (mcap + zstd chunks by default, or sqlite3).

    bag_record -o run1                          # the default topics (below)
    bag_record -o run1 --topics /joint_states /clock --storage sqlite3 --compression none

Wiring only; bag_io writes. Types are discovered from the graph, and a topic that appears late
is picked up when it does (polled). Messages are taken serialized (raw=True) and written as
they are: no deserialization. Each connection stores the QoS its publishers offer, and the
subscription adapts to them as `ros2 bag record` does (best effort if any publisher is,
transient local only if all are). Bag timestamps are the receive time on the system clock
(`ros2 bag record`'s default); sim time is in the recorded /clock and the header stamps.
SIGINT or SIGTERM closes the bag, complete and readable, and exits 0. Every half second the
bag is checkpointed (bag_io.BagWriter.checkpoint): a recorder killed with SIGKILL, or a power
loss, leaves a bag from which bag_reindex (or bag_play, which does the same) recovers every
message up to the last checkpoint.

The alignment's defaults are its feedback, its goal status, and /align/result, where
align_server publishes (latched) every finished goal's result, the action's get_result reply
being a service, not a topic.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import threading
import time
from collections.abc import Iterable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from peg_align_bag_tools import bag_io
from peg_align_common import contract, vision_names
from peg_align_common.node_support import BAD_PARAMETERS_EXIT, init_rclpy, user_args
from peg_align_control import names as control_names

READY = 'bag_record ready'
DEFAULT_TOPICS = (
    contract.IMAGE_TOPIC, contract.JOINT_STATES_TOPIC, contract.CLOCK_TOPIC, contract.TOOL_POSE_TOPIC,
    vision_names.FEATURE_TOPIC, vision_names.ELLIPSE_TOPIC,
    control_names.ALIGN_ACTION + '/_action/feedback', control_names.ALIGN_ACTION + '/_action/status',
    control_names.RESULT_TOPIC,
)
SUBSCRIPTION_DEPTH = 100
DISCOVERY_PERIOD_S = 0.2


def message_class(msgtype: str) -> type:
    """The rclpy message class of 'pkg/msg/Name' (also pkg/action/Name_FeedbackMessage etc.)."""
    try:
        pkg, kind, name = msgtype.split('/')
        module = importlib.import_module(f'{pkg}.{kind}')
    except (ValueError, ImportError):
        raise bag_io.UnknownType(f'no Python message module for {msgtype!r}: is its package built '
                                 f'and sourced?') from None
    cls = getattr(module, name, None)
    if cls is None and '_' in name:  # action-derived: Align_FeedbackMessage -> Align.Impl.FeedbackMessage
        base, part = name.split('_', 1)
        owner = getattr(module, base, None)
        cls = getattr(owner, part, None) or getattr(getattr(owner, 'Impl', None), part, None)
    if cls is None:
        raise bag_io.UnknownType(f'{msgtype!r} is not in {pkg}.{kind}')
    return cls


def qos_profile(offered: bag_io.PlaybackQos, depth: int | None = None) -> QoSProfile:
    """The rclpy profile for a topic's recorded publishers (bag_io.playback_qos)."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=offered.depth if depth is None else depth,
        reliability=ReliabilityPolicy.BEST_EFFORT if offered.best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if offered.transient_local else DurabilityPolicy.VOLATILE)


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog='bag_record', description=__doc__.split('\n')[0])
    parser.add_argument('-o', '--output', required=True, help='bag folder to create (must not exist)')
    parser.add_argument('--topics', nargs='+', default=list(DEFAULT_TOPICS), metavar='TOPIC',
                        help='topics to record (default: %(default)s)')
    parser.add_argument('--storage', choices=bag_io.STORAGES, default='mcap')
    parser.add_argument('--compression', choices=bag_io.COMPRESSIONS, default='zstd',
                        help='zstd: per chunk for mcap, per message for sqlite3')
    return parser.parse_args(argv)


class BagRecorder(Node):
    def __init__(self, writer: bag_io.BagWriter, topics: Iterable[str]):
        super().__init__('bag_record')
        self._writer = writer
        self._waiting = list(dict.fromkeys(topics))
        self._recordings = []
        self.create_timer(DISCOVERY_PERIOD_S, self._discover)
        self.create_timer(bag_io.CHECKPOINT_PERIOD_S, self._checkpoint)
        self.get_logger().info(f'{READY}: {writer.path} ({len(self._waiting)} topics wanted)')

    def _checkpoint(self) -> None:
        try:
            self._writer.checkpoint()
        except OSError as err:  # a full disk: say so, keep recording into the buffers
            self.get_logger().error(f'checkpoint of {self._writer.path} failed: {err}',
                                    throttle_duration_sec=10.0)

    def _discover(self) -> None:
        if not self._waiting:
            return
        graph = dict(self.get_topic_names_and_types())
        for topic in list(self._waiting):
            publishers = self.get_publishers_info_by_topic(topic) if topic in graph else []
            if not publishers:
                continue  # QoS (and the type a publisher uses) known only once one exists
            msgtype = publishers[0].topic_type
            try:
                cls = message_class(msgtype)
                self._writer.add_topic(topic, msgtype, [bag_io.qos_from_endpoint(p.qos_profile)
                                                        for p in publishers])
            except bag_io.BagError as err:
                self.get_logger().error(f'{topic}: not recorded: {err}')
                self._waiting.remove(topic)
                continue
            offered = bag_io.playback_qos(self._writer.connections[topic].ext.offered_qos_profiles)
            qos = qos_profile(offered, depth=SUBSCRIPTION_DEPTH)
            self._recordings.append(self.create_subscription(
                cls, topic, lambda data, t=topic: self._writer.write(t, time.time_ns(), data), qos,
                raw=True))
            self._waiting.remove(topic)
            self.get_logger().info(f'recording {topic} ({msgtype}, {len(publishers)} publisher(s))')

    def summary(self) -> str:
        counts = ', '.join(f'{t} {n}' for t, n in self._writer.counts.items())
        missing = f'; never appeared: {", ".join(self._waiting)}' if self._waiting else ''
        return f'bag_record closed {self._writer.path}: {counts or "no topics"}{missing}'


def main(args: list[str] | None = None) -> int:
    argv = user_args(sys.argv if args is None else args)
    if argv is None:
        return BAD_PARAMETERS_EXIT
    options = parse_args(argv)
    # Own SIGINT/SIGTERM handling: the signal only ends the spin loop, and the bag is closed
    # while the context is still valid (rclpy's handlers shut the context down under a running
    # spin, which can end it in an RCLError instead of a clean exit).
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    if not init_rclpy(args, signal_handler_options=SignalHandlerOptions.NO):
        return BAD_PARAMETERS_EXIT
    try:  # after rclpy: bad ROS arguments leave no empty bag behind
        writer = bag_io.BagWriter(options.output, options.storage, options.compression)
    except bag_io.BagError as err:
        print(f'bag_record: error: {err}', file=sys.stderr)
        rclpy.try_shutdown()
        return BAD_PARAMETERS_EXIT
    node = None
    try:
        node = BagRecorder(writer, options.topics)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        writer.close()  # first: the bag is what the user wants
        if node is not None:
            print(node.summary(), flush=True)
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
