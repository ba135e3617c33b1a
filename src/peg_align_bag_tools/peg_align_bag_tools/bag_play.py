"""bag_play: replay a rosbag2 bag's topics with their original timing.

    bag_play tests/data/alignment_default          # all topics, real time
    bag_play BAG --rate 0.5 --topics /wrist_camera/image_raw /joint_states /clock --loop

Wiring only; bag_io reads. Messages go out serialized, as recorded, spaced by their bag
(receive) timestamps divided by --rate. Each topic is offered the QoS its recorded publishers
offered (bag_io.playback_qos: best effort for the camera's sensor-data images, transient local
for an action's status).

/clock, so that nodes on sim time follow the bag: when the bag has /clock (the simulator's, in
every bag this project records) it is republished as recorded, and nothing is synthesized: two
clock sources would fight. A bag without /clock gets one synthesized from the bag timestamps at
--clock-hz (`ros2 bag play --clock`'s behaviour). --clock none publishes no clock at all.

--start-paused, --pause-at NS..., and the services ~/pause and ~/resume (std_srvs/Trigger)
let a test interleave its own calls with the replay at exact points; --start-offset S and
--playback-until-nsec NS (`ros2 bag play`'s names) replay only part of the bag.

A missing, truncated or corrupt bag, or a type that cannot be resolved, is one line on stderr
and exit code 1; the bag is read through once before playing, so damage is found up front.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import threading
import time
from pathlib import Path

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from peg_align_bag_tools import bag_io, bag_recovery
from peg_align_bag_tools.bag_record import message_class, qos_profile
from peg_align_common import contract
from peg_align_common.node_support import BAD_PARAMETERS_EXIT, init_rclpy, user_args

READY = 'bag_play ready'
PLAYBACK_MIN_DEPTH = 200
CLOCK_TOPIC = contract.CLOCK_TOPIC


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog='bag_play', description=__doc__.split('\n')[0])
    parser.add_argument('bag', help='rosbag2 bag folder')
    parser.add_argument('--rate', type=float, default=1.0, help='playback speed factor (> 0)')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC', help='only these topics (default: all)')
    parser.add_argument('--loop', action='store_true', help='start over at the end, until stopped')
    parser.add_argument('--clock', choices=('auto', 'synthesize', 'none'), default='auto',
                        help="auto: republish the bag's /clock, or synthesize one if it has none")
    parser.add_argument('--clock-hz', type=float, default=100.0, help='rate of a synthesized /clock')
    parser.add_argument('--wait-subscribers-s', type=float, default=5.0,
                        help='before playing, wait up to this long until every topic has a subscriber '
                             '(DDS discovery takes a second or two; messages sent before are lost), s')
    parser.add_argument('--delay-s', type=float, default=0.3, help='then wait this long more, s')
    parser.add_argument('--start-paused', action='store_true', help='wait for ~/resume before playing')
    parser.add_argument('--pause-at', nargs='+', type=int, default=[], metavar='NS',
                        help='pause after the last message with bag timestamp <= NS (ns)')
    parser.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                        help="start this many seconds after the bag's first message")
    parser.add_argument('--playback-until-nsec', type=int, metavar='NS',
                        help='stop after the last message with bag timestamp <= NS (ns)')
    options = parser.parse_args(argv)
    if not options.rate > 0 or not options.clock_hz > 0:
        parser.error('--rate and --clock-hz must be > 0')
    if not 0.0 <= options.start_offset < float('inf'):
        parser.error('--start-offset must be a finite number of seconds >= 0')
    return options


class BagPlayer(Node):
    def __init__(self, reader: bag_io.BagReader, options: argparse.Namespace):
        super().__init__('bag_play')
        self._reader, self._options = reader, options
        topics = options.topics or sorted(reader.topics)
        unknown = sorted(set(topics) - set(reader.topics))
        if unknown:
            raise bag_io.BagError(f'not in the bag: {", ".join(unknown)} (it has '
                                  f'{", ".join(sorted(reader.topics))})')
        reader.resolve_types(topics)
        changed = reader.changed_types(topics)
        if changed and options.topics:
            raise bag_io.ChangedType('; '.join(changed.values()))
        for why in changed.values():  # all topics asked: play the rest
            self.get_logger().warning(f'not replayed: {why}')
        topics = [t for t in topics if t not in changed]
        self._topics = topics
        self._outputs = {t: self.create_publisher(message_class(reader.topics[t]), t, self._qos(t))
                         for t in topics}
        has_clock = CLOCK_TOPIC in topics
        self._synthesize = options.clock == 'synthesize' or (options.clock == 'auto' and not has_clock)
        if self._synthesize:
            self._clock = self.create_publisher(Clock, CLOCK_TOPIC, 10)
        self._resume = threading.Event()
        if not options.start_paused:
            self._resume.set()
        self.create_service(Trigger, '~/pause', self._on_pause)
        self.create_service(Trigger, '~/resume', self._on_resume)
        self.published = 0

    def _qos(self, topic: str):
        offered = bag_io.playback_qos(self._reader.qos(topic))
        if offered.transient_local:
            return qos_profile(offered)  # the latched state: as recorded
        # A deep history: a reliable subscriber that falls behind under load gets every message
        # late rather than losing some (a keep-last writer overwrites what is not yet acked).
        return qos_profile(offered, depth=max(offered.depth, PLAYBACK_MIN_DEPTH))

    def wait_for_subscribers(self, timeout_s: float) -> list[str]:
        """Wait until each publisher has a subscriber (or timeout); returns those still without."""
        deadline = time.monotonic() + timeout_s
        while True:
            lonely = [t for t, pub in self._outputs.items() if pub.get_subscription_count() == 0]
            if not lonely or time.monotonic() >= deadline:
                return lonely
            time.sleep(0.05)

    def _on_pause(self, request, response):
        self._resume.clear()
        response.success, response.message = True, 'paused'
        return response

    def _on_resume(self, request, response):
        self._resume.set()
        response.success, response.message = True, 'resumed'
        return response

    def _publish_clock(self, bag_ns: int) -> None:
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(bag_ns, 1_000_000_000)
        self._clock.publish(msg)

    def _wait_paused(self, reason: str) -> float:
        """Block while paused; returns the wall seconds spent."""
        if self._resume.is_set():
            return 0.0
        self.get_logger().info(f'bag_play paused {reason}')
        began = time.monotonic()
        while not self._resume.wait(0.1):
            if not rclpy.ok(context=self.context):
                raise KeyboardInterrupt
        self.get_logger().info('bag_play resumed')
        return time.monotonic() - began

    def _pause_at(self, pauses: list[int]) -> float:
        """Pause at the first of `pauses` (taken off it) until resumed; the wall seconds spent."""
        at_ns, k = pauses.pop(0), len(self._options.pause_at) - len(pauses)
        self._resume.clear()
        return self._wait_paused(f'at {at_ns} ns ({k}/{len(self._options.pause_at)})')

    def play_once(self) -> None:
        rate, until = self._options.rate, self._options.playback_until_nsec
        start_ns = self._reader.start_ns + round(self._options.start_offset * 1e9)
        pauses = sorted(self._options.pause_at)  # one before the start offset pauses at the start
        clock_period_s = 1.0 / self._options.clock_hz
        wall0 = time.monotonic() + self._wait_paused('at the start (--start-paused)')
        next_clock = wall0
        for msg in self._reader.messages(self._topics):
            if msg.timestamp_ns < start_ns:
                continue
            if until is not None and msg.timestamp_ns > until:
                while pauses and pauses[0] <= until:  # pauses after the last message played
                    self._pause_at(pauses)
                break
            while pauses and msg.timestamp_ns > pauses[0]:
                wall0 += self._pause_at(pauses)
                next_clock = time.monotonic()
            due = wall0 + (msg.timestamp_ns - start_ns) * 1e-9 / rate
            while True:
                now = time.monotonic()
                if self._synthesize and now >= next_clock:
                    self._publish_clock(start_ns + int((now - wall0) * rate * 1e9))
                    next_clock = max(next_clock + clock_period_s, now)
                if now >= due:
                    break
                wake = min(due, next_clock) if self._synthesize else due
                time.sleep(min(wake - now, 0.1))
                if not self._resume.is_set():
                    wall0 += self._wait_paused('(~/pause)')
                    due = wall0 + (msg.timestamp_ns - start_ns) * 1e-9 / rate
            self._outputs[msg.topic].publish(msg.data)
            self.published += 1
            if not rclpy.ok(context=self.context):
                raise KeyboardInterrupt


def open_bag(path: str) -> bag_io.BagReader:
    """The bag, verified. One bag_record was writing when it was killed (its metadata says so,
    and that process is gone) is first recovered as bag_reindex does, and that is said on
    stdout; any other unclosed bag is refused with the hint (its writer may be another tool)."""
    try:
        reader = bag_io.BagReader(path)
    except bag_io.BagNotClosed as err:
        if bag_io.recording_state(Path(path)) is None:
            raise
        print(f'bag_play: {err}', flush=True)
        recovery = bag_recovery.recover(path)  # refuses a bag still being recorded
        print(f'bag_play: recovered it as bag_reindex does: {recovery.describe()}', flush=True)
        reader = bag_io.BagReader(path)
    reader.verify()
    return reader


def _serve(executor, stop: threading.Event) -> None:
    with contextlib.suppress(ExternalShutdownException, KeyboardInterrupt):
        while not stop.is_set() and rclpy.ok(context=executor.context):
            executor.spin_once(timeout_sec=0.1)


def main(args: list[str] | None = None) -> int:
    argv = user_args(sys.argv if args is None else args)
    if argv is None:
        return BAD_PARAMETERS_EXIT
    options = parse_args(argv)
    try:
        reader = open_bag(options.bag)
    except bag_io.BagError as err:
        print(f'bag_play: error: {err}', file=sys.stderr)
        return 1
    if not init_rclpy(args):
        return BAD_PARAMETERS_EXIT
    node = None
    executor = SingleThreadedExecutor()
    began, loops, code = time.monotonic(), 0, 0
    stop, services = threading.Event(), None
    try:
        node = BagPlayer(reader, options)
        executor.add_node(node)
        services = threading.Thread(target=_serve, args=(executor, stop), daemon=True)
        services.start()  # ~/pause and ~/resume answer while the main thread plays
        lonely = node.wait_for_subscribers(options.wait_subscribers_s)
        if lonely:
            node.get_logger().info(f'no subscriber (yet) on {", ".join(lonely)}: playing anyway')
        time.sleep(options.delay_s)
        node.get_logger().info(f'{READY}: {reader.path}, {reader.message_count} messages, '
                               f'{reader.duration_s:.2f} s, rate {options.rate:g}')
        while True:
            node.play_once()
            loops += 1
            if not options.loop:
                break
    except bag_io.BagError as err:
        print(f'bag_play: error: {err}', file=sys.stderr)
        code = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            print(f'bag_play done: {node.published} messages published in {time.monotonic() - began:.2f} s '
                  f'(bag {reader.duration_s:.2f} s, rate {options.rate:g}, {loops} pass(es))', flush=True)
        stop.set()
        try:
            _close(services, executor, node, reader)
        except KeyboardInterrupt:  # a Ctrl-C while closing: finish closing, quietly
            with contextlib.suppress(Exception):
                _close(None, executor, node, reader)
    return code


def _close(services, executor, node, reader) -> None:
    if services is not None:
        services.join(2.0)
    executor.shutdown(timeout_sec=1.0)
    if node is not None:
        node.destroy_node()
    reader.close()
    rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
