"""A synthetic work cell for the alignment loop's unit tests: no simulator, no ROS.

A pinhole camera rigidly mounted on a flange that turns about a vertical axis (joint 6), offset
from the axis and tilted, looks down at a table with one point feature (a hole). The robot
translates the peg tip in XY at fixed Z and turns joint 6; the "vision" projects the hole with
Gaussian pixel noise and fits image-ellipses with `peg_align_vision.image_ellipse.fit`.
Nothing of this geometry is visible to the controller, as with the real camera.
"""

from __future__ import annotations

import math

import numpy as np

from peg_align_control import protocols
from peg_align_control.alignment import first_sweep_direction
from peg_align_control.protocols import FeatureLost, FeatureOccluded, FeatureView, FitFailed, Pose, Sweep
from peg_align_vision import synthetic
from peg_align_vision.image_ellipse import FitRefused, fit
from peg_align_vision.synthetic import TIP_TO_FLANGE_M, CameraMount  # noqa: F401  (the tests' names)

IMAGE_W, IMAGE_H = synthetic.IMAGE_WIDTH, synthetic.IMAGE_HEIGHT


class SweepSamples:
    """The sweep half of a test Vision: (theta6, u, v) collected while a sweep runs, fitted on stop."""

    def __init__(self):
        self._sweep_id = 0
        self._collecting = False
        self._samples: list[tuple[float, float, float]] = []

    def start_sweep(self, first=()) -> int:
        self._sweep_id += 1
        self._samples, self._collecting = list(first), True
        return self._sweep_id

    def pause_sweep(self):
        self._collecting = False

    def resume_sweep(self):
        self._collecting = True

    def stop_sweep(self) -> Sweep:
        self._collecting = False
        return self.fit_so_far()

    def fit_so_far(self) -> Sweep:
        theta, u, v = (tuple(c) for c in zip(*self._samples)) if self._samples else ((), (), ())
        try:
            result = fit(theta, u, v)
        except FitRefused as refused:
            raise FitFailed(f'fit refused: {refused}') from refused
        return Sweep(self._sweep_id, result, theta, u, v)


