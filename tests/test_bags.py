"""System tests of bag_record and bag_play as real processes, with synthetic traffic.

The test process plays the publishers (camera on sensor-data QoS, clock, joint states, features)
or the subscribers; the bags are checked by reading them back with bag_io (rosbags).
"""

import subprocess
import time

import numpy as np
import pytest
import yaml
from rclpy.duration import Duration
from rclpy.qos import qos_profile_sensor_data
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, JointState

from harness import executable_path, spin_until
from peg_align_bag_tools import bag_io
from peg_align_common import vision_names
from peg_align_interfaces.msg import FeaturePoint
from puma_sim import names as sim_names

N_FRAMES = 30
T0_NS = 100 * 10**9
FRAME_NS = 50_000_000


def image(k):
    msg = Image(height=8, width=16, encoding='mono8', step=16, data=bytes([k % 256] * 128))
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(T0_NS + k * FRAME_NS, 10**9)
    return msg


def test_record_then_sigterm_leaves_a_complete_bag(launch, ros_node, tmp_path):
    out = tmp_path / 'rec'
    rec = launch('peg_align_bag_tools', 'bag_record', args=['-o', str(out)])
    images = ros_node.create_publisher(Image, sim_names.IMAGE_TOPIC, qos_profile_sensor_data)
    features = ros_node.create_publisher(FeaturePoint, vision_names.FEATURE_TOPIC, 50)
    rec.wait_for_output('bag_record ready')
    rec.wait_for_output(f'recording {vision_names.FEATURE_TOPIC}', timeout=20)
    rec.wait_for_output(f'recording {sim_names.IMAGE_TOPIC}', timeout=20)
    # The recorder's subscriptions matched by these very publishers (DDS's count, not a pause).
    assert spin_until(ros_node, lambda: images.get_subscription_count() >= 1
                      and features.get_subscription_count() >= 1, timeout=20), 'the recorder never matched'
    for k in range(N_FRAMES):
        images.publish(image(k))
        features.publish(FeaturePoint(u=float(k), v=0.5, state=FeaturePoint.STATE_TRACKING))
        spin_until(ros_node, lambda: False, timeout=0.02)
    # Every feature received (reliable: acknowledged) and written (the recorder's checkpoint
    # counts it) before the SIGTERM.
    assert features.wait_for_all_acked(Duration(seconds=20)), 'features not acknowledged'
    assert spin_until(ros_node, lambda: checkpointed(out, vision_names.FEATURE_TOPIC) == N_FRAMES,
                      timeout=20), checkpointed(out, vision_names.FEATURE_TOPIC)
    rec.proc.terminate()  # SIGTERM
    assert rec.proc.wait(10) == 0, rec.output()
    assert 'bag_record closed' in rec.output()
    with bag_io.BagReader(out) as reader:
        reader.verify()
        got = reader.decoded(vision_names.FEATURE_TOPIC)
        frames = reader.decoded(sim_names.IMAGE_TOPIC)
        qos = reader.qos(sim_names.IMAGE_TOPIC)
    assert [m.u for _, m in got] == [float(k) for k in range(N_FRAMES)]  # reliable: every one, in order
    assert len(frames) >= N_FRAMES // 2 and bytes(frames[-1][1].data[:1]) == bytes([N_FRAMES - 1])
    assert qos and qos[0].reliability == QosReliability.BEST_EFFORT  # the camera's offered QoS


def checkpointed(bag, topic) -> int:
    """How many messages of `topic` the recording bag's last checkpoint holds (its metadata)."""
    try:
        info = yaml.safe_load((bag / bag_io.METADATA).read_text())['rosbag2_bagfile_information']
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return 0
    return sum(t['message_count'] for t in info['topics_with_message_count']
               if t['topic_metadata']['name'] == topic)


def test_record_refuses_an_existing_output(tmp_path):
    (tmp_path / 'taken').mkdir()
    run = subprocess.run([str(executable_path('peg_align_bag_tools', 'bag_record')), '-o',
                          str(tmp_path / 'taken')], capture_output=True, text=True, timeout=30)
    assert run.returncode == 2
    assert 'exists already' in run.stderr and 'Traceback' not in run.stderr


