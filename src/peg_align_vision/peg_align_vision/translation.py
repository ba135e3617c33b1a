"""A hole's image motion per translation of the tool, learned from the track: where it goes unseen.

The camera is rigid on the flange, so when the arm translates (joint 6 still) a point on the
work surface moves in the image by J q, where q is the tool's displacement along the tool's own
x and y axes (`displacement`) and J (px per m) depends on where the point is in the image, not on theta6 (the
tool's axes turn with the camera). Every pair of consecutive tracked frames of a translation is a
sample (where the hole was, q, its image displacement). J at a place is the least-squares fit of
the samples taken near it (weighted by closeness: a wide-angle lens's J changes by tens of
percent, and turns, across the image). While the hole is hidden (behind the peg's image), its
image position is then the last measured one plus J there times the tool's displacement since:
exact for a move that goes out and comes back, stops, or starts while the hole is hidden, and
blind to whatever the self-mask missed of the peg (which the scene's image motion, measured
around the hole, is not).

J is known only along the directions the tool has moved in while the hole was seen near that
place: a displacement with more than a small share outside them is not predicted (None).

No ROS here: numpy only; q in metres, image positions in pixels.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from peg_align_vision.sweep import JointAngleBuffer, OutsideSpan

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import ArrayLike

MIN_EXCITATION_M2 = 2e-6  # weighted sum of squared displacements along a direction before J is known there
MAX_UNSEEN_SHARE = 0.1  # a displacement with more than this share outside the seen directions: unknown
MIN_STEP_M = 1e-5  # frame pairs with less tool motion carry nothing but noise
NEAR_PX = 20.0  # samples this far from the place count e^-1 as much as those at it
MAX_SAMPLES = 3000  # the oldest are dropped beyond this (about 100 s of motion at 30 Hz)


class TranslationJacobian:
    """Least-squares J near a place from (place, tool displacement, image displacement) samples;
    see the module docstring."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self._samples: list[tuple[float, ...]] = []  # (u, v, qx, qy, du, dv)

    @property
    def samples(self) -> int:
        return len(self._samples)

    def add(self, at: ArrayLike, q: ArrayLike, d: ArrayLike) -> None:
        """One pair: with the point at `at` (u, v px), the tool moved by q (m, along its own x and
        y) and the point by d (px)."""
        row = np.concatenate([np.asarray(at, float), np.asarray(q, float), np.asarray(d, float)])
        if not np.all(np.isfinite(row)) or np.hypot(*row[2:4]) < MIN_STEP_M:
            return
        self._samples.append(tuple(float(x) for x in row))
        del self._samples[:-MAX_SAMPLES]

    def predict(self, at: ArrayLike, q: ArrayLike) -> np.ndarray | None:
        """The image displacement (px) of the point at `at` for a tool displacement q (m), or
        None where J is not known there along q."""
        q = np.asarray(q, float)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(at))) or not self._samples:
            return None
        size = float(np.hypot(*q))
        if size == 0.0:
            return np.zeros(2)
        rows = np.array(self._samples)
        weight = np.exp(-np.sum((rows[:, :2] - np.asarray(at, float)) ** 2, axis=1) / NEAR_PX ** 2)
        qs, ds = rows[:, 2:4], rows[:, 4:6]
        qq = (qs * weight[:, None]).T @ qs
        dq = (ds * weight[:, None]).T @ qs
        values, vectors = np.linalg.eigh(qq)
        seen = values >= MIN_EXCITATION_M2
        if not seen.any():
            return None
        along = vectors[:, seen]
        unseen = q - along @ (along.T @ q)
        if np.hypot(*unseen) > MAX_UNSEEN_SHARE * size:
            return None
        # J restricted to the seen directions (the pseudo-inverse of the normal matrix there).
        inverse = along @ np.diag(1.0 / values[seen]) @ along.T
        return dq @ inverse @ q


def displacement(pose0: Sequence[float], pose1: Sequence[float]) -> np.ndarray:
    """The tool's translation from pose0 to pose1 along pose0's own x and y axes (m): R0^T (p1 - p0).
    A pose is (x, y, z, qx, qy, qz, qw): position (m) and unit quaternion. Taken in the frame of
    one pose: the tool also yaws as the arm moves (the Puma's base joint turns with a sideways
    move), so positions expressed in each pose's own frame would not differ by the translation."""
    p0, p1 = np.asarray(pose0[:3], float), np.asarray(pose1[:3], float)
    q = np.asarray(pose0[3:7], float)
    norm = float(np.linalg.norm(q))
    if not (np.all(np.isfinite(p0)) and np.all(np.isfinite(p1)) and np.isfinite(norm) and norm > 0.0):
        raise ValueError('non-finite tool pose or zero quaternion')
    u, w = -q[:3] / norm, q[3] / norm  # the inverse rotation: R0^T
    d = p1 - p0
    t = 2.0 * np.cross(u, d)
    return (d + w * t + np.cross(u, t))[:2]


class ToolPoseBuffer:
    """Tool poses over time, linearly interpolated at a stamp (position and quaternion; the
    quaternion's sign kept continuous so that q and -q, one rotation, do not average to zero)."""

    def __init__(self, horizon_s: float = 30.0, max_gap_s: float = 0.5) -> None:
        self._channels = [JointAngleBuffer(horizon_s, max_gap_s, wrap=False) for _ in range(7)]
        self._last_q: np.ndarray | None = None

    def add(self, t: float, position: ArrayLike, quaternion_xyzw: ArrayLike) -> None:
        """One pose at time t (s). ValueError when not finite or a zero quaternion."""
        p, q = np.asarray(position, float), np.asarray(quaternion_xyzw, float)
        norm = float(np.linalg.norm(q))
        if not (math.isfinite(t) and np.all(np.isfinite(p)) and np.isfinite(norm) and norm > 0.0):
            raise ValueError('non-finite tool pose or zero quaternion')
        q = q / norm
        if self._last_q is not None and float(q @ self._last_q) < 0.0:
            q = -q
        self._last_q = q
        for channel, value in zip(self._channels, (*p, *q)):
            channel.add(t, float(value))

    def at(self, t: float) -> tuple[float, ...] | None:
        """The pose (x, y, z, qx, qy, qz, qw) at time t, or None outside the buffered span."""
        try:
            pose = [channel.at(t) for channel in self._channels]
        except OutsideSpan:
            return None
        q = np.array(pose[3:])
        return (*pose[:3], *(q / np.linalg.norm(q)))
