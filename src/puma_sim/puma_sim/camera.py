"""The wrist camera: mount transform, pinhole model, and TinyRenderer matrices and rendering.

No ROS here. Image convention (the tracker's, FeaturePoint.msg): u = column, v = row, in
pixels, (0, 0) at the centre of the top-left pixel. The pinhole model is

    u = f * x / z + (W - 1) / 2,   v = f * y / z + (H - 1) / 2

for a point (x, y, z) in the camera's optical frame (z forward, x right, y down).

TinyRenderer samples at pixel corners (sim-notes.md), which after averaging ss x ss blocks puts
the image 1/(2 ss) px off that model (+ in u, - in v). `projection_matrix` shifts the frustum
by exactly that, so every rendering (any supersampling, full frame or sub-window) follows the
model above and ground truth needs no correction.

`project` is that pinhole model. The lens (lens.py: distortion, vignetting) and the sensor
(sensor.py: motion blur, noise) act on the rendered pinhole frame in `render_frame`; ground
truth goes through the same distortion (`SimWorld.project`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from puma_sim import lens, sensor

if TYPE_CHECKING:
    from collections.abc import Sequence
    from types import ModuleType

    from numpy.typing import ArrayLike

    from puma_sim.params import SimParams
    from puma_sim.scene import SceneLook

# Randomised mount ranges (a `seed` draws the mount, docs/design.md section 4): offset from the
# joint-6 axis, tilt, roll.
OFFSET_RANGE_M = (0.030, 0.080)
TILT_RANGE_RAD = (0.0, math.radians(25.0))
ROLL_RANGE_RAD = (-math.pi, math.pi)

SENSOR_GAIN = 0.8  # keeps the white table (the renderer's background) off saturation
NEAR_M = 0.005   # clipping planes of the rendering frustum
FAR_M = 2.0


@dataclass(frozen=True)
class CameraMount:
    """Flange -> camera optical frame: what the controller never knows.

    The optical centre sits `offset_m` from the joint-6 axis in direction `azimuth_rad` (about
    flange z, from flange x) and `drop_m` along flange z (below the flange in the working
    posture). The optical axis starts along flange z, is tilted by `tilt_rad` towards the
    axis (so the peg's neighbourhood stays in view, as on the paper's rig), then rolled by
    `roll_rad` about itself.
    """

    offset_m: float
    tilt_rad: float
    roll_rad: float
    azimuth_rad: float
    drop_m: float

    def transform(self) -> np.ndarray:
        """4x4 flange -> optical frame."""
        T = np.eye(4)
        T[:3, :3] = rot_z(self.azimuth_rad) @ rot_y(-self.tilt_rad) @ rot_z(self.roll_rad)
        T[:3, 3] = rot_z(self.azimuth_rad) @ np.array([self.offset_m, 0.0, self.drop_m])
        return T


MAX_BUMP_RAD = 0.5   # the largest knock camera_bump_* take: beyond it the camera is not on its bracket
MAX_BUMP_M = 0.05


def rpy_matrix(rpy: ArrayLike) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll): roll, pitch, yaw about fixed axes (URDF's and tf2's rpy)."""
    (cr, cp, cy), (sr, sp, sy) = np.cos(rpy), np.sin(rpy)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def pose_matrix(rpy_rad: ArrayLike, xyz_m: ArrayLike) -> np.ndarray:
    """4x4 [R(rpy) | xyz]: a frame given as URDF gives one (rotation, then the origin)."""
    T = np.eye(4)
    T[:3, :3] = rpy_matrix(np.asarray(rpy_rad, dtype=float))
    T[:3, 3] = np.asarray(xyz_m, dtype=float)
    return T


def bump_transform(rpy_rad: ArrayLike, xyz_m: ArrayLike) -> np.ndarray:
    """4x4 optical frame before a knock -> after it: a rotation (rpy about the optical frame's
    axes) and a shift (in that frame), as camera_bump_rpy_rad and camera_bump_xyz_m give them."""
    return pose_matrix(rpy_rad, xyz_m)


def bump_problems(rpy_rad: Sequence[float], xyz_m: Sequence[float]) -> list[str]:
    """Why a camera bump cannot be applied (empty when it can)."""
    out = []
    for name, value, limit, unit in (('camera_bump_rpy_rad', rpy_rad, MAX_BUMP_RAD, 'rad'),
                                     ('camera_bump_xyz_m', xyz_m, MAX_BUMP_M, 'm')):
        if len(value) != 3:
            out.append(f'{name} must have 3 values')
        elif not all(math.isfinite(float(v)) for v in value):
            continue  # SimParams.problems says so for every list
        elif name.endswith('rpy_rad'):
            R = rpy_matrix(np.asarray(value, dtype=float))
            angle = math.acos(max(-1.0, min(1.0, (np.trace(R) - 1.0) / 2.0)))
            if angle > limit:
                out.append(f'{name} turns the camera by {angle:.3f} {unit}: more than {limit:g} {unit} '
                           f'is not a knock on the bracket')
        elif math.hypot(*map(float, value)) > limit:
            out.append(f'{name} moves the camera by {math.hypot(*map(float, value)):.3f} {unit}: more than '
                       f'{limit:g} {unit} is not a knock on the bracket')
    return out


