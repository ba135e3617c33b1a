"""The robot driver's motion: straight-line peg-tip moves, tool down, at bounded speeds.

No ROS here. A position-controlled (kinematic) arm: the peg tip goes along a straight line in
base_link at constant speed while joint 6 turns linearly to its target; the duration is set by
whichever of the linear speed and the turn rate is the tighter bound. Every sample of the path
is checked through the inverse kinematics before a move is accepted.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from puma_sim.kinematics import JointLimitError, KinematicsError, UnreachableError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

__all__ = ['InvalidMoveError', 'JointLimitError', 'LinearMove', 'MotionState', 'OutsideWorkspaceError',
           'UnreachableError', 'plan_move']

PATH_CHECK_M = 0.002      # check the path at least every 2 mm ...
PATH_CHECK_RAD = 0.02     # ... and every 0.02 rad of joint 6
MAX_JOINT_JUMP_RAD = 0.1  # joint change between neighbouring checks that means a branch switch


class OutsideWorkspaceError(KinematicsError):
    """The target lies outside the configured workspace box."""


class InvalidMoveError(KinematicsError):
    """NaN, infinite or negative values in the request."""


@dataclass(frozen=True)
class TipPose:
    x: float
    y: float
    z: float
    theta6: float

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.y, self.z, self.theta6])


@dataclass(frozen=True)
class LinearMove:
    start: TipPose
    target: TipPose
    duration_s: float
    joints: Callable  # (x, y, z, theta6) -> q

    def pose_at(self, t: float) -> TipPose:
        s = 1.0 if self.duration_s <= 0 else min(max(t / self.duration_s, 0.0), 1.0)
        a, b = self.start.as_array(), self.target.as_array()
        return TipPose(*(a + (b - a) * s))

    def joints_at(self, t: float) -> np.ndarray:
        p = self.pose_at(t)
        return self.joints(p.x, p.y, p.z, p.theta6)

    def progress(self, t: float) -> float:
        return 1.0 if self.duration_s <= 0 else min(max(t / self.duration_s, 0.0), 1.0)


def plan_move(start: TipPose, target: TipPose, linear_speed: float, turn_rate: float,
              workspace: tuple, joints: Callable) -> LinearMove:
    """Check a request and return the move; raises a KinematicsError subclass saying why not.

    workspace = (min_xyz, max_xyz) box for the peg tip (m); joints(x, y, z, theta6) -> q raises
    UnreachableError / JointLimitError.
    """
    values = (target.x, target.y, target.z, target.theta6, linear_speed, turn_rate)
    if not all(math.isfinite(v) for v in values):
        raise InvalidMoveError(f'target and speeds must be finite numbers (got {values})')
    if linear_speed <= 0 or turn_rate <= 0:
        raise InvalidMoveError(f'speeds must be positive (linear {linear_speed}, turn {turn_rate})')
    lo, hi = workspace
    xyz = (target.x, target.y, target.z)
    if any(not a <= v <= b for v, a, b in zip(xyz, lo, hi)):
        box = ', '.join(f'{n} [{a:.3f}, {b:.3f}]' for n, a, b in zip('XYZ', lo, hi))
        raise OutsideWorkspaceError(f'target ({target.x:.4f}, {target.y:.4f}, {target.z:.4f}) m is outside '
                                    f'the workspace box {box} m')
    distance = math.dist((start.x, start.y, start.z), xyz)
    turn = abs(target.theta6 - start.theta6)
    duration = max(distance / linear_speed, turn / turn_rate)
    move = LinearMove(start, target, duration, joints)
    n = max(2, int(math.ceil(max(distance / PATH_CHECK_M, turn / PATH_CHECK_RAD))) + 1)
    previous = None
    for s in np.linspace(0.0, 1.0, n):
        p = move.pose_at(s * duration)
        try:
            q = joints(p.x, p.y, p.z, p.theta6)
        except KinematicsError as err:
            where = 'the target' if s == 1.0 else f'{s * 100:.0f}% along the path'
            raise type(err)(f'{where} ({p.x:.4f}, {p.y:.4f}, {p.z:.4f}) m: {err}') from None
        if previous is not None and np.max(np.abs(q[:5] - previous[:5])) > MAX_JOINT_JUMP_RAD:
            raise UnreachableError(f'the straight path passes a singularity near '
                                   f'({p.x:.4f}, {p.y:.4f}, {p.z:.4f}) m')
        previous = q
    return move


class MotionState:
    """The arm's state in simulated time: the joints now, and the move in progress (if any)."""

    def __init__(self, q: ArrayLike, tip_of: Callable) -> None:
        self.q = np.array(q, dtype=float)
        self._tip_of = tip_of       # q -> TipPose
        self.move: LinearMove | None = None
        self.move_id = 0
        self._t0 = 0.0

    def tip(self) -> TipPose:
        return self._tip_of(self.q)

    def start(self, move: LinearMove, now_s: float) -> int:
        """Begin a move (replacing any in progress); returns its id."""
        self.move, self._t0 = move, now_s
        self.move_id += 1
        return self.move_id

    def stop(self) -> None:
        """Stop where the arm is."""
        self.move = None

    def advance(self, now_s: float) -> None:
        if self.move is None:
            return
        t = now_s - self._t0
        self.q = self.move.joints_at(t)
        if t >= self.move.duration_s:
            self.move = None

    def progress(self, now_s: float) -> float:
        return 1.0 if self.move is None else self.move.progress(now_s - self._t0)
