"""Puma 560 kinematics (standard DH, Corke's `Puma560`): forward and closed-form inverse.

No ROS here. Frames: `base_link` is DH frame 0 (on the floor, the pedestal is inside d1),
`flange` is DH frame 6. Units: metres, radians.

The one arm configuration `inverse` returns: right arm, elbow up, wrist not flipped, i.e.
Corke's "run". "Not flipped" is taken as cos(q4) >= 0 (q4 in (-90, 90] deg): for the
tool-down posture this stays continuous where the forearm passes the vertical (q5 crosses 0),
whereas Corke's formula (sign of q5 fixed) would jump q4 by 180 deg there and out of its limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Iterable

    from numpy.typing import ArrayLike


@dataclass(frozen=True)
class DHLink:
    d: float      # m
    a: float      # m
    alpha: float  # rad


# Standard DH table, docs/design.md section 4 (d1 includes the pedestal).
DH = (
    DHLink(d=0.67183, a=0.0, alpha=math.pi / 2),
    DHLink(d=0.0, a=0.4318, alpha=0.0),
    DHLink(d=0.15005, a=0.0203, alpha=-math.pi / 2),
    DHLink(d=0.4318, a=0.0, alpha=math.pi / 2),
    DHLink(d=0.0, a=0.0, alpha=-math.pi / 2),
    DHLink(d=0.0, a=0.0, alpha=0.0),
)

# Joint limits (rad), docs/design.md section 4.
JOINT_LIMITS = tuple((math.radians(lo), math.radians(hi)) for lo, hi in (
    (-160.0, 160.0), (-45.0, 225.0), (-225.0, 45.0), (-110.0, 170.0), (-100.0, 100.0), (-266.0, 266.0)))

CONFIGURATION = 'right arm, elbow up, wrist not flipped (cos q4 >= 0)'


class KinematicsError(ValueError):
    """A pose the arm cannot take in its configuration; the message says why."""


class UnreachableError(KinematicsError):
    """No inverse-kinematics solution: the pose is out of the arm's reach."""


class JointLimitError(KinematicsError):
    """A solution exists but a joint would pass its limit."""


