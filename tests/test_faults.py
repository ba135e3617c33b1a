"""Faults on a running cell: a node killed, the simulator stalled, a sensor stopped or frozen.

One `launcher` graph (its real executable: the respawn under test is the launcher's) serves the
whole module, on the module's own domain. Each test injects one fault into a goal, checks the
goal's outcome and message, that the graph is whole again with nothing left over (one process
per node, the killed one replaced), and that the next goal aligns and inserts. Sensor faults
are the simulator's evaluation-only switches (fault_*); a stall is a SIGSTOP.
"""

import contextlib
import os
import re
import signal
import time
from pathlib import Path

import pytest

from harness import (
    NodeProcess,
    align_action,
    call_service,
    goal_result,
    move_to,
    send_goal,
    set_sim_parameters,
    sim_truth,
    spin_until,
    wait_future,
)
from peg_align_bringup.launcher import GRAPH
from peg_align_interfaces.action import Align

RTF = 2.0
RESPAWN_DELAY_S = 1.0
RECOVERY_OFFSET_M = (-0.03, 0.04)  # the next goal starts 50 mm from the target hole
GOAL_TIMEOUT_S = 240.0
NODES = tuple(spec.name for spec in GRAPH)
EXECUTABLES = {spec.executable: spec.name for spec in GRAPH}  # what a process runs -> its node