def random_mount(seed: int, azimuth_rad: float, drop_m: float) -> CameraMount:
    """A mount drawn uniformly from the documented ranges (offset, tilt, roll) for a seed."""
    rng = np.random.default_rng(seed)
    return CameraMount(offset_m=float(rng.uniform(*OFFSET_RANGE_M)),
                       tilt_rad=float(rng.uniform(*TILT_RANGE_RAD)),
                       roll_rad=float(rng.uniform(*ROLL_RANGE_RAD)),
                       azimuth_rad=azimuth_rad, drop_m=drop_m)


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class Intrinsics:
    width: int
    height: int
    focal_px: float

    @classmethod
    def from_fov(cls, width: int, height: int, vertical_fov_rad: float) -> Intrinsics:
        return cls(width, height, (height / 2.0) / math.tan(vertical_fov_rad / 2.0))

    @property
    def center(self) -> tuple[float, float]:
        return (self.width - 1) / 2.0, (self.height - 1) / 2.0


def project(T_base_cam: np.ndarray, intr: Intrinsics,
            points: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixel coordinates (u, v) of base_link points (N x 3) and whether each is in front (z > 0)."""
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    R, t = T_base_cam[:3, :3], T_base_cam[:3, 3]
    cam = (pts - t) @ R  # R^T (p - t), row-wise
    z = cam[:, 2]
    in_front = z > NEAR_M
    safe = np.where(in_front, z, np.nan)
    cu, cv = intr.center
    return intr.focal_px * cam[:, 0] / safe + cu, intr.focal_px * cam[:, 1] / safe + cv, in_front


def in_image(u: ArrayLike, v: ArrayLike, intr: Intrinsics, margin_px: float = 0.0) -> np.ndarray:
    u, v = np.asarray(u), np.asarray(v)
    with np.errstate(invalid='ignore'):
        return ((u >= -0.5 + margin_px) & (u <= intr.width - 0.5 - margin_px)
                & (v >= -0.5 + margin_px) & (v <= intr.height - 0.5 - margin_px))


# --- TinyRenderer matrices (OpenGL conventions, column-major flat lists) ----------------------

# Optical frame (x right, y down, z forward) -> OpenGL eye frame (x right, y up, looking -z).
_OPTICAL_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


def view_matrix(T_base_cam: np.ndarray) -> list[float]:
    T_base_gl = T_base_cam @ _OPTICAL_TO_GL
    return np.linalg.inv(T_base_gl).T.reshape(-1).tolist()


def projection_matrix(intr: Intrinsics, window: tuple[int, int, int, int], ss: int) -> list[float]:
    """Frustum rendering the sub-window (col0, row0, width, height) of the image at ss x ss
    samples per pixel, shifted so the averaged samples are centred on pixel centres."""
    c0, r0, w, h = window
    f, W, H = intr.focal_px, intr.width, intr.height
    n, far = NEAR_M, FAR_M
    P = np.zeros((4, 4))
    P[0, 0] = 2.0 * f / w
    P[0, 2] = 1.0 - 2.0 * (W / 2.0 - c0 - 0.5 / ss) / w
    P[1, 1] = 2.0 * f / h
    P[1, 2] = -(1.0 - 1.0 / (h * ss) - (H - 2.0 * r0) / h)
    P[2, 2] = -(far + n) / (far - n)
    P[2, 3] = -2.0 * far * n / (far - n)
    P[3, 2] = -1.0
    return P.T.reshape(-1).tolist()


@dataclass(frozen=True)
class RenderSettings:
    full_ss: int = 1           # supersampling of the whole frame
    window_ss: int = 4         # supersampling of the windows around the holes (0 = no windows)
    window_px: int = 16        # side of each window, px
    blur_sigma_px: float = 0.0
    noise_sigma: float = 0.0   # grey levels (0..255), read noise
    distortion: lens.Distortion = lens.Distortion()
    vignetting: float = 0.0    # fraction of brightness lost at the image corners
    exposure_s: float = 0.0    # motion blur over this exposure (0 = none)
    shot_noise_gain: float = 0.0  # grey levels^2 of noise variance per grey level of signal

    @classmethod
    def from_params(cls, p: SimParams) -> RenderSettings:
        """The settings a SimParams (params.py) asks for: the one place that maps them."""
        return cls(full_ss=p.full_supersampling, window_ss=p.window_supersampling, window_px=p.window_px,
                   blur_sigma_px=p.blur_sigma_px, noise_sigma=p.noise_sigma,
                   distortion=lens.Distortion(p.distortion_k1, p.distortion_k2, p.distortion_p1,
                                              p.distortion_p2),
                   vignetting=p.vignetting, exposure_s=p.exposure_s, shot_noise_gain=p.shot_noise_gain)


# The plain scene's light. A textured scene (scene.SceneLook) brings its own lamp.
LIGHT = dict(lightDirection=[0.3, -0.2, 1.0], lightColor=[1.0, 1.0, 1.0], lightDistance=2.0,
             shadow=0, lightAmbientCoeff=0.55, lightDiffuseCoeff=0.45, lightSpecularCoeff=0.0)
LUMA = np.array([0.299, 0.587, 0.114], dtype=np.float32)  # Rec. 601: a mono sensor's grey from RGB


def render_grey(pb: ModuleType, client: int, T_base_cam: np.ndarray, intr: Intrinsics,
                window: tuple[int, int, int, int], ss: int, coverage_of: int | None = None,
                look: SceneLook | None = None) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Float grey image (h x w, 0..255) of one window, rendered at ss and averaged down.

    With `coverage_of` (a pybullet body id) the result is (grey, coverage): coverage is the
    fraction of each pixel that body covers, from pybullet's segmentation mask. With `look` (a
    textured scene's scene.SceneLook) the renderer draws under the look's lamp and the look
    composites its ray-cast surfaces, shadows and gloss into every sample before averaging.
    """
    _, _, w, h = window
    flags = pb.ER_NO_SEGMENTATION_MASK if coverage_of is None else 0
    result = pb.getCameraImage(w * ss, h * ss, viewMatrix=view_matrix(T_base_cam),
                               projectionMatrix=projection_matrix(intr, window, ss),
                               renderer=pb.ER_TINY_RENDERER, flags=flags, physicsClientId=client,
                               **(LIGHT if look is None else look.renderer_light()))
    rgb = np.asarray(result[2], dtype=np.uint8).reshape(h * ss, w * ss, 4)
    if look is None:
        # Every surface and the light are grey, so R = G = B: one channel is the grey level (and
        # averaging three costs more than the rest of the conversion).
        grey = rgb[:, :, 0].astype(np.float32) * SENSOR_GAIN
    else:
        grey = rgb[:, :, :3].astype(np.float32) @ LUMA  # the sensor's grey of any colour drawn
        depth = np.asarray(result[3], dtype=np.float32).reshape(h * ss, w * ss)
        grey = look.shade(grey, depth, T_base_cam, intr, window, ss) * SENSOR_GAIN
    grey = _pixels(grey, ss)
    if coverage_of is None:
        return grey
    covered = (np.asarray(result[4]).reshape(h * ss, w * ss) == coverage_of).astype(np.float32)
    return grey, _pixels(covered, ss)


def _pixels(samples: np.ndarray, ss: int) -> np.ndarray:
    """Average ss x ss blocks of samples into pixels."""
    if ss == 1:
        return samples
    h, w = samples.shape[0] // ss, samples.shape[1] // ss
    return samples.reshape(h, ss, w, ss).mean(axis=(1, 3))


def hole_windows(u: ArrayLike, v: ArrayLike, bounds: tuple[int, int, int, int],
                 size: int) -> list[tuple[int, int, int, int]]:
    """Windows of `size` px centred on each (u, v), clipped to `bounds` (col0, row0, width, height:
    the rendered canvas); overlaps merged."""
    b0, b1 = bounds[0], bounds[1]
    b2, b3 = b0 + bounds[2], b1 + bounds[3]
    boxes = []
    for ui, vi in zip(np.atleast_1d(u), np.atleast_1d(v)):
        if not (np.isfinite(ui) and np.isfinite(vi)):
            continue
        c0 = int(round(ui)) - size // 2
        r0 = int(round(vi)) - size // 2
        c1, r1 = min(b2, c0 + size), min(b3, r0 + size)
        c0, r0 = max(b0, c0), max(b1, r0)
        if c1 > c0 and r1 > r0:
            boxes.append([c0, r0, c1, r1])
    merged = True
    while merged:  # merge overlapping boxes so no pixel is rendered twice
        merged = False
        for i in range(len(boxes)):
            for j in range(i + 1, len(boxes)):
                a, b = boxes[i], boxes[j]
                if a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]:
                    boxes[i] = [min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])]
                    del boxes[j]
                    merged = True
                    break
            if merged:
                break
    return [(c0, r0, c1 - c0, r1 - r0) for c0, r0, c1, r1 in boxes]