def dh_transform(theta: float, link: DHLink) -> np.ndarray:
    """Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa = math.cos(link.alpha), math.sin(link.alpha)
    return np.array([[ct, -st * ca, st * sa, link.a * ct],
                     [st, ct * ca, -ct * sa, link.a * st],
                     [0.0, sa, ca, link.d],
                     [0.0, 0.0, 0.0, 1.0]])


def forward(q: ArrayLike) -> np.ndarray:
    """base_link -> flange 4x4 transform for six joint angles (rad)."""
    q = np.asarray(q, dtype=float).reshape(6)
    T = np.eye(4)
    for theta, link in zip(q, DH):
        T = T @ dh_transform(theta, link)
    return T


def check_limits(q: Iterable[float], tol: float = 1e-9) -> None:
    """Raise JointLimitError naming the first joint outside its limits."""
    for i, (value, (lo, hi)) in enumerate(zip(q, JOINT_LIMITS)):
        if not lo - tol <= value <= hi + tol:
            raise JointLimitError(
                f'joint_{i + 1} would be at {math.degrees(value):.1f} deg, outside its limits '
                f'[{math.degrees(lo):.0f}, {math.degrees(hi):.0f}] deg')


def _wrap(angle: float) -> float:
    return math.atan2(math.sin(angle), math.cos(angle))


def _nearest_in_limits(angle: float, reference: float, limits: tuple[float, float]) -> float:
    """The 2*pi-equivalent of `angle` closest to `reference` that is within `limits` (if any)."""
    lo, hi = limits
    base = reference + _wrap(angle - reference)
    candidates = [base + k * 2 * math.pi for k in (-2, -1, 0, 1, 2)]
    inside = [c for c in candidates if lo - 1e-12 <= c <= hi + 1e-12]
    pool = inside or candidates
    return min(pool, key=lambda c: abs(c - reference))


def inverse(T: ArrayLike, q6_near: float = 0.0) -> np.ndarray:
    """Closed-form joint angles (rad) for a base_link -> flange pose, in CONFIGURATION.

    q6 is the 2*pi-equivalent nearest `q6_near` that is within its limit. Raises
    UnreachableError or JointLimitError (both ValueError) with the reason.
    """
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise UnreachableError('the pose must be a finite 4x4 transform')
    d1, a2, d3, a3, d4 = DH[0].d, DH[1].a, DH[2].d, DH[2].a, DH[3].d
    px, py, pz = T[:3, 3]  # wrist centre = flange origin (d6 = 0)

    # Joint 1, right arm: the wrist centre is at +r along the arm's plane, offset -d3 across it.
    rho2 = px * px + py * py - d3 * d3
    if rho2 < 0:
        raise UnreachableError(f'wrist centre ({px:.3f}, {py:.3f}) m is within d3 = {d3} m of the base axis')
    r = math.sqrt(rho2)
    q1 = math.atan2(py, px) - math.atan2(-d3, r)

    # Joints 2, 3: planar two-link arm, upper arm a2, forearm L at angle phi to its DH x axis.
    z = pz - d1
    L = math.hypot(a3, d4)
    phi = math.atan2(d4, a3)
    cos_beta = (r * r + z * z - a2 * a2 - L * L) / (2 * a2 * L)
    if abs(cos_beta) > 1.0:
        raise UnreachableError(f'wrist centre ({px:.3f}, {py:.3f}, {pz:.3f}) m is out of reach '
                               f'(distance {math.hypot(r, z):.3f} m from the shoulder)')
    beta = -math.acos(min(1.0, cos_beta))  # elbow up
    q2 = math.atan2(z, r) - math.atan2(L * math.sin(beta), a2 + L * math.cos(beta))
    q3 = beta - phi

    # Wrist: R36 = Rz(q4) Ry(-q5) Rz(q6).
    R03 = np.eye(4)
    for theta, link in zip((q1, q2, q3), DH[:3]):
        R03 = R03 @ dh_transform(theta, link)
    M = R03[:3, :3].T @ T[:3, :3]
    s5_abs = math.hypot(M[0, 2], M[1, 2])
    q4 = math.atan2(-M[1, 2], -M[0, 2]) if s5_abs > 1e-12 else 0.0
    if math.cos(q4) < 0:  # keep the wrist unflipped; the other sign of q5 gives the same pose
        q4 = _wrap(q4 + math.pi)
    c4, s4 = math.cos(q4), math.sin(q4)
    # With q4 known: (M02, M12) = -s5 (c4, s4), M22 = c5; row 3 = (s5 c6, -s5 s6, c5).
    s5 = -(c4 * M[0, 2] + s4 * M[1, 2])
    q5 = math.atan2(s5, M[2, 2])
    # q6 from the first two columns rotated back by q4 and q5 (well-conditioned even at q5 = 0).
    R = (_rz(q4) @ _ry(-q5)).T @ M
    q6 = math.atan2(R[1, 0], R[0, 0])

    q = [_wrap(q1), q2, q3, q4, q5, q6]
    for i in (1, 2):
        q[i] = _nearest_in_limits(q[i], sum(JOINT_LIMITS[i]) / 2, JOINT_LIMITS[i])
    q[5] = _nearest_in_limits(q6, q6_near, JOINT_LIMITS[5])
    check_limits(q)
    return np.array(q)


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


# --- tool pointing down: the working posture --------------------------------------------------

# Flange orientation with its z axis straight down (-Z base_link) and its x axis along +X:
# what joint 6 then adds is a turn about the tool axis.
TOOL_DOWN = np.diag([1.0, -1.0, -1.0])


def tool_down_joints(x: float, y: float, z: float, theta6: float, probe_length: float) -> np.ndarray:
    """Joint angles putting the peg tip at (x, y, z) m in base_link, tool straight down, q6 = theta6.

    With the tool down, q1..q5 depend on the position only; joint 6 turns about the tool axis.
    Raises UnreachableError / JointLimitError.
    """
    values = (x, y, z, theta6, probe_length)
    if not all(math.isfinite(v) for v in values):
        raise UnreachableError(f'non-finite target {values}')
    T = np.eye(4)
    T[:3, :3] = TOOL_DOWN
    T[:3, 3] = (x, y, z + probe_length)
    q = inverse(T)
    q[5] = theta6
    check_limits(q)
    return q


def tip_pose(q: ArrayLike, probe_length: float) -> np.ndarray:
    """base_link -> peg-tip 4x4 transform (the tip lies on the flange z axis)."""
    T = forward(q)
    T[:3, 3] = T[:3, 3] + probe_length * T[:3, 2]
    return T


def quaternion_xyzw(R: np.ndarray) -> list[float]:
    """(x, y, z, w) of a rotation matrix (Shepperd's method: from its largest component, so a
    half turn, w = 0, as of the tool pointing down, is as exact as any other rotation; taking
    each component's sign from R's antisymmetric part alone flips them at random there)."""
    trace = R[0, 0] + R[1, 1] + R[2, 2]
    k = int(np.argmax([trace, R[0, 0], R[1, 1], R[2, 2]]))
    if k == 0:
        s = 2.0 * math.sqrt(max(1.0 + trace, 0.0))
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, s / 4]
    else:
        i = k - 1
        j, m = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1.0 + R[i, i] - R[j, j] - R[m, m], 0.0))
        q = [0.0, 0.0, 0.0, (R[m, j] - R[j, m]) / s]
        q[i], q[j], q[m] = s / 4, (R[j, i] + R[i, j]) / s, (R[m, i] + R[i, m]) / s
    return [float(c) for c in q]