class Cell:
    def __init__(self, launcher: NodeProcess, log_dir: Path):
        self.launcher, self.log_dir = launcher, log_dir
        self.params_file = str(log_dir / 'parameters.yaml')
        self.start = None  # the peg tip's start (x, y, z) and the target hole, from the truth

    def pids(self) -> dict[str, list[int]]:
        """The live processes started with this graph's parameters file, by node name."""
        found = {name: [] for name in NODES}
        for entry in Path('/proc').iterdir():
            if not entry.name.isdigit():
                continue
            try:
                cmdline = (entry / 'cmdline').read_bytes().split(b'\0')
                state = (entry / 'stat').read_text().split(') ')[-1][0]
            except OSError:
                continue
            if self.params_file.encode() in cmdline and state != 'Z':
                # the interpreter first, then the entry point script
                names = {EXECUTABLES.get(Path(arg.decode()).name) for arg in cmdline[:2]} - {None}
                if names:
                    found[names.pop()].append(int(entry.name))
        return found

    def pid(self, name: str) -> int:
        pids = self.pids()[name]
        assert len(pids) == 1, pids
        return pids[0]

    def wait_whole(self, restarted: str | None = None, timeout_s: float = 60.0) -> None:
        """One process per node again (the `restarted` one having said it is ready again)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            again = restarted is None or f'{restarted} ready again' in self.launcher.output()
            if again and all(len(p) == 1 for p in self.pids().values()):
                return
            time.sleep(0.2)
        raise AssertionError(f'graph not whole: {self.pids()}\n{self.launcher.output()[-3000:]}')


@pytest.fixture(scope='module')
def cell(ros_domain, tmp_path_factory):
    log_dir = tmp_path_factory.mktemp('cell')
    launcher = NodeProcess('peg_align_bringup', 'launcher', ros_domain.env(), args=[
        '--log-dir', str(log_dir), '--respawn-delay', str(RESPAWN_DELAY_S),
        '-p', f'puma_sim_node.real_time_factor={RTF}'])
    the_cell = Cell(launcher, log_dir)
    try:
        launcher.wait_for_output('graph ready', timeout=180.0)
        yield the_cell
    finally:
        launcher.stop(sigint_timeout=30.0)
        for pids in the_cell.pids().values():  # nothing may outlive the module, even on failure
            for pid in pids:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
        launcher.cleanup_log()


def set_sim(ros_node, **values):
    results = set_sim_parameters(ros_node, values)
    assert all(r.successful for r in results), [r.reason for r in results]


def move(ros_node, x, y, z, theta6=0.0):
    result = move_to(ros_node, x, y, z, theta6).result
    assert result.success, result.message


def to_start(cell, ros_node, offset=RECOVERY_OFFSET_M):
    """Lift the peg out of wherever it is, then go to `offset` from the target hole."""
    truth = sim_truth(ros_node)
    if cell.start is None:
        tip = truth.peg_tip.position
        cell.start = (tip.x, tip.y, tip.z, truth.target_hole)
    x, y, z, target = cell.start
    hole = truth.holes[target].center
    here = truth.peg_tip.position
    move(ros_node, here.x, here.y, z)
    move(ros_node, hole.x + offset[0], hole.y + offset[1], z)


def start_goal(ros_node, feedback=None):
    """Click the target hole where the simulator shows it and send the default goal, once the
    tracker has a camera image from after the arm came to rest (a restarted tracker has none for
    a moment, and the server rejects every goal until then, saying so; a late camera's newest
    frame may show the arm still moving)."""
    from peg_align_common import vision_names
    from peg_align_interfaces.srv import DetectFeatures

    truth = sim_truth(ros_node)  # the arm stands where the goal starts
    detect = ros_node.create_client(DetectFeatures, vision_names.DETECT_SERVICE)
    def has_images():
        answer = call_service(ros_node, detect, DetectFeatures.Request(), 10.0)
        return answer.success and any((c.header.stamp.sec, c.header.stamp.nanosec)
                                      >= (truth.stamp.sec, truth.stamp.nanosec) for c in answer.candidates)

    assert spin_until(ros_node, has_images, timeout=30.0), 'no camera image of the arm at rest at the tracker'
    hole = truth.holes[truth.target_hole]
    assert hole.in_view
    handle = send_goal(ros_node, align_action(ros_node), feedback, feature_u=hole.u, feature_v=hole.v)
    assert handle.accepted
    return handle


def result_of(ros_node, handle, timeout_s=GOAL_TIMEOUT_S):
    return goal_result(ros_node, handle, timeout_s).result


def when_sweeping(ros_node, feedback, fits):
    """Spin until the goal's first sweep is under way: the fitter has published a running fit of
    it (`fits`: the ImageEllipse messages heard), so samples are coming in. (Not a fixed time
    into the sweep: on a busy machine a 1.6 s sweep may be over by then.)"""
    assert spin_until(ros_node, lambda: any(f.phase == Align.Feedback.PHASE_SWEEPING for f in feedback), 90)
    fits.clear()  # (nothing from an earlier goal's sweeps)
    assert spin_until(ros_node, lambda: any(not e.final for e in fits), 30), 'no running fit of the sweep'


def assert_next_goal_aligns(cell, ros_node, restarted=None):
    cell.wait_whole(restarted)
    to_start(cell, ros_node)
    result = result_of(ros_node, start_goal(ros_node))
    assert result.outcome == Align.Result.OUTCOME_ALIGNED and result.success, result.message
    truth = sim_truth(ros_node)
    assert truth.lateral_error <= 0.2e-3 and truth.inserted and not truth.collided, truth.verdict


def faulted_goal(cell, ros_node, inject, timeout_s=GOAL_TIMEOUT_S):
    """A goal from the recovery start, `inject()` called while its first sweep runs; its result."""
    from peg_align_common import vision_names
    from peg_align_interfaces.msg import ImageEllipse

    to_start(cell, ros_node)
    feedback, fits = [], []
    subscription = ros_node.create_subscription(ImageEllipse, vision_names.ELLIPSE_TOPIC, fits.append, 10)
    handle = start_goal(ros_node, lambda m: feedback.append(m.feedback))
    finished = False
    try:
        when_sweeping(ros_node, feedback, fits)
        inject()
        result = result_of(ros_node, handle, timeout_s)
        finished = True
    finally:
        ros_node.destroy_subscription(subscription)
        if not finished:  # a failed check must not leave a goal running into the next test
            with contextlib.suppress(Exception):
                wait_future(ros_node, handle.cancel_goal_async(), 10.0)
    return result


@pytest.mark.parametrize('node', ['tracker', 'ellipse_fitter'])
def test_a_vision_node_killed_mid_sweep_is_respawned(cell, ros_node, node):
    victim = cell.pid(node)
    result = faulted_goal(cell, ros_node, lambda: os.kill(victim, signal.SIGKILL))
    if node == 'tracker':  # its features stop: the server does not fit what it has
        assert result.outcome == Align.Result.OUTCOME_STALE_INPUT, result.message
        assert 'no tracked feature' in result.message and 'tracker' in result.message, result.message
    else:  # the new fitter has no sweep open (or the dead one never answers): the server notices
        ends = (Align.Result.OUTCOME_FIT_FAILED, Align.Result.OUTCOME_TIMEOUT)
        assert result.outcome in ends, result.message
        assert 'sweep' in result.message, result.message
    assert re.search(rf'{node} exited \(-9\): restarting it', cell.launcher.output())
    assert victim not in cell.pids()[node]
    assert_next_goal_aligns(cell, ros_node, restarted=node)


def test_align_server_killed_mid_goal_the_client_says_so_and_the_arm_stops(cell, ros_node):
    from sensor_msgs.msg import JointState

    to_start(cell, ros_node)
    fitter_log = cell.log_dir / 'ellipse_fitter.log'
    sweeps_before = fitter_log.read_text().count(' started')
    client = NodeProcess('peg_align_control', 'align_client', dict(os.environ),
                         args=['--sim-target', '--figures', str(cell.log_dir / 'client')])
    try:
        client.wait_for_output('aligning with the feature', timeout=60.0)
        assert spin_until(ros_node, lambda: fitter_log.read_text().count(' started') > sweeps_before, 60)
        os.kill(cell.pid('align_server'), signal.SIGKILL)  # mid-sweep
        assert client.proc.wait(60.0) == 1, client.output()
        assert 'align_server' in client.output() and 'the goal has no result' in client.output()
        assert 'Traceback' not in client.output()
    finally:
        client.stop()
        client.cleanup_log()
    joints = []
    ros_node.create_subscription(JointState, '/joint_states', joints.append, 50)
    spin_until(ros_node, lambda: False, 2.0)  # the move it was on has ended
    assert spin_until(ros_node, lambda: len(joints) > 10, 10)
    first = list(joints[-1].position)
    spin_until(ros_node, lambda: False, 1.0)
    assert list(joints[-1].position) == first  # the arm is left standing
    assert_next_goal_aligns(cell, ros_node, restarted='align_server')


def test_a_simulator_stalled_for_20_s_times_out_and_the_next_goal_aligns(cell, ros_node):
    sim = cell.pid('puma_sim_node')

    def stall():
        os.kill(sim, signal.SIGSTOP)
        try:
            time.sleep(20.0)
        finally:
            os.kill(sim, signal.SIGCONT)

    result = faulted_goal(cell, ros_node, stall)
    assert result.outcome == Align.Result.OUTCOME_TIMEOUT, result.message
    assert 'robot clock stood still' in result.message, result.message
    assert cell.pids()['puma_sim_node'] == [sim]  # stalled, not replaced
    assert_next_goal_aligns(cell, ros_node)


@pytest.mark.parametrize('fault, words', [
    (dict(fault_freeze_camera=True), 'the camera froze'),
    (dict(fault_stop_joint_states=True), 'no joint_6 angle on /joint_states'),
], ids=['camera frozen', 'joint states stopped'])
def test_a_stale_sensor_ends_the_goal_stale_input(cell, ros_node, fault, words):
    try:
        result = faulted_goal(cell, ros_node, lambda: set_sim(ros_node, **fault))
    finally:
        set_sim(ros_node, **{name: False for name in fault})
    assert result.outcome == Align.Result.OUTCOME_STALE_INPUT, result.message
    assert words in result.message, result.message  # the goal's own watch ended it, not the client's patience
    assert_next_goal_aligns(cell, ros_node)


@pytest.mark.parametrize('fault', [
    dict(fault_drop_frames=0.3),
    # Late is not stopped: every frame published 2.5 s of simulated time after its stamp, more
    # than max_input_age_s (2 s) behind the robot's clock, but the stream still advances.
    dict(fault_image_latency_s=2.5),
], ids=['30 percent of the frames dropped', 'every frame 2.5 s late'])
def test_a_goal_with_a_lossy_or_late_camera_still_aligns(cell, ros_node, fault):
    try:
        set_sim(ros_node, **fault)
        to_start(cell, ros_node)
        result = result_of(ros_node, start_goal(ros_node))
        assert result.outcome == Align.Result.OUTCOME_ALIGNED and result.success, result.message
        truth = sim_truth(ros_node)
        assert truth.lateral_error <= 0.2e-3 and truth.inserted, truth.verdict
    finally:
        set_sim(ros_node, **{name: 0.0 for name in fault})  # (both off at 0)
    if 'fault_image_latency_s' in fault:  # (the lossy case is followed by the late one's goal)
        assert_next_goal_aligns(cell, ros_node)