def camera_matrix(intr: Intrinsics, window: tuple[int, int, int, int]) -> np.ndarray:
    """3x3 K of the pinhole model in the pixel coordinates of a rendered window."""
    cu, cv = intr.center
    f = intr.focal_px
    return np.array([[f, 0.0, cu - window[0]], [0.0, f, cv - window[1]], [0.0, 0.0, 1.0]])


def render_frame(pb: ModuleType, client: int, T_base_cam: np.ndarray, intr: Intrinsics,
                 settings: RenderSettings, feature_uv: tuple[ArrayLike, ArrayLike] = ((), ()),
                 rng: np.random.Generator | None = None, motion: sensor.CameraMotion | None = None,
                 look: SceneLook | None = None) -> np.ndarray:
    """The mono8 frame (`look`: a textured scene's, see render_grey), in the order light meets
    them: the pinhole scene (the canvas at full_ss, windows around feature_uv, pinhole positions,
    at window_ss), motion blur over the exposure (when `motion` says how the camera moved), the
    lens's distortion, vignetting, the optical blur (blur_sigma_px), then the sensor's noise.
    With every effect at 0 this is exactly the pinhole rendering (no resampling at all)."""
    warp = None if settings.distortion.is_zero else lens.lens_warp(intr, settings.distortion)
    canvas = warp.canvas if warp else (0, 0, intr.width, intr.height)
    motions = []
    if motion is not None and settings.exposure_s > 0:
        W, H = intr.width - 1, intr.height - 1  # the blur's length is measured over the image
        corners = np.array([[0, 0], [W, 0], [0, H], [W, H], [W / 2, H / 2]], dtype=float) - canvas[:2]
        motions = sensor.blur_motions(camera_matrix(intr, canvas), T_base_cam, motion, corners)

    def render(window: tuple[int, int, int, int], ss: int) -> tuple[np.ndarray, np.ndarray | None]:
        """(pixels, their ss x ss samples or None) of one pinhole window."""
        if warp is None and not motions:  # no lens, no blur: the pinhole frame, not resampled
            return render_grey(pb, client, T_base_cam, intr, window, ss, look=look), None
        samples = _render_samples(pb, client, T_base_cam, intr, window, ss, motion, motions, look)
        return _pixels(samples, ss), samples

    image, _ = render(canvas, settings.full_ss)
    supersampled = []
    if settings.window_ss > settings.full_ss and settings.window_px > 0:
        for window in hole_windows(*feature_uv, canvas, settings.window_px):
            c0, r0, w, h = window
            pixels, samples = render(window, settings.window_ss)
            image[r0 - canvas[1]:r0 - canvas[1] + h, c0 - canvas[0]:c0 - canvas[0] + w] = pixels
            supersampled.append((window, samples))
    if warp:
        image = warp.apply(image)
        for window, samples in supersampled:
            warp.refine(image, samples, window, settings.window_ss)
    if settings.vignetting > 0:
        image = image * lens.vignetting_gain(intr.width, intr.height, settings.vignetting)
    if settings.blur_sigma_px > 0:
        import cv2

        image = cv2.GaussianBlur(image, (0, 0), settings.blur_sigma_px)
    if settings.noise_sigma > 0 or settings.shot_noise_gain > 0:
        image = sensor.add_noise(image, settings.noise_sigma, settings.shot_noise_gain,
                                 rng or np.random.default_rng())
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def _render_samples(pb, client: int, T_base_cam: np.ndarray, intr: Intrinsics,
                    window: tuple[int, int, int, int], ss: int, motion: sensor.CameraMotion | None,
                    motions: list[np.ndarray], look=None) -> np.ndarray:
    """The ss x ss samples per pixel of one window, not averaged, with the exposure's motion blur
    when `motions` is not empty: blurring and bending the samples rather than their pixel averages
    smooths by a fraction of a sample, not of a pixel, so a hole keeps its supersampling."""
    # The samples are the pixels of a camera ss times finer: the same matrices at ss = 1.
    fine_intr = Intrinsics(intr.width * ss, intr.height * ss, intr.focal_px * ss)
    fine = tuple(ss * n for n in window)
    if not motions:
        return render_grey(pb, client, T_base_cam, fine_intr, fine, 1, look=look)
    grey, still = render_grey(pb, client, T_base_cam, fine_intr, fine, 1, coverage_of=motion.rigid_body,
                              look=look)
    return sensor.motion_blur(grey, still, camera_matrix(fine_intr, fine), motions)
