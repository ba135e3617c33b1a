"""A bag_record killed with SIGKILL (as a power loss would stop it) loses at most the last second.

The test process publishes numbered joint states at a known rate; bag_record records them and is
killed mid-stream. bag_reindex must recover every message the recorder received up to at most
one second before the kill, without a gap; bag_play on such a bag recovers it itself and says so.
"""

import os
import shutil
import signal
import subprocess
import time

import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from harness import executable_path, spin_until
from peg_align_bag_tools import bag_io, bag_recovery

TOPIC = '/joint_states'
RATE_HZ = 100.0
RECORD_S = 3.0
LOSS_BOUND_S = 1.0  # bag_record's promise (a checkpoint every 0.5 s): at most the last second is lost


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_sigkill_loses_at_most_the_last_second(launch, ros_node, tmp_path, storage):
    out = tmp_path / 'rec'
    rec = launch('peg_align_bag_tools', 'bag_record', args=['-o', str(out), '--topics', TOPIC,
                                                            '--storage', storage])
    publisher = ros_node.create_publisher(JointState, TOPIC, QoSProfile(depth=100,
                                                                        reliability=ReliabilityPolicy.RELIABLE))
    rec.wait_for_output(f'recording {TOPIC}', timeout=20)
    assert spin_until(ros_node, lambda: publisher.get_subscription_count() > 0, 10)
    spin_until(ros_node, lambda: False, timeout=0.5)  # let the subscription match
    published, k = [], 0
    start = time.monotonic()
    while time.monotonic() - start < RECORD_S:  # numbered messages at RATE_HZ
        publisher.publish(JointState(name=['joint_6'], position=[float(k)]))
        published.append(time.monotonic())
        k += 1
        spin_until(ros_node, lambda: False, timeout=1.0 / RATE_HZ)
    os.killpg(rec.proc.pid, signal.SIGKILL)
    killed_at = time.monotonic()
    assert rec.proc.wait(5) == -signal.SIGKILL
    assert 'bag_record closed' not in rec.output()  # it really had no chance to close the bag

    with pytest.raises(bag_io.BagNotClosed, match='bag_reindex'):
        bag_io.BagReader(out)
    time.sleep(bag_recovery.STILL_WRITTEN_S)  # recovery leaves a file written to just now alone
    played = tmp_path / 'played'
    shutil.copytree(out, played)

    run = subprocess.run([str(executable_path('peg_align_bag_tools', 'bag_reindex')), str(out)],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    assert 'rebuilt metadata.yaml' in run.stdout and 'Traceback' not in run.stderr, run.stdout
    with bag_io.BagReader(out) as reader:
        reader.verify()
        got = [round(m.position[0]) for _, m in reader.decoded(TOPIC)]
    assert got, 'nothing recovered'
    assert got == list(range(got[0], got[0] + len(got))), 'a gap in the recovered messages'
    assert got[0] <= 5  # the first messages after the subscription matched are there
    # Every message published before (kill - 1 s) is in the bag.
    due = sum(1 for t in published if t < killed_at - LOSS_BOUND_S)
    assert got[-1] + 1 >= due, f'recovered up to #{got[-1]}, published {due} more than 1 s before the kill'

    # bag_play on the other copy recovers it itself, says what it did, and plays all of it.
    player = launch('peg_align_bag_tools', 'bag_play', args=[str(played), '--rate', '10'])
    assert player.proc.wait(60) == 0, player.output()
    output = player.output()
    assert 'cut off before it was closed' in output and 'recovered it as bag_reindex does' in output, output
    assert f'{len(got)} messages' in output, output
