"""A hole's image motion per translation of the tool, learned from the track: where it goes unseen.

The camera is rigid on the flange, so when the arm translates (joint 6 still) a point on the
work surface moves in the image by J q, where q is the tool's displacement along the tool's own
x and y axes and J (px per m) depends on where the point is in the image, not on theta6 (the
tool's axes turn with the camera). Every pair of consecutive tracked frames of a translation is a
sample (q, image displacement); J is their least-squares fit over the goal. While the hole is
hidden (behind the peg's image), its image position is then the last measured one plus J times
the tool's displacement since: exact for a move that goes out and comes back, stops, or starts
while the hole is hidden, and blind to whatever the self-mask missed of the peg (which the
scene's image motion, measured around the hole, is not).

J is known only along the directions the tool has moved in while the hole was seen: a
displacement with more than a small share outside them is not predicted (None).

No ROS here: numpy only; q in metres, image positions in pixels.
"""

from __future__ import annotations

import numpy as np

MIN_EXCITATION_M2 = 2e-6  # sum of squared displacements along a direction before J is known there
MAX_UNSEEN_SHARE = 0.25  # a displacement with more than this share outside the seen directions: unknown
MIN_STEP_M = 1e-5  # frame pairs with less tool motion carry nothing but noise


class TranslationJacobian:
    """Least-squares J from (tool displacement, image displacement) pairs; see the module docstring."""

    def __init__(self):
        self.reset()

    def reset(self) -> None:
        self._qq = np.zeros((2, 2))  # sum of q q^T
        self._uq = np.zeros((2, 2))  # sum of d q^T
        self.samples = 0

    def add(self, q, d) -> None:
        """One pair: the tool moved by q (m, along its own x and y) and the point by d (px)."""
        q, d = np.asarray(q, float), np.asarray(d, float)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(d))) or np.hypot(*q) < MIN_STEP_M:
            return
        self._qq += np.outer(q, q)
        self._uq += np.outer(d, q)
        self.samples += 1

    def predict(self, q) -> np.ndarray | None:
        """The image displacement (px) for a tool displacement q (m), or None where J is not known."""
        q = np.asarray(q, float)
        if not np.all(np.isfinite(q)):
            return None
        size = float(np.hypot(*q))
        if size == 0.0:
            return np.zeros(2)
        values, vectors = np.linalg.eigh(self._qq)
        seen = values >= MIN_EXCITATION_M2
        if not seen.any():
            return None
        along = vectors[:, seen]
        unseen = q - along @ (along.T @ q)
        if np.hypot(*unseen) > MAX_UNSEEN_SHARE * size:
            return None
        # J restricted to the seen directions (the pseudo-inverse of the normal matrix there).
        inverse = along @ np.diag(1.0 / values[seen]) @ along.T
        return self._uq @ inverse @ q