def synthetic_bag(path, with_clock=True):
    ts = bag_io.make_typestore()
    types = ts.types
    with bag_io.BagWriter(path, typestore=ts) as writer:
        writer.add_topic(sim_names.IMAGE_TOPIC, 'sensor_msgs/msg/Image', [SENSOR_QOS])
        writer.add_topic(sim_names.JOINT_STATES_TOPIC, 'sensor_msgs/msg/JointState')
        if with_clock:
            writer.add_topic(sim_names.CLOCK_TOPIC, 'rosgraph_msgs/msg/Clock')
        for k in range(N_FRAMES):
            bag_ns = 17 * 10**17 + k * FRAME_NS  # receive time (wall), unrelated to sim time
            stamp = types['builtin_interfaces/msg/Time'](*divmod(T0_NS + k * FRAME_NS, 10**9))
            header = types['std_msgs/msg/Header'](stamp=stamp, frame_id='cam')
            if with_clock:
                writer.write_message(sim_names.CLOCK_TOPIC, bag_ns, types['rosgraph_msgs/msg/Clock'](stamp))
            joints = types['sensor_msgs/msg/JointState']
            writer.write_message(sim_names.JOINT_STATES_TOPIC, bag_ns + 1, joints(
                header=header, name=['joint_6'], position=np.array([0.01 * k]), velocity=np.array([]),
                effort=np.array([])))
            writer.write_message(sim_names.IMAGE_TOPIC, bag_ns + 2, types['sensor_msgs/msg/Image'](
                header=header, height=8, width=16, encoding='mono8', is_bigendian=0, step=16,
                data=np.full(128, k, np.uint8)))
    return path


INF = QosTime(9223372036, 854775807)
SENSOR_QOS = Qos(QosHistory.UNKNOWN, 0, QosReliability.BEST_EFFORT, QosDurability.VOLATILE, INF, INF,
                 QosLiveliness.AUTOMATIC, INF, False)  # what discovery reports for the camera


class Listener:
    def __init__(self, node):
        self.images, self.joints, self.clock = [], [], []
        node.create_subscription(Image, sim_names.IMAGE_TOPIC, self.images.append, qos_profile_sensor_data)
        node.create_subscription(JointState, sim_names.JOINT_STATES_TOPIC, self.joints.append, 100)
        node.create_subscription(Clock, sim_names.CLOCK_TOPIC,
                                 lambda m: self.clock.append(m.clock.sec * 10**9 + m.clock.nanosec), 100)


def test_play_republishes_the_bag_clock_and_messages(launch, ros_node, tmp_path):
    bag = synthetic_bag(tmp_path / 'syn')
    heard = Listener(ros_node)
    play = launch('peg_align_bag_tools', 'bag_play', args=[str(bag), '--rate', '2'])
    assert spin_until(ros_node, lambda: 'bag_play done' in play.output(), timeout=30), play.output()
    spin_until(ros_node, lambda: len(heard.joints) == len(heard.clock) == N_FRAMES, timeout=3.0)
    assert play.proc.wait(10) == 0
    assert [j.position[0] for j in heard.joints] == pytest.approx([0.01 * k for k in range(N_FRAMES)])
    assert heard.clock == [T0_NS + k * FRAME_NS for k in range(N_FRAMES)]  # the bag's, not synthesized
    assert len(heard.images) >= N_FRAMES // 2  # best effort: most arrive
    assert 'bag_play ready' in play.output() and f'{3 * N_FRAMES} messages published' in play.output()


def test_play_replays_only_the_window_asked_for(launch, ros_node, tmp_path):
    # Frames 10 to 19 of 30: from 0.5 s after the bag's first message (frame 10's clock, joint
    # state and image come at +0, +1 and +2 ns) to the last message at or before frame 19's image.
    bag = synthetic_bag(tmp_path / 'syn')
    heard = Listener(ros_node)
    until = 17 * 10**17 + 19 * FRAME_NS + 2
    play = launch('peg_align_bag_tools', 'bag_play', args=[
        str(bag), '--rate', '2', '--start-offset', '0.5', '--playback-until-nsec', str(until)])
    assert spin_until(ros_node, lambda: 'bag_play done' in play.output(), timeout=30), play.output()
    spin_until(ros_node, lambda: len(heard.joints) == len(heard.clock) == 10, timeout=3.0)
    assert play.proc.wait(10) == 0
    assert [j.position[0] for j in heard.joints] == pytest.approx([0.01 * k for k in range(10, 20)])
    assert heard.clock == [T0_NS + k * FRAME_NS for k in range(10, 20)]
    assert '30 messages published' in play.output()


