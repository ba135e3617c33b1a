"""The cell's lamp: a fixed light in the world, a gloss that moves with the camera, soft shadows.

No ROS here. What TinyRenderer (pybullet 3.2.7) does with a light, read from its shader and
measured here:

- each fragment gets ambient + diffuse * max(0, n.l), with the normal and `lightDirection` in
  world coordinates: the Lambertian shading of a matte surface under a distant lamp, which
  rightly does not depend on where the camera is;
- its "specular" term is pow(max(r.z, 0), 2) for the light reflected about the normal, r: it
  depends on the normal and the light only, never on the viewer, so it cannot make a highlight;
- its shadow pass (`shadow=1`) multiplies the direct light by 0.8 where a shadow map says so.
  The map has the rendered image's size and is seen through the camera's own projection from a
  point `lightDistance` along the light direction from the world origin: at 84 deg and 2 m a
  texel is about 15 mm, so the probe (6 mm) casts nothing (measured: shadow=1 changes no pixel
  of this scene), the shadow is hard, and for the sub-windows around the holes (an off-centre
  narrow frustum) the map would cover another region than the full frame's.

So the lamp's effect on the scene's flat faces is computed here, per sample (raycast.py):

    light = ambient * open_sky + visible * (diffuse * max(0, n.l) + gloss * lobe)

- `visible` is the share of the lamp, a disc of angular radius `angular_radius_rad`, that the
  shadow casters leave uncovered: capsules (the probe, wrist, camera body, forearm) and boxes
  (the block, over the table). The penumbra grows with the occluder's distance: the probe's
  tip casts a faint narrow shadow, the wrist a broad soft one.
- `lobe` is Ward's anisotropic highlight around the lamp's mirror direction (peak 1): it moves
  with the camera, stretched across the machining grain for metal.
- `open_sky` darkens the ambient light in the table's crease along the block's foot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import ArrayLike

BOX_SLICES = 8          # horizontal slices a box's shadow is computed from
CREASE_DARKENING = 0.3  # share of the ambient light lost right at the foot of a box on the table
CREASE_M = 0.006        # ... fading over this distance from it


@dataclass(frozen=True)
class Light:
    """A distant lamp: direction towards it (world), the ambient and diffuse shares, and its
    apparent size (the softness of the shadows)."""

    direction: tuple[float, float, float]
    ambient: float
    diffuse: float
    angular_radius_rad: float

    @cached_property
    def unit(self) -> np.ndarray:
        d = np.asarray(self.direction, dtype=float)
        return d / np.linalg.norm(d)

    def renderer_kwargs(self) -> dict:
        """getCameraImage's light arguments: the renderer's shadow and specular are off (see above)."""
        return dict(lightDirection=self.unit.tolist(), lightColor=[1.0, 1.0, 1.0], lightDistance=2.0,
                    shadow=0, lightAmbientCoeff=self.ambient, lightDiffuseCoeff=self.diffuse,
                    lightSpecularCoeff=0.0)

    def lambert(self, normals: ArrayLike) -> np.ndarray:
        """The renderer's light factor for unit normals (... x 3): ambient + diffuse * max(0, n.l)."""
        return self.ambient + self.diffuse * np.maximum(np.asarray(normals) @ self.unit, 0.0)


@dataclass(frozen=True)
class Face:
    """An axis-aligned flat face: its plane P[axis] == level and outward normal `outward` (+1 or
    -1) along `axis` (its extent is the caller's). `gloss` is its highlight's peak in units of
    the lamp's direct light, `roughness_rad` the lobe's widths along the tangent axis
    `grain_axis` and across it."""

    axis: int
    level: float
    outward: float
    gloss: float = 0.0
    roughness_rad: tuple[float, float] = (0.3, 0.3)
    grain_axis: int = 0

    @property
    def normal(self) -> np.ndarray:
        n = np.zeros(3)
        n[self.axis] = self.outward
        return n


@dataclass(frozen=True)
class Capsule:
    """A shadow caster: a segment p0-p1 with radius r0 at p0 and r1 at p1 (a tapered cylinder)."""

    p0: np.ndarray
    p1: np.ndarray
    r0: float
    r1: float


