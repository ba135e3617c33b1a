"""Synthetic test beds for the vision code: antialiased hole images and pinhole sweeps.

Used by the unit tests, the system tests and the benchmark; no ROS, no simulator.
Image convention as everywhere in this package: (u, v) = (column, row), (0, 0) at the centre
of the top-left pixel, so pixel (r, c) covers u in [c - 0.5, c + 0.5].
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Iterable

    from numpy.typing import ArrayLike

IMAGE_WIDTH = 256
IMAGE_HEIGHT = 242


def render_holes(holes: Iterable[tuple[float, float, float]], width: int = IMAGE_WIDTH,
                 height: int = IMAGE_HEIGHT, background: float = 150.0,
                 hole_level: float = 20.0, supersample: int = 16, noise_sigma: float = 0.0,
                 rng: np.random.Generator | None = None) -> np.ndarray:
    """A grey image with dark discs, each (u, v, radius_px), area-sampled (supersample^2 per px)."""
    image = np.full((height, width), float(background))
    offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
    for u, v, radius in holes:
        c0, c1 = max(int(math.floor(u - radius)) - 1, 0), min(int(math.ceil(u + radius)) + 2, width)
        r0, r1 = max(int(math.floor(v - radius)) - 1, 0), min(int(math.ceil(v + radius)) + 2, height)
        if c0 >= c1 or r0 >= r1:
            continue
        xs = (np.arange(c0, c1)[:, None] + offsets[None, :]).ravel()
        ys = (np.arange(r0, r1)[:, None] + offsets[None, :]).ravel()
        inside = (xs[None, :] - u) ** 2 + (ys[:, None] - v) ** 2 <= radius * radius
        cover = inside.reshape(r1 - r0, supersample, c1 - c0, supersample).mean(axis=(1, 3))
        patch = image[r0:r1, c0:c1]
        patch -= cover * (patch - hole_level)
    if noise_sigma > 0:
        image += (rng or np.random.default_rng()).normal(0.0, noise_sigma, image.shape)
    return np.clip(np.round(image), 0, 255).astype(np.uint8)


def _rot(axis: str, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return {'x': np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
            'y': np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            'z': np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


@dataclass(frozen=True)
class PinholeSweep:
    """A wrist camera turning with joint 6 above a flat surface, seen through a pinhole.

    Frame: joint-6 axis = z, pointing down to the surface at depth `depth_m` below the
    camera centre's plane. The camera sits `mount_offset_m` off the axis, looks along +z, tilted
    by `tilt_rad` about its x axis and rolled by `roll_rad` about the optical axis. The feature
    lies on the surface at `feature_xy_m` from the axis.
    """

    focal_px: float = 300.0
    cx: float = 127.5
    cy: float = 120.5
    depth_m: float = 0.2
    mount_offset_m: tuple[float, float] = (0.03, 0.01)
    tilt_rad: float = math.radians(10.0)
    roll_rad: float = math.radians(20.0)
    feature_xy_m: tuple[float, float] = (0.012, -0.006)

    def _camera(self, theta: float):
        r_flange = _rot('z', theta)
        r_mount = _rot('z', self.roll_rad) @ _rot('x', self.tilt_rad)
        centre = r_flange @ np.array([*self.mount_offset_m, 0.0])
        return r_flange @ r_mount, centre

    def project(self, theta: ArrayLike, point_m: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Image (u, v) of a world point at each joint angle theta (rad)."""
        thetas = np.atleast_1d(np.asarray(theta, dtype=float))
        u, v = np.empty(len(thetas)), np.empty(len(thetas))
        for i, th in enumerate(thetas):
            rot, centre = self._camera(th)
            p = rot.T @ (np.asarray(point_m, dtype=float) - centre)
            u[i] = self.cx + self.focal_px * p[0] / p[2]
            v[i] = self.cy + self.focal_px * p[1] / p[2]
        return u, v

    def feature(self, theta: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        return self.project(theta, [*self.feature_xy_m, self.depth_m])

    def axis_image(self, theta: float = 0.0) -> tuple[float, float]:
        """Image of the surface point under the rotation axis (what the ellipse centre approximates)."""
        u, v = self.project(theta, [0.0, 0.0, self.depth_m])
        return float(u[0]), float(v[0])

    def relative_depth_variation(self) -> float:
        """Half the feature's depth range over a turn, over the axis point's depth (camera frame)."""
        rot, centre = self._camera(0.0)
        z_axis = (rot.T @ (np.array([0.0, 0.0, self.depth_m]) - centre))[2]
        return math.hypot(*self.feature_xy_m) * abs(math.sin(self.tilt_rad)) / z_axis

    def arc(self, start_rad: float = 0.0, span_rad: float = math.pi / 2, n: int = 100, noise_px: float = 0.0,
            rng: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Samples (theta, u, v) over an arc, uniform in theta, with Gaussian pixel noise."""
        theta = start_rad + np.linspace(0.0, span_rad, n)
        u, v = self.feature(theta)
        if noise_px > 0:
            rng = rng or np.random.default_rng()
            u = u + rng.normal(0.0, noise_px, n)
            v = v + rng.normal(0.0, noise_px, n)
        return theta, u, v


TIP_TO_FLANGE_M = 0.12  # peg tip to flange along joint 6
TOOL_DOWN = np.diag([1.0, -1.0, -1.0])  # flange z along -Z world


@dataclass(frozen=True)
class CameraMount:
    """A pinhole wrist camera on a tool-down flange that turns with joint 6 (no lens, no arm):
    the geometry of the control tests' synthetic cell and of the contract's test driver."""

    offset_m: float = 0.05  # from the joint-6 axis
    azimuth_rad: float = 0.3  # where around the axis
    tilt_rad: float = math.radians(10)  # optical axis leaning towards the rotation axis
    roll_rad: float = 0.7  # about the optical axis
    height_m: float = 0.03  # above the flange
    focal_px: float = 121 / math.tan(math.radians(25))  # 50 deg vertical field of view

    @classmethod
    def random(cls, rng: np.random.Generator) -> CameraMount:
        return cls(offset_m=rng.uniform(0.03, 0.08), azimuth_rad=rng.uniform(-math.pi, math.pi),
                   tilt_rad=math.radians(rng.uniform(0, 25)), roll_rad=rng.uniform(-math.pi, math.pi),
                   focal_px=121 / math.tan(math.radians(rng.uniform(22, 28))))

    def project(self, x: float, y: float, z: float, theta6: float, point: ArrayLike) -> np.ndarray | None:
        """Image (u, v) of a world point with the peg tip at (x, y, z) and joint 6 at theta6, in a
        IMAGE_WIDTH x IMAGE_HEIGHT image; None when it is behind the camera."""
        r_flange = _rot('z', theta6) @ TOOL_DOWN
        flange = np.array([x, y, z + TIP_TO_FLANGE_M])
        in_flange = _rot('z', self.azimuth_rad) @ np.array([self.offset_m, 0.0, -self.height_m])
        r_cam = r_flange @ _rot('z', self.azimuth_rad) @ _rot('y', -self.tilt_rad) @ _rot('z', self.roll_rad)
        pc = r_cam.T @ (np.asarray(point, dtype=float) - (flange + r_flange @ in_flange))
        if pc[2] <= 1e-3:
            return None
        return np.array([self.focal_px * pc[0] / pc[2] + (IMAGE_WIDTH - 1) / 2,
                         self.focal_px * pc[1] / pc[2] + (IMAGE_HEIGHT - 1) / 2])
