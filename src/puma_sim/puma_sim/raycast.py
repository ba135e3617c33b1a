"""The textured styles' block and table, drawn by casting each sample's ray in numpy.

No ROS here. Why not let TinyRenderer draw them: its cost is per pixel it fills (about 0.5 us a
fragment here), so a table filling most of the frame costs 20-25 ms a frame on top of the 15
of a plain one (measured), and it samples textures at one texel per sample, unfiltered, so fine
grain aliases into flicker as the camera moves. The block and the table are axis-aligned planes, so
here each sample's ray is intersected with them (the block as a box, slab test; the table as a
plane), and the albedo is read from a mip-mapped texture at the level whose texel matches the
sample's footprint on the surface (texture.Pyramid, bilinear): the frame integrates the grain
over each pixel as a sensor does, and the windows around the holes, supersampled, see it finer.

The renderer still draws the probe and the holes' dark discs; its depth buffer decides, per
sample, whether they or the ray-cast surface is nearer (the probe going into a hole disappears
behind the top face). Lighting (lighting.py) is applied to every sample of these faces, those
the renderer drew on them too (the hole discs), so shadows and gloss cross them seamlessly.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from puma_sim.camera import FAR_M, NEAR_M
from puma_sim.lighting import Face, Lighting
from puma_sim.texture import Pyramid

if TYPE_CHECKING:
    from collections.abc import Sequence

ON_FACE_M = 3e-4  # a drawn sample this close to a face's plane lies on it (the hole discs)


@dataclass(frozen=True)
class TexturedFace:
    """A face and its albedo: texture coordinates (m) u = u_offset + u_sign * P[u_axis] (the
    texture's columns) and v = P[v_axis] - v_origin (its rows)."""

    face: Face
    albedo: Pyramid
    u_axis: int
    u_sign: float
    u_offset: float
    v_axis: int
    v_origin: float

    def albedo_at(self, P: Sequence[np.ndarray], footprint_m: np.ndarray) -> np.ndarray:
        u = np.float32(self.u_offset) + np.float32(self.u_sign) * P[self.u_axis]
        return self.albedo.sample(u, P[self.v_axis] - np.float32(self.v_origin), footprint_m)


@dataclass
class FlatScene:
    """The block (a box: `faces` keyed by (axis, outward)) on the table (an infinite plane)."""

    block_lo: np.ndarray
    block_hi: np.ndarray
    faces: dict[tuple[int, float], TexturedFace]
    table: TexturedFace
    lighting: Lighting

    def shade(self, grey: np.ndarray, depth: np.ndarray, T_base_cam: np.ndarray, focal_px: float,
              center: tuple[float, float], window: tuple[int, int, int, int], ss: int) -> np.ndarray:
        """Composite the block and table into the renderer's grey samples (h*ss x w*ss, 0..255)
        of one window, lit, in place. `depth` is the renderer's depth buffer for them, `center`
        the principal point and `window` (col0, row0, w, h) the window, in image pixels."""
        rows, cols = grey.shape
        x = ((window[0] + (np.arange(cols) - (ss - 1) / 2) / ss - center[0]) / focal_px).astype(np.float32)
        y = ((window[1] + (np.arange(rows) - (ss - 1) / 2) / ss - center[1]) / focal_px).astype(np.float32)
        R, eye = T_base_cam[:3, :3].astype(np.float32), T_base_cam[:3, 3]
        # Ray components (world) with unit optical z: a point at optical depth z is eye + z * ray.
        rays = [(x[None, :] * R[k, 0] + (y[:, None] * R[k, 1] + R[k, 2])).ravel() for k in range(3)]
        d = depth.ravel()
        drawn = d < 1.0
        drawn_z = np.full(d.shape, np.inf, np.float32)
        drawn_z[drawn] = FAR_M * NEAR_M / (FAR_M - (FAR_M - NEAR_M) * d[drawn])
        hit_z, hit_face = self._cast(eye, rays)
        flat = grey.reshape(-1)
        pixel_angle = np.float32(1.0 / (focal_px * ss))
        # The face each sample shows (-3: the renderer's sample is nearer, -2: nothing, -1: the
        # table, 0..: the block's faces).
        shown = np.where(hit_z < drawn_z, hit_face, np.int8(-3))
        drawn_idx = np.nonzero(drawn)[0]
        for code, tf in [*enumerate(self.faces.values()), (-1, self.table)]:
            mine = np.flatnonzero(shown == code)
            if len(mine):
                z = hit_z[mine]
                ray = [r[mine] for r in rays]
                P = [np.float32(eye[k]) + z * ray[k] for k in range(3)]
                # A sample's footprint: z / f across the ray, stretched by the slant along it.
                length = np.sqrt(ray[0] * ray[0] + ray[1] * ray[1] + ray[2] * ray[2])
                slant = np.abs(ray[tf.face.axis]) / length
                footprint = z * pixel_angle / np.sqrt(np.maximum(slant, np.float32(0.05)))
                albedo = tf.albedo_at(P, footprint)
                flat[mine] = np.float32(255.0) * albedo * self.lighting.factor(P, tf.face, eye)
            # Drawn samples lying on this face (the hole discs): its shadows and gloss too.
            near = (hit_face[drawn_idx] == code) & (np.abs(hit_z[drawn_idx] - drawn_z[drawn_idx]) < ON_FACE_M)
            on = drawn_idx[near]
            if len(on):
                P = [np.float32(eye[k]) + drawn_z[on] * rays[k][on] for k in range(3)]
                rendered = np.float32(self.lighting.rendered(tf.face))  # the renderer's own light there
                flat[on] *= self.lighting.factor(P, tf.face, eye) / rendered
        return grey

    def _cast(self, eye: np.ndarray, rays) -> tuple[np.ndarray, np.ndarray]:
        """Optical depth of each ray's first hit (float32, inf for none) and which face: the index
        of its (axis, outward) key in `faces`, -1 for the table, -2 for none."""
        n = len(rays[0])
        t_in = np.full(n, -np.inf, np.float32)
        t_out = np.full(n, np.inf, np.float32)
        entry = np.zeros(n, np.int8)
        with np.errstate(divide='ignore', invalid='ignore'):
            for k in range(3):
                inv = np.float32(1.0) / rays[k]
                t0 = (np.float32(self.block_lo[k] - eye[k])) * inv
                t1 = (np.float32(self.block_hi[k] - eye[k])) * inv
                near, far = np.fmin(t0, t1), np.fmax(t0, t1)
                later = near > t_in
                entry[later] = k
                np.maximum(t_in, near, out=t_in)
                np.minimum(t_out, far, out=t_out)
            t_table = np.float32(self.table.face.level - eye[2]) / rays[2]
        in_block = (t_in <= t_out) & (t_in > 0.0)
        on_table = t_table > 0.0
        hit_z = np.where(in_block, t_in, np.where(on_table, t_table, np.float32(np.inf)))
        codes = np.where(on_table, np.int8(-1), np.int8(-2))
        for index, (axis, sign) in enumerate(self.faces):
            # Entering through the face whose normal points back at the ray.
            facing = rays[axis] < 0.0 if sign > 0 else rays[axis] > 0.0
            codes[in_block & (entry == axis) & facing] = index
        return hit_z, codes