@dataclass(frozen=True)
class Box:
    """A shadow caster that is an axis-aligned box standing on the table (the block)."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]


def disc_share_below(x: ArrayLike) -> np.ndarray:
    """Share of a unit disc's area on the side x' < x of a chord at x (clipped to [-1, 1])."""
    x = np.clip(x, -1.0, 1.0)
    return (np.arccos(-x) + x * np.sqrt(1.0 - x * x)) / math.pi


@dataclass
class Lighting:
    """The lamp over the scene; `casters` (capsules) follow the arm (`set_casters`).

    Points are given as three float32 arrays (x, y, z): the hot loops then run on contiguous
    vectors (this is done for every sample of every frame)."""

    light: Light
    boxes: list[Box] = field(default_factory=list)
    casters: list[Capsule] = field(default_factory=list)
    _bounds: dict = field(default_factory=dict)  # face -> the casters' shadow boxes on it

    def set_casters(self, casters: list[Capsule]) -> None:
        self.casters = casters
        self._bounds.clear()

    def rendered(self, face: Face) -> float:
        """The renderer's own light factor on this face (no shadow, no gloss)."""
        return float(self.light.lambert(face.normal))

    def factor(self, P: Sequence[np.ndarray], face: Face, eye: np.ndarray) -> np.ndarray:
        """The light factor (module docstring) at points P = (x, y, z) of `face` seen from `eye`."""
        n_dot_l = float(face.normal @ self.light.unit)
        ambient = np.float32(self.light.ambient) * self._open_sky(P, face)
        if n_dot_l <= 0.0:
            return ambient  # facing away from the lamp
        direct = np.float32(self.light.diffuse * n_dot_l)
        if face.gloss > 0.0:
            direct = direct + np.float32(face.gloss) * self._lobe(P, eye, face)
        return ambient + self._visibility(P, face) * direct

    def _open_sky(self, P, face: Face) -> np.ndarray:
        """Share of the ambient light reaching points of `face`: the table's crease along the
        foot of a box gets less (the box hides part of the room), fading over CREASE_M."""
        sky = np.ones(len(P[0]), np.float32)
        if face.axis != 2:
            return sky
        reach = 5 * CREASE_M  # the crease is gone (< 1 %) beyond this
        for box in self.boxes:
            if face.level < box.hi[2]:
                near = np.flatnonzero((P[0] > box.lo[0] - reach) & (P[0] < box.hi[0] + reach)
                                      & (P[1] > box.lo[1] - reach) & (P[1] < box.hi[1] + reach))
                gap = np.maximum(_outside_footprint(P[0][near], P[1][near], box), 0.0)
                sky[near] *= 1.0 - np.float32(CREASE_DARKENING) * np.exp(gap * np.float32(-1.0 / CREASE_M))
        return sky

    def _lobe(self, P, eye: np.ndarray, face: Face) -> np.ndarray:
        """Ward's anisotropic highlight lobe (peak 1) at points P seen from `eye`."""
        view = [np.float32(eye[k]) - P[k] for k in range(3)]
        inv = 1.0 / np.sqrt(view[0] * view[0] + view[1] * view[1] + view[2] * view[2])
        half = [view[k] * inv + np.float32(self.light.unit[k]) for k in range(3)]
        across = 3 - face.axis - face.grain_axis
        a_along, a_across = face.roughness_rad
        tan2 = ((half[face.grain_axis] * np.float32(1 / a_along)) ** 2
                + (half[across] * np.float32(1 / a_across)) ** 2)
        h_n = np.maximum(half[face.axis] * np.float32(face.outward), np.float32(1e-3))
        return np.exp(-tan2 / (h_n * h_n))  # |half| cancels: only ratios of its components matter

    def _visibility(self, P, face: Face) -> np.ndarray:
        """Share of the lamp's disc seen from each point (1 = fully lit)."""
        visible = np.ones(len(P[0]), np.float32)
        l_dir, alpha = self.light.unit, self.light.angular_radius_rad
        bounds = self._bounds.get(face)
        if bounds is None:
            bounds = self._bounds[face] = self._shadow_bounds(face)
        if not bounds:
            return visible
        a, b = [k for k in range(3) if k != face.axis]
        for caster, (lo, hi) in bounds:
            near = np.flatnonzero((P[a] > lo[a]) & (P[a] < hi[a]) & (P[b] > lo[b]) & (P[b] < hi[b]))
            if len(near):
                share_of = _capsule_share if isinstance(caster, Capsule) else _box_share
                visible[near] *= 1.0 - share_of([p[near] for p in P], l_dir, alpha, caster)
        return visible

    def _shadow_bounds(self, face: Face) -> list:
        """(caster, (lo, hi)): the bounding box of each caster's shadow on `face`, widened by its
        radius and the penumbra; casters that cannot shadow the face are left out."""
        out = []
        for cap in self.casters:
            box = self._shadow_box(face, (cap.p0, cap.p1), max(cap.r0, cap.r1))
            if box is not None:
                out.append((cap, box))
        for block in self.boxes:
            if face.axis != 2 or face.level >= block.hi[2]:
                continue  # a box shadows the table only (its own faces are lit or not by n.l)
            tops = [np.array([x, y, block.hi[2]]) for x in (block.lo[0], block.hi[0])
                    for y in (block.lo[1], block.hi[1])]
            box = self._shadow_box(face, tops, 0.0)
            if box is not None:
                out.append((block, box))
        return out

    def _shadow_box(self, face: Face, tops, radius: float):
        """Bounding box (lo, hi) on `face` of the shadow of points `tops`, widened by `radius` and
        the penumbra; None when none of them is in front of the face."""
        l_dir, alpha = self.light.unit, self.light.angular_radius_rad
        along = l_dir[face.axis] * face.outward
        feet, reach = [], radius
        for p in tops:
            dist = (p[face.axis] - face.level) * face.outward / along  # along the ray from the face
            if dist > 0:
                feet.append(p - l_dir * dist)
                reach = max(reach, radius + alpha * dist * 1.1)
        if not feet:
            return None
        return np.min(feet, axis=0) - reach, np.max(feet, axis=0) + reach


