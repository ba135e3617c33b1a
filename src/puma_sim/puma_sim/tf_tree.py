"""The arm's TF tree, frame for frame as the URDF (urdf.py) names it: what RViz2 needs to draw
the arm from robot_description. No ROS here.

Joint i turns link i about its z axis, after link i-1's fixed part (standard DH: Tz(d) Tx(a)
Rx(alpha) of the link before); the flange is link 6's fixed part, and the tool frame (the peg's
tip) lies probe_length along the flange's z. The camera has no frame: its mount is what the
method does not need to know.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from puma_sim import kinematics, names

if TYPE_CHECKING:
    from numpy.typing import ArrayLike


def _fixed_part(link: kinematics.DHLink) -> np.ndarray:
    return kinematics.dh_transform(0.0, link)


def _turn(q: float) -> np.ndarray:
    return kinematics.dh_transform(q, kinematics.DHLink(0.0, 0.0, 0.0))


def joint_transforms(q: ArrayLike) -> list[tuple[str, str, np.ndarray]]:
    """(parent, child, 4x4 parent->child) for the six revolute joints at angles q (rad)."""
    q = np.asarray(q, dtype=float).reshape(6)
    out = []
    for i in range(6):
        origin = _fixed_part(kinematics.DH[i - 1]) if i > 0 else np.eye(4)
        out.append((names.LINK_FRAMES[i], names.LINK_FRAMES[i + 1], origin @ _turn(q[i])))
    return out


def static_transforms(probe_length: float) -> list[tuple[str, str, np.ndarray]]:
    """(parent, child, 4x4) of the fixed joints: link 6 -> flange -> the peg's tip."""
    tip = np.eye(4)
    tip[2, 3] = probe_length
    return [(names.LINK_FRAMES[-1], names.FLANGE_FRAME, _fixed_part(kinematics.DH[-1])),
            (names.FLANGE_FRAME, names.TOOL_FRAME, tip)]
