"""The wrist camera's sensor: motion blur over the exposure, and shot plus read noise.

No ROS here.

Motion blur. A frame integrates the light over its exposure, which ends at the frame's stamp.
When the arm moves, the scene's image moves during it; the peg, rigid with the camera, does
not. What the camera measures lies on the block's top face, a plane, and between two camera
poses the image of a plane moves by a homography, H = K (R + t n^T / d) K^-1. So the frame is
the rendered (end-of-exposure) pinhole frame warped to N instants spread over the exposure (the
midpoints of N equal parts: their mean is the exposure's integral by the midpoint rule), N
chosen so successive copies lie at most MAX_STEP_PX apart, and averaged; the pixels the probe
covers (pybullet's segmentation) keep their rendered value. The blur's length is then the image
motion during the exposure, and a blurred hole's centroid sits where the hole was at mid-exposure.
Surfaces off that plane (the table, the block's sides) move with it too: exact for the camera's
rotation, off by their depth ratio for its translation, on surfaces no measurement uses.
Rendering the N instants instead would be exact everywhere and N times dearer. The warps
resample bilinearly, which smooths by up to a quarter of a sample^2; camera.render_frame warps
the samples before they are averaged into pixels, so in the supersampled windows around the
holes that is 1/16 px^2 (the rest of the frame, at one sample per pixel, gets the quarter).

Noise. variance = read_sigma^2 + shot_gain * signal, in grey levels: read noise does not depend
on brightness, photon shot noise (Poisson in electrons) grows with it; shot_gain is the grey
levels per electron.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

MAX_STEP_PX = 0.5    # largest image motion between successive blur copies
MAX_SAMPLES = 16     # blur copies per frame at most (longer blurs get coarser steps)
MIN_BLUR_PX = 0.02   # image motion below which a frame is left sharp


@dataclass(frozen=True)
class CameraMotion:
    """How the camera moved during one frame's exposure."""

    pose_at: Callable[[float], np.ndarray]  # fraction of the exposure (0 = start, 1 = the stamp) -> 4x4
    plane_z: float                          # m, base_link Z of the plane the blur follows (block top)
    rigid_body: int                         # pybullet body that moves with the camera (the probe)


def plane_motion(T_base_from: np.ndarray, T_base_to: np.ndarray, plane_z: float) -> np.ndarray:
    """3x3 homography, in normalised camera coordinates, from the camera at T_base_from to the one
    at T_base_to for the points of the horizontal plane Z = plane_z (base_link): R + t n^T / d."""
    R_f, t_f = T_base_from[:3, :3], T_base_from[:3, 3]
    R_t, t_t = T_base_to[:3, :3], T_base_to[:3, 3]
    normal = R_f[2, :]                 # the plane's normal (base Z) in the 'from' camera frame
    depth = plane_z - t_f[2]           # its offset there: normal . X = depth
    return R_t.T @ R_f + np.outer(R_t.T @ (t_f - t_t), normal) / depth


def _moved_px(H: np.ndarray, points_px: np.ndarray) -> float:
    """Largest displacement of points_px (N x 2) under H, ignoring points beyond the plane's horizon."""
    p = np.column_stack([points_px, np.ones(len(points_px))]) @ H.T
    ok = p[:, 2] > 1e-9
    if not ok.any():
        return 0.0
    moved = p[ok, :2] / p[ok, 2:] - points_px[ok]
    return float(np.max(np.hypot(moved[:, 0], moved[:, 1])))


def blur_motions(K: np.ndarray, T_base_end: np.ndarray, motion: CameraMotion,
                 points_px: np.ndarray) -> list[np.ndarray]:
    """plane_motion to the end of the exposure from each instant the blur samples; empty when the
    image (camera matrix K) moves less than MIN_BLUR_PX at points_px during the exposure."""
    start = plane_motion(motion.pose_at(0.0), T_base_end, motion.plane_z)
    length = _moved_px(K @ start @ np.linalg.inv(K), np.asarray(points_px, dtype=float))
    if not length >= MIN_BLUR_PX:
        return []
    n = min(MAX_SAMPLES, max(2, math.ceil(length / MAX_STEP_PX)))
    return [plane_motion(motion.pose_at((i + 0.5) / n), T_base_end, motion.plane_z) for i in range(n)]


def motion_blur(image: np.ndarray, still: np.ndarray, K: np.ndarray, motions: list[np.ndarray]) -> np.ndarray:
    """The mean over `motions` (blur_motions) of the scene in `image` (camera matrix K) as seen at
    each instant. `still`, the fraction of each pixel covered by what moves with the camera, keeps
    those pixels as rendered and takes no part in the scene's blur (a normalised average), so
    the peg is not smeared over its surroundings."""
    import cv2

    h, w = image.shape
    K_inv = np.linalg.inv(K)

    warps = [K @ M @ K_inv for M in motions]

    # dst(x) = layer(H x): the scene at each instant, from the end's rendering
    def mean_seen(layer: np.ndarray) -> np.ndarray:
        total = np.zeros_like(layer)
        for H in warps:
            total += cv2.warpPerspective(layer, H, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                         borderMode=cv2.BORDER_REPLICATE)
        return total / np.float32(len(motions))

    if not still.any():
        return mean_seen(image)
    scene = 1.0 - still
    weight = mean_seen(scene)
    blurred = np.divide(mean_seen(image * scene), weight, out=image.copy(), where=weight > 1e-3)
    return image * still + blurred * scene


def add_noise(image: np.ndarray, read_sigma: float, shot_gain: float, rng: np.random.Generator) -> np.ndarray:
    """image + Gaussian noise of variance read_sigma^2 + shot_gain * image (grey levels)."""
    if shot_gain == 0.0:  # read noise only: rng.normal, the stream test_lens_sensor's pinhole reference draws
        return image + rng.normal(0.0, read_sigma, image.shape).astype(np.float32)
    sigma = np.sqrt(np.float32(read_sigma) ** 2 + np.float32(shot_gain) * np.maximum(image, 0.0))
    return image + rng.standard_normal(image.shape, dtype=np.float32) * sigma
