"""A frozen camera: frames keep coming, with new stamps, but the image no longer changes.

A driver that hangs on its last buffer looks alive to every rate check. Its frames give
itself away only against the robot's motion: while the arm turns or moves, a live camera's
image changes (the scene moves across the pixels; the peg, rigid with the camera, is only
part of it), so a frame identical to an earlier one, bit for bit, after the robot has turned
FROZEN_TURN_RAD or moved FROZEN_SHIFT_M since that one, and repeated FROZEN_REPEATS times, is
not a live image. A still robot's
frames may repeat (a sensor without noise) and prove nothing. No ROS here.
"""

from __future__ import annotations

import math

import numpy as np

FROZEN_TURN_RAD = math.radians(1.0)
FROZEN_SHIFT_M = 1e-3
FROZEN_REPEATS = 3  # a driver may hand out one buffer twice; three times while moving is no camera


class FrozenCameraCheck:
    def __init__(self) -> None:
        self._reference: np.ndarray | None = None  # the first frame of the run of identical ones
        self._theta: float | None = None  # the robot's pose at that frame
        self._xyz: tuple[float, ...] | None = None
        self._repeats = 0

    def update(self, frame: np.ndarray, theta: float | None,
               tool_xyz: tuple[float, ...] | None = None) -> str | None:
        """Why this frame is frozen, or None. `theta`: joint 6 (rad), `tool_xyz`: the tool's
        position (m), at the frame's stamp, None when unknown."""
        if self._reference is None or not np.array_equal(frame, self._reference):
            self._reference, self._theta, self._xyz, self._repeats = frame, theta, tool_xyz, 0
            return None
        self._repeats += 1
        if self._theta is None:  # the reference frame came before its joint state: from here
            self._theta = theta
        if self._xyz is None:
            self._xyz = tool_xyz
        turned = abs(theta - self._theta) if theta is not None and self._theta is not None else 0.0
        moved = math.dist(tool_xyz, self._xyz) if tool_xyz is not None and self._xyz is not None else 0.0
        if self._repeats < FROZEN_REPEATS or (turned < FROZEN_TURN_RAD and moved < FROZEN_SHIFT_M):
            return None
        return (f'{self._repeats + 1} identical frames while joint 6 turned {math.degrees(turned):.1f} deg '
                f'and the tool moved {moved * 1e3:.1f} mm')