def _capsule_share(P, l_dir: np.ndarray, alpha: float, cap: Capsule) -> np.ndarray:
    """Share of the lamp's disc a tapered capsule hides from each point P = (x, y, z).

    The ray P + t l passes the capsule's axis at distance `gap` where the axis has radius r;
    seen from P the lamp is a disc of radius alpha * t there, and the capsule a band of
    half-width r at offset `gap`: the share is the disc's area inside the band."""
    d = cap.p1 - cap.p0
    w = [P[k] - np.float32(cap.p0[k]) for k in range(3)]
    b, c = float(l_dir @ d), float(d @ d)
    lf, df = l_dir.astype(np.float32), d.astype(np.float32)
    p = w[0] * lf[0] + w[1] * lf[1] + w[2] * lf[2]
    q = w[0] * df[0] + w[1] * df[1] + w[2] * df[2]
    denom = c - b * b
    if denom > 1e-12:
        s = np.clip((q - p * np.float32(b)) * np.float32(1.0 / denom), 0.0, 1.0)
    else:
        s = np.zeros_like(p)
    t = s * np.float32(b) - p
    gap2 = sum((w[k] + t * lf[k] - s * df[k]) ** 2 for k in range(3))
    gap = np.sqrt(gap2)
    radius = np.float32(cap.r0) + s * np.float32(cap.r1 - cap.r0)
    inv_lamp = 1.0 / np.maximum(np.float32(alpha) * t, np.float32(1e-6))
    share = disc_share_below((gap + radius) * inv_lamp) - disc_share_below((gap - radius) * inv_lamp)
    return np.where(t > 0.0, share, np.float32(0.0)).astype(np.float32)




def _box_share(P, l_dir: np.ndarray, alpha: float, box: Box) -> np.ndarray:
    """Share of the lamp's disc a box hides from points P = (x, y, z) below its top: the largest
    share any of its horizontal slices hides (each slice's edge taken as a straight chord)."""
    z0, z1 = box.lo[2], box.hi[2]
    heights = (z0 + (z1 - z0) * np.arange(1, BOX_SLICES + 1) / BOX_SLICES).astype(np.float32)
    rise = heights[None, :] - P[2][:, None]  # N x slices: height of each slice above the point
    outside = _outside_footprint(P[0][:, None] + rise * np.float32(l_dir[0] / l_dir[2]),
                                 P[1][:, None] + rise * np.float32(l_dir[1] / l_dir[2]), box)
    lamp = np.maximum(np.float32(alpha / l_dir[2]) * rise, np.float32(1e-6))  # alpha x distance
    share = np.where(rise > 0.0, disc_share_below(-outside / lamp), np.float32(0.0))
    return share.max(axis=1)


def _outside_footprint(x: np.ndarray, y: np.ndarray, box: Box) -> np.ndarray:
    """Signed distance (m) of points (x, y) from a box's footprint (positive outside)."""
    dx = np.abs(x - np.float32((box.lo[0] + box.hi[0]) / 2)) - np.float32((box.hi[0] - box.lo[0]) / 2)
    dy = np.abs(y - np.float32((box.lo[1] + box.hi[1]) / 2)) - np.float32((box.hi[1] - box.lo[1]) / 2)
    return np.hypot(np.maximum(dx, 0.0), np.maximum(dy, 0.0)) + np.minimum(np.maximum(dx, dy), 0.0)