class SyntheticCell(SweepSamples):
    """Implements both the Robot and the Vision protocol over one shared geometric state."""

    def __init__(self, hole_xy, start: Pose, mount: CameraMount, noise_px: float, seed: int = 0,
                 sample_step_rad: float = math.radians(1.0), frames_per_feature: int = 5):
        self.hole = np.array([hole_xy[0], hole_xy[1], 0.0])
        self.state = start
        self.mount = mount
        self.noise_px = noise_px
        self.rng = np.random.default_rng(seed)
        self.sample_step_rad = sample_step_rad
        self.frames_per_feature = frames_per_feature
        self.workspace = ((0.2, 0.8), (-0.3, 0.3))
        self.theta6_limit = math.radians(266)
        self.theta6_range: tuple[float, float] | None = None  # (low, high); None: +-theta6_limit
        self.publishes_limits = True  # as a driver with a URDF on /robot_description does
        self.ignore_translation = False  # a robot that reports success but does not translate
        # (gain, min_m): the next translation of at least min_m goes gain times as far, once (a
        # step far off its prediction, as a J gone wrong makes one)
        self.overshoot: tuple[float, float] | None = None
        self.occluded = False  # the feature is hidden everywhere (a tracker that lost it for good)
        # The peg's image as a thick segment ((u0, v0), (u1, v1), half-width px), or a list of
        # them: the hole is occluded behind it, as the tracker would report; None = out of view.
        self.peg_image: tuple | None = None
        self.mask_learned = True  # the tracker has learned the peg's image as its self-mask
        self.mask_short_px = 0.0  # the learned mask misses this wide a rim of the peg's image
        # A tracker whose prediction goes on behind the peg: once the hole is hidden it is held
        # hidden (not found again where it reappears) until it is selected again.
        self.sticky_occlusion = False
        # ... unless it measures the hole at rest clear of the peg: it finds a still hole again
        self.release_hidden_at_rest = False
        self._held_hidden = False
        # A hole this close to the peg's image (px) flickers: every look (peek) and every sweep
        # sample reports it occluded, as the tracker's partly-hidden rule does beside the self-mask
        # in noise, while a measurement at rest (several frames) still finds it.
        self.flicker_within_px = 0.0
        # A hole this close to the peg's image (px) cannot be selected once the arm has moved: the
        # tracker's detection then lists no candidate there (it learns the self-mask from motion and
        # drops a candidate that touches it).
        self.unselectable_within_px = 0.0
        self.moves: list[Pose] = []
        super().__init__()

    # --- geometry -------------------------------------------------------------------------
    def project(self, pose: Pose) -> np.ndarray | None:
        """Noise-free image position of the hole at a robot pose, None when not in view."""
        uv = self.mount.project(pose.x, pose.y, pose.z, pose.theta6, self.hole)
        if uv is None:
            return None
        inside = 3 <= uv[0] <= IMAGE_W - 4 and 3 <= uv[1] <= IMAGE_H - 4
        return uv if inside else None

    def lateral_error_m(self) -> float:
        return float(math.hypot(self.state.x - self.hole[0], self.state.y - self.hole[1]))

    def peg_clearance_px(self, uv) -> float:
        """Image distance from uv to the peg's image (inf when none; < 0 behind it)."""
        if self.peg_image is None:
            return math.inf
        parts = self.peg_image if isinstance(self.peg_image, list) else [self.peg_image]
        gaps = []
        for start, end, half in parts:
            a, b = np.array(start), np.array(end)
            k = min(max(float((uv - a) @ (b - a)) / float((b - a) @ (b - a)), 0.0), 1.0)
            gaps.append(float(np.hypot(*(uv - a - k * (b - a)))) - half)
        return min(gaps)

    def _observe(self, pose: Pose, at_rest: bool = False) -> np.ndarray:
        uv = None if self.occluded else self.project(pose)
        if uv is None:
            raise FeatureLost('feature lost: the hole left the image')
        if not at_rest and 0 <= self.peg_clearance_px(uv) < self.flicker_within_px:
            raise FeatureOccluded('feature occluded: partly hidden beside the peg')
        if self.peg_clearance_px(uv) < 0:
            self._held_hidden = self.sticky_occlusion
            raise FeatureOccluded('feature occluded: behind the peg')
        if self._held_hidden and at_rest and self.release_hidden_at_rest:
            self._held_hidden = False
        if self._held_hidden:
            raise FeatureOccluded('feature occluded: not found where the tracker predicts it')
        return uv + self.rng.normal(0.0, self.noise_px, 2)

    # --- Robot ----------------------------------------------------------------------------
    def pose(self) -> Pose:
        return self.state

    def joint_limits(self) -> tuple[float, float] | None:
        return self._theta6_range() if self.publishes_limits else None

    def _theta6_range(self) -> tuple[float, float]:
        return self.theta6_range or (-self.theta6_limit, self.theta6_limit)

    def move_to(self, x, y, z, theta6) -> Pose:
        (x0, x1), (y0, y1) = self.workspace
        if not (x0 <= x <= x1 and y0 <= y <= y1):
            raise protocols.OutsideWorkspace(f'({x:.3f}, {y:.3f}) m is outside the workspace box')
        low, high = self._theta6_range()
        if not low <= theta6 <= high:
            raise protocols.JointLimit(f'theta6 {math.degrees(theta6):.0f} deg is past the joint limit')
        start = self.state
        if self.ignore_translation:
            x, y = start.x, start.y
        if self.overshoot is not None and math.hypot(x - start.x, y - start.y) >= self.overshoot[1]:
            gain, self.overshoot = self.overshoot[0], None
            x, y = start.x + gain * (x - start.x), start.y + gain * (y - start.y)
        target = Pose(x, y, z, theta6)
        if self._collecting:
            n = max(1, math.ceil(abs(theta6 - start.theta6) / self.sample_step_rad))
            for t in np.linspace(0.0, 1.0, n + 1)[1:]:
                p = Pose(*(a + t * (b - a) for a, b in zip(
                    (start.x, start.y, start.z, start.theta6), (x, y, z, theta6))))
                try:
                    uv = self._observe(p)
                except FeatureOccluded:
                    continue  # the fitter drops occluded samples
                self._samples.append((p.theta6, uv[0], uv[1]))
        self.state = target
        self.moves.append(target)
        return target

    # --- Vision ---------------------------------------------------------------------------
    def select(self, u, v):
        uv = self.project(self.state)
        if uv is None or math.hypot(uv[0] - u, uv[1] - v) > 10.0:
            raise FeatureLost(f'no feature within 10 px of ({u:.1f}, {v:.1f})')
        if self.moves and self.peg_clearance_px(uv) < self.unselectable_within_px:
            raise FeatureLost(f'feature not selected: no feature within 10 px of ({u:.1f}, {v:.1f}): the '
                              f'hole beside the peg\'s self-mask is no candidate')
        self._held_hidden = False
        return float(uv[0]), float(uv[1])

    def feature(self):
        frames = [self._observe(self.state, at_rest=True) for _ in range(self.frames_per_feature)]
        return tuple(np.mean(frames, axis=0))

    def peek(self) -> FeatureView:
        uv = None if self.occluded else self.project(self.state)
        if uv is None:
            return FeatureView('lost', math.nan, math.nan, math.inf, 'the hole left the image')
        clearance = self.peg_clearance_px(uv)
        hidden = clearance < self.flicker_within_px or clearance < 0 or self._held_hidden
        told = clearance + self.mask_short_px if self.mask_learned else math.inf  # (the tracker's: its mask)
        return FeatureView('occluded' if hidden else 'tracking', float(uv[0]), float(uv[1]), told)

    def image_size(self) -> tuple[int, int]:
        return IMAGE_W, IMAGE_H

    def self_mask(self) -> np.ndarray | None:
        """The peg's image rasterised, as the tracker's self-mask (None without one, or when the
        tracker is not to have learned it: `mask_learned` False)."""
        if self.peg_image is None or not self.mask_learned:
            return None
        v, u = np.mgrid[0:IMAGE_H, 0:IMAGE_W]
        pixels = np.column_stack([u.ravel(), v.ravel()]).astype(float)
        parts = self.peg_image if isinstance(self.peg_image, list) else [self.peg_image]
        hidden = np.zeros(len(pixels), bool)
        for start, end, half in parts:
            a, b = np.array(start, float), np.array(end, float)
            k = np.clip((pixels - a) @ (b - a) / float((b - a) @ (b - a)), 0.0, 1.0)
            hidden |= np.hypot(*(pixels - a - k[:, None] * (b - a)).T) < half - self.mask_short_px
        return hidden.reshape(IMAGE_H, IMAGE_W).astype(np.uint8)

    def start_sweep(self) -> int:
        try:
            uv = self._observe(self.state)
        except FeatureOccluded:
            return super().start_sweep()
        return super().start_sweep(first=[(self.state.theta6, uv[0], uv[1])])


