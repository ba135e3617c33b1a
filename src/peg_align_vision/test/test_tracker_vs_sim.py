"""The tracker on frames rendered by puma_sim (pybullet TinyRenderer) against its projected truth.

puma_sim is used here as a test bed only (vision never imports it at run time). Default scene
and camera; the start pose of the alignment (about 100 mm from the target hole), joint 6 turned
over a quarter turn at the simulator's default rate and frame rate (0.5 rad/s, 30 Hz: 94
frames), every hole in view tracked by its own window tracker.
Requirement: median error under 0.1 px (docs/design.md section 6.1).
"""

import math

import numpy as np
import pytest

from peg_align_vision import tracker

world_module = pytest.importorskip('puma_sim.world')
params_module = pytest.importorskip('puma_sim.params')


@pytest.fixture(scope='module')
def world():
    sim = world_module.SimWorld(params_module.SimParams())
    yield sim
    sim.close()


def test_tracker_matches_simulator_truth_over_a_quarter_turn(world):
    x, y, z, theta0 = world.start_tip()
    world.set_joints(world.tool_down_joints(x, y, z, theta0))
    image = world.render()
    candidates = tracker.detect(image)
    trackers = {}
    for index, hole in enumerate(world.hole_truth()):
        if not hole.in_view or min(hole.u, hole.v, 255 - hole.u, 241 - hole.v) < 10:
            continue
        best, distance = tracker.nearest(candidates, hole.u, hole.v)
        assert distance < 0.5, f'hole {index} at ({hole.u:.1f}, {hole.v:.1f}) not detected'
        trackers[index] = tracker.WindowTracker()
        assert trackers[index].start(image, best.u, best.v).state is tracker.TrackState.TRACKING
    assert len(trackers) >= 3

    errors = []
    for theta in theta0 + np.linspace(0.0, math.pi / 2, 95)[1:]:
        world.set_joints(world.tool_down_joints(x, y, z, theta))
        image = world.render()
        truth = world.hole_truth()
        for index, track in trackers.items():
            result = track.update(image)
            if not truth[index].in_view or min(truth[index].u, truth[index].v) < 8 \
                    or truth[index].u > 247 or truth[index].v > 233:
                continue  # near or past the border: LOST is allowed there
            assert result.state is tracker.TrackState.TRACKING, (index, result.reason)
            errors.append(math.hypot(result.u - truth[index].u, result.v - truth[index].v))
    assert len(errors) > 100
    assert np.median(errors) < 0.1
    assert np.max(errors) < 0.3
