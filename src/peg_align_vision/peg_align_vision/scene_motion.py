"""The scene's image motion near a point, between two frames: where a hidden hole goes.

While the hole is behind the peg's image, nothing of it is seen, but the surface around it is:
in a translation of the arm the table and the block move in the image as one, locally a shift,
and the hidden hole moves with them. Phase correlation of a patch around the hole's predicted
place, with the peg's self-mask weighted out (the peg does not move in the image, and left in it
would pull the estimate to zero), measures that shift to a fraction of a pixel wherever the
surface has texture (grain, scratches, other holes, the block's edges). Where it has none (the
plain scene's white table), the correlation peak is weak, and the shift is reported unknown:
the tracker then falls back on extrapolating the hole's own last motion.

No ROS here: numpy and OpenCV on 2-D uint8 arrays, (u, v) = (column, row) in pixels.
"""

from __future__ import annotations

import cv2
import numpy as np

PATCH_HALF_PX = 32  # the patch is 2 * this + 1 pixels on a side (clipped by the image border)
MIN_PATCH_PX = 24  # a patch clipped to less than this on a side is too small to tell
MIN_RESPONSE = 0.5  # phase correlation's peak (about 1 on a textured surface, 0.1-0.3 on noise alone)
MIN_VISIBLE_SHARE = 0.4  # at least this share of the patch's weight must lie outside the peg's mask
MASK_MARGIN_PX = 2  # the mask grown by this is left out (the self-mask's edge is not exact)
_MASK_SOFTEN_PX = 7  # beyond it the weight rises over this many pixels


def shift_near(before: np.ndarray, after: np.ndarray, u: float, v: float,
               mask: np.ndarray | None = None) -> np.ndarray | None:
    """The scene's image motion (du, dv) px around (u, v) from `before` to `after` (2-D uint8 of
    the same shape), or None when the patch there cannot tell (off the image, mostly the peg, or
    too little texture)."""
    rows, cols = before.shape
    if not (np.isfinite(u) and np.isfinite(v)):
        return None
    c, r = int(round(u)), int(round(v))
    c0, c1 = max(c - PATCH_HALF_PX, 0), min(c + PATCH_HALF_PX + 1, cols)
    r0, r1 = max(r - PATCH_HALF_PX, 0), min(r + PATCH_HALF_PX + 1, rows)
    if c1 - c0 < MIN_PATCH_PX or r1 - r0 < MIN_PATCH_PX:
        return None
    a = before[r0:r1, c0:c1].astype(np.float32)
    b = after[r0:r1, c0:c1].astype(np.float32)
    weight = cv2.createHanningWindow((c1 - c0, r1 - r0), cv2.CV_32F)
    full = float(weight.sum())
    if mask is not None:
        # Zero on the peg and a margin, rising smoothly away from it: a step in the weight would
        # be an edge that stays put.
        grown = cv2.dilate(mask[r0:r1, c0:c1], np.ones((3, 3), np.uint8),
                           iterations=MASK_MARGIN_PX + _MASK_SOFTEN_PX // 2).astype(np.float32)
        weight = weight * (1.0 - cv2.blur(grown, (_MASK_SOFTEN_PX, _MASK_SOFTEN_PX)))
    total = float(weight.sum())
    if total < MIN_VISIBLE_SHARE * full:
        return None
    # The weighted mean removed, so that the window's own outline (which does not move) is no edge.
    a -= float((a * weight).sum()) / total
    b -= float((b * weight).sum()) / total
    (du, dv), response = cv2.phaseCorrelate(a * weight, b * weight)
    if not response >= MIN_RESPONSE:
        return None
    return np.array([du, dv])