def default_cell(noise_px=0.1, seed=0, mount=None, start_offset_m=0.1, direction_rad=2.0):
    """The paper's situation: the axis starts ~100 mm from the hole, hole in view all sweep."""
    mount = mount or CameraMount()
    hole = (0.5, 0.0)
    start_xy = (hole[0] + start_offset_m * math.cos(direction_rad),
                hole[1] + start_offset_m * math.sin(direction_rad))
    z = 0.30 - TIP_TO_FLANGE_M - mount.height_m  # camera about 0.30 m above the table
    cell = SyntheticCell(hole, Pose(*start_xy, z, 0.0), mount, noise_px, seed)
    theta0 = start_theta_with_hole_in_view(cell)
    cell.state = Pose(*start_xy, z, theta0)
    return cell


def start_theta_with_hole_in_view(cell: SyntheticCell, sweep=math.pi / 2, margin_px=12.0) -> float:
    """A joint-6 start angle from which the hole stays in view over the first sweep, starting at
    least margin_px inside the image (the operator's contract: clickable, not at the border)."""
    s = cell.state
    limits = (-cell.theta6_limit, cell.theta6_limit)
    for theta0 in np.radians(np.arange(-180, 180, 5)):
        uv = cell.project(Pose(s.x, s.y, s.z, theta0))
        if uv is None or min(uv[0], IMAGE_W - 1 - uv[0], uv[1], IMAGE_H - 1 - uv[1]) < margin_px:
            continue
        direction = first_sweep_direction(theta0, sweep, limits)
        if all(cell.project(Pose(s.x, s.y, s.z, t)) is not None
               for t in theta0 + direction * np.linspace(0, sweep, 19)):
            return float(theta0)
    raise ValueError('the hole is never in view over a whole sweep: move the start or the camera')