@pytest.mark.parametrize('args', [['--start-offset', '-1'], ['--start-offset', 'nan']])
def test_play_refuses_a_window_that_is_not_one(tmp_path, args):
    bag = synthetic_bag(tmp_path / 'syn')
    run = subprocess.run([str(executable_path('peg_align_bag_tools', 'bag_play')), str(bag), *args],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 2 and '--start-offset must be' in run.stderr, run.stderr
    assert 'Traceback' not in run.stderr


def test_play_synthesizes_a_clock_from_bag_time_and_filters_topics(launch, ros_node, tmp_path):
    bag = synthetic_bag(tmp_path / 'syn', with_clock=True)
    heard = Listener(ros_node)
    play = launch('peg_align_bag_tools', 'bag_play',
                  args=[str(bag), '--topics', sim_names.JOINT_STATES_TOPIC, '--clock', 'auto'])
    assert spin_until(ros_node, lambda: 'bag_play done' in play.output(), timeout=30), play.output()
    spin_until(ros_node, lambda: len(heard.joints) == N_FRAMES, timeout=2.0)
    assert len(heard.joints) == N_FRAMES and not heard.images
    # /clock not selected: one is synthesized from the bag timestamps, inside the bag's span.
    assert heard.clock and all(17 * 10**17 <= t <= 17 * 10**17 + N_FRAMES * FRAME_NS for t in heard.clock)
    assert heard.clock == sorted(heard.clock)


def run_play(bag):
    return subprocess.run([str(executable_path('peg_align_bag_tools', 'bag_play')), str(bag)],
                          capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize('case', ['truncated', 'no metadata'])
def test_play_of_an_unclosed_bag_it_did_not_record_points_to_bag_reindex(tmp_path, case):
    # Not bag_record's (no note of who records it): its writer may be another tool, still at work.
    bag = synthetic_bag(tmp_path / 'cut')
    storage = bag / 'cut.mcap'
    if case == 'truncated':  # the summary and the footer gone, every chunk intact
        storage.write_bytes(storage.read_bytes()[: storage.stat().st_size * 2 // 3])
    else:
        (bag / 'metadata.yaml').unlink()
    size = storage.stat().st_size
    run = run_play(bag)
    assert run.returncode == 1, run.stdout + run.stderr
    assert run.stderr.startswith('bag_play: error: ') and f'bag_reindex {bag}' in run.stderr, run.stderr
    assert run.stderr.strip().count('\n') == 0 and 'Traceback' not in run.stderr + run.stdout
    assert storage.stat().st_size == size  # left as it was
    time.sleep(2.0)  # bag_reindex waits for a file nobody writes any more
    reindex = subprocess.run([str(executable_path('peg_align_bag_tools', 'bag_reindex')), str(bag)],
                             capture_output=True, text=True, timeout=60)
    assert reindex.returncode == 0, reindex.stderr
    assert f'{3 * N_FRAMES} messages' in reindex.stdout, reindex.stdout  # images, joint states, clock


@pytest.mark.parametrize('case', ['missing', 'not a storage file', 'unknown type'])
def test_play_refuses_bags_it_cannot_replay(tmp_path, case):
    bag = tmp_path / 'b'
    if case == 'not a storage file':  # no metadata, and an .mcap that is not one
        bag.mkdir()
        (bag / 'b.mcap').write_bytes(b'not an mcap file' * 10)
    elif case == 'unknown type':
        store = get_typestore(Stores.ROS2_JAZZY)
        store.register(get_types_from_msg('float64 x', 'other_pkg/msg/Thing'))
        with bag_io.BagWriter(bag, typestore=store) as writer:
            writer.add_topic('/thing', 'other_pkg/msg/Thing')
            writer.write_message('/thing', 1, store.types['other_pkg/msg/Thing'](1.0))
    run = run_play(bag)
    assert run.returncode == 1, run.stdout + run.stderr
    assert run.stderr.startswith('bag_play: error: ') and 'Traceback' not in run.stderr
