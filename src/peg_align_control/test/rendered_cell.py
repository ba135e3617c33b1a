"""The alignment loop's Robot and Vision over puma_sim's ROS-free world and the real tracker.

Frames rendered by `puma_sim.world.SimWorld` (TinyRenderer, the simulator's camera model),
tracked by `peg_align_vision.tracker.WindowTracker`, fitted by `image_ellipse.fit`: the whole
measurement chain of the product without processes or DDS. Motion is kinematic: a move renders
frames at the camera rate along the straight-line path at the commanded speeds.
"""

from __future__ import annotations

import math

import numpy as np

from peg_align_control.protocols import FeatureLost, FitFailed, Pose, RobotRefused, Sweep
from peg_align_vision import image_ellipse, tracker
from puma_sim.kinematics import KinematicsError
from puma_sim.params import SimParams
from puma_sim.world import SimWorld


class RenderedCell:
    def __init__(self, params: SimParams | None = None, turn_rate=0.5, linear_speed=0.02, probe_frames=5):
        self.world = SimWorld(params or SimParams())
        p = self.world.params
        self.frame_dt = 1.0 / p.camera_rate_hz
        self.turn_rate, self.linear_speed, self.probe_frames = turn_rate, linear_speed, probe_frames
        self.state = Pose(*self.world.start_tip())
        self.tracker = tracker.WindowTracker()
        self.sim_time_s = 0.0
        self._collecting = False
        self._samples: list[tuple[float, float, float]] = []
        self._sweep_id = 0

    def close(self):
        self.world.close()

    def _frame(self) -> tracker.TrackResult:
        self.sim_time_s += self.frame_dt
        return self.tracker.update(self.world.render())

    def _tracked(self) -> tracker.TrackResult:
        result = self._frame()
        if result.state is not tracker.TrackState.TRACKING:
            raise FeatureLost(f'feature lost: {result.reason}')
        return result

    # --- Robot ----------------------------------------------------------------------------
    def pose(self) -> Pose:
        return self.state

    def move_to(self, x, y, z, theta6) -> Pose:
        (lo, hi) = self.world.params.workspace_min, self.world.params.workspace_max
        if not all(a <= b <= c for a, b, c in zip(lo, (x, y, z), hi)):
            raise RobotRefused(f'({x:.3f}, {y:.3f}, {z:.3f}) is outside the workspace box')
        s = self.state
        duration = max(math.dist((s.x, s.y, s.z), (x, y, z)) / self.linear_speed,
                       abs(theta6 - s.theta6) / self.turn_rate)
        n = max(1, math.ceil(duration / self.frame_dt))
        for t in np.linspace(0, 1, n + 1)[1:]:
            pose = [a + t * (b - a) for a, b in zip((s.x, s.y, s.z, s.theta6), (x, y, z, theta6))]
            try:
                self.world.set_joints(self.world.tool_down_joints(*pose))
            except KinematicsError as err:
                raise RobotRefused(str(err)) from err
            result = self._frame()
            if self._collecting and result.state is tracker.TrackState.TRACKING:
                self._samples.append((pose[3], result.u, result.v))
        self.state = Pose(x, y, z, theta6)
        return self.state

    # --- Vision ---------------------------------------------------------------------------
    def select(self, u, v):
        image = self.world.render()
        best, distance = tracker.nearest(tracker.detect(image, self.tracker.config), u, v)
        if best is None or distance > 10:
            raise FeatureLost(f'no feature within 10 px of ({u:.1f}, {v:.1f})')
        result = self.tracker.start(image, best.u, best.v)
        return result.u, result.v

    def feature(self):
        self._tracked()  # settle
        frames = [self._tracked() for _ in range(self.probe_frames)]
        return float(np.mean([f.u for f in frames])), float(np.mean([f.v for f in frames]))

    def start_sweep(self):
        self._sweep_id += 1
        self._samples, self._collecting = [], True
        return self._sweep_id

    def pause_sweep(self):
        self._collecting = False

    def resume_sweep(self):
        self._collecting = True

    def stop_sweep(self) -> Sweep:
        self._collecting = False
        theta, u, v = (tuple(c) for c in zip(*self._samples)) if self._samples else ((), (), ())
        try:
            return Sweep(self._sweep_id, image_ellipse.fit(theta, u, v), theta, u, v)
        except image_ellipse.FitRefused as err:
            raise FitFailed(str(err)) from err

    # --- evaluation ---------------------------------------------------------------------------
    def target_pixel(self):
        hole = self.world.hole_truth()[self.world.params.target_hole]
        return hole.u, hole.v

    def lateral_error_m(self) -> float:
        return float(self.world.truth(self.world.params.target_hole).insertion.lateral_error_m)
