"""The moving edge-detection window tracker (Yoshimi and Allen 1995) and a whole-frame detector.

A small window follows one point feature (a hole: a dark disc a few pixels across on a brighter
surface) from frame to frame. Inside the window:

- the local background level is the median of the window's border pixels;
- the feature's edge is the half-contrast iso-line (for a blurred dark disc, the locus of
  steepest intensity gradient), so the edge-bounded region is the connected set of pixels
  darker than half the peak darkness, taken nearest the predicted position;
- the sub-pixel position is the darkness-weighted centroid over that region grown by a rim of
  one pixel (which holds the partially covered edge pixels). For an antialiased render or a
  real sensor, darkness is proportional to the covered fraction, so this is the disc's centroid.

The window is then re-centred on the estimate plus the last frame-to-frame motion. Given frame
times, a gap of dropped frames (an overloaded subscriber) is bridged: the feature is looked for
at both ends of the path the motion allows (the arm stopped at once, or kept going), and LOST
if those show two different features. The track is
LOST, never moved to another hole, when the feature leaves the image, disappears (no dark
region above the contrast floor), jumps further than a bound from the prediction (which is
what a neighbouring hole inside the window would look like), or its quality (contrast x
roundness x size) drops below a threshold. A lost track stays lost until started again.

No ROS here: numpy and OpenCV on 2-D uint8 arrays, (u, v) = (column, row) in pixels with
(0, 0) at the centre of the top-left pixel (FeaturePoint's convention).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, replace

import cv2
import numpy as np


class TrackState(enum.Enum):
    IDLE = 'idle'
    TRACKING = 'tracking'
    LOST = 'lost'


@dataclass(frozen=True)
class TrackerConfig:
    window_px: int = 15  # side of the square search window (odd)
    max_jump_px: float = 5.0  # largest accepted distance between prediction and measurement
    min_quality: float = 0.3  # below this the track is LOST (and detection drops the candidate)
    min_contrast: float = 12.0  # grey levels: a feature is at least this much darker than its surround
    reference_contrast: float = 40.0  # grey levels at which the contrast score reaches 1
    max_radius_px: float = 6.0  # larger dark regions are not point features
    rim_px: int = 1  # pixels added around the half-contrast region for the centroid
    predict_motion: bool = True  # centre the next window at last position + last motion

    def validate(self) -> None:
        """Raise ValueError saying which setting is out of range."""
        if self.window_px < 7 or self.window_px > 101 or self.window_px % 2 == 0:
            raise ValueError(f'window_px={self.window_px}: must be odd, 7..101')
        if not 0.0 < self.max_jump_px <= self.window_px / 2:
            raise ValueError(f'max_jump_px={self.max_jump_px}: must be in (0, window_px/2]')
        if not 0.0 <= self.min_quality <= 1.0:
            raise ValueError(f'min_quality={self.min_quality}: must be in [0, 1]')
        if not 0.0 < self.min_contrast <= self.reference_contrast:
            raise ValueError('min_contrast must be > 0 and <= reference_contrast')
        if not 0.5 <= self.max_radius_px < self.window_px / 2:
            raise ValueError(f'max_radius_px={self.max_radius_px}: must be in [0.5, window_px/2)')
        if not 0 <= self.rim_px <= 3:
            raise ValueError(f'rim_px={self.rim_px}: must be 0..3')


@dataclass(frozen=True)
class Measurement:
    """One point feature measured in one frame."""

    u: float  # px, column
    v: float  # px, row
    quality: float  # 0..1
    radius_px: float
    contrast: float  # grey levels below the local background
    roundness: float  # 0..1, minor/major second-moment ratio of the darkness (axis ratio squared)


@dataclass(frozen=True)
class TrackResult:
    state: TrackState
    u: float = math.nan
    v: float = math.nan
    quality: float = 0.0
    radius_px: float = 0.0
    reason: str = ''  # why LOST (or IDLE), empty while tracking


class MeasureFailed(Exception):
    """No usable feature in the window; str() is the reason."""


_KERNEL_3 = np.ones((3, 3), np.uint8)
_QUANTISATION_PX2 = 0.25


def _window(shape, u: float, v: float, half: int):
    rows, cols = shape
    cu, cv_ = int(round(u)), int(round(v))
    return max(cv_ - half, 0), min(cv_ + half + 1, rows), max(cu - half, 0), min(cu + half + 1, cols)


def measure(image: np.ndarray, u: float, v: float, config: TrackerConfig) -> Measurement:
    """Measure the dark point feature nearest (u, v) inside a window centred there.

    Raises MeasureFailed with the reason when there is none, it touches the image border, or
    it fills the window.
    """
    rows, cols = image.shape
    if not (0.0 <= u <= cols - 1 and 0.0 <= v <= rows - 1):
        raise MeasureFailed(f'predicted position ({u:.1f}, {v:.1f}) is outside the {cols}x{rows} image')
    r0, r1, c0, c1 = _window(image.shape, u, v, config.window_px // 2)
    if r1 - r0 < 5 or c1 - c0 < 5:
        raise MeasureFailed('the window is almost entirely outside the image')
    patch = image[r0:r1, c0:c1]
    border = np.concatenate((patch[0], patch[-1], patch[1:-1, 0], patch[1:-1, -1]))
    middle = len(border) // 2
    background = float(np.partition(border, middle)[middle])  # the border's (upper) median
    peak = background - cv2.minMaxLoc(patch)[0]
    if peak < config.min_contrast:
        raise MeasureFailed(f'no dark feature in the window (darkest {peak:.1f} grey levels below '
                            f'the surround, need {config.min_contrast:g})')
    core = (patch <= background - 0.5 * peak).view(np.uint8)
    count, labels, stats, centroids = cv2.connectedComponentsWithStats(core, connectivity=8)
    local = np.array([u - c0, v - r0])
    nearest = 1 + int(np.argmin(np.hypot(*(centroids[1:] - local).T)))
    x, y, w, h, n_core = stats[nearest]
    ph, pw = patch.shape
    at_image_border = ((x == 0 and c0 == 0) or (y == 0 and r0 == 0)
                       or (x + w == pw and c1 == cols) or (y + h == ph and r1 == rows))
    if at_image_border:
        raise MeasureFailed('the feature reached the image border (leaving the image)')
    if x == 0 or y == 0 or x + w == pw or y + h == ph:
        raise MeasureFailed(f'the dark region fills the {config.window_px} px window: not a point feature')
    region = (labels == nearest).view(np.uint8)
    if config.rim_px:
        region = cv2.dilate(region, _KERNEL_3, iterations=config.rim_px)
    # Signed darkness inside the region: noise in the rim averages out instead of biasing.
    weights = (np.float32(background) - patch) * region
    moments = cv2.moments(weights)
    total = moments['m00']
    if total <= 0.0:
        raise MeasureFailed('the dark region has no net darkness (noise only)')
    mu_x, mu_y = moments['m10'] / total, moments['m01'] / total
    # The shape comes from the dark part alone: brighter-than-surround rim pixels would make
    # the signed second moments negative (and the roundness below meaningless or 0/0).
    shape = cv2.moments(np.maximum(weights, 0.0))
    sxx, syy, sxy = shape['mu20'] / shape['m00'], shape['mu02'] / shape['m00'], shape['mu11'] / shape['m00']
    spread = math.hypot(sxx - syy, 2.0 * sxy)
    lmax, lmin = (sxx + syy + spread) / 2, max((sxx + syy - spread) / 2, 0.0)
    # Pixel quantisation alone makes a 2 px disc on a pixel corner up to 0.25 px^2 wider one
    # way; adding that to both moments keeps small round holes near 1 and scratches low.
    roundness = (lmin + _QUANTISATION_PX2) / (lmax + _QUANTISATION_PX2)
    contrast = float(cv2.minMaxLoc(weights)[1])
    radius = math.sqrt(total / (contrast * math.pi))
    quality = (min(1.0, contrast / config.reference_contrast) * roundness
               * min(1.0, config.max_radius_px / max(radius, 1e-9)))
    return Measurement(u=float(c0 + mu_x), v=float(r0 + mu_y), quality=float(quality),
                       radius_px=float(radius), contrast=contrast, roundness=float(roundness))


MAX_EXTRAPOLATION_INTERVALS = 4


class WindowTracker:
    """Follows one feature with a moving window; see the module docstring."""

    def __init__(self, config: TrackerConfig | None = None):
        self.config = config or TrackerConfig()
        self.config.validate()
        self.state = TrackState.IDLE
        self._last: TrackResult = TrackResult(TrackState.IDLE, reason='no feature selected')
        self._velocity = np.zeros(2)  # px per frame interval
        self._t: float | None = None  # time of the last processed frame (s), when frames have times
        self._period: float | None = None  # shortest interval seen between frames (s): the frame period

    def reconfigure(self, config: TrackerConfig) -> None:
        config.validate()
        self.config = config

    @property
    def last(self) -> TrackResult:
        return self._last

    def start(self, image: np.ndarray, u: float, v: float, t: float | None = None) -> TrackResult:
        """Start tracking the feature nearest (u, v); TRACKING, or LOST with the reason.

        `t` (s), here and in `update`, is the frame's time, optional: with times, a gap of
        dropped frames is bridged; without (or when they do not increase), frame by frame.
        """
        self._velocity, self._t, self._period = np.zeros(2), t, None
        try:
            m = measure(image, u, v, self.config)
        except MeasureFailed as err:
            return self._lose(str(err))
        if math.hypot(m.u - u, m.v - v) > self.config.window_px / 2:
            return self._lose(f'no feature within {self.config.window_px // 2} px of ({u:.1f}, {v:.1f})')
        if m.quality < self.config.min_quality:
            return self._lose(f'quality {m.quality:.2f} below {self.config.min_quality:g}')
        return self._track(m)

    def update(self, image: np.ndarray, t: float | None = None) -> TrackResult:
        """Process one frame: the new position (TRACKING) or LOST with the reason."""
        if self.state is not TrackState.TRACKING:
            return self._last
        prev = np.array([self._last.u, self._last.v])
        intervals = self._intervals(t)
        step = self._velocity if self.config.predict_motion else np.zeros(2)
        # After dropped frames the feature is somewhere between one frame's motion ahead (the arm
        # stopped at once) and `intervals` frames' ahead (it kept moving): look at both ends.
        near, far = prev + step, prev + intervals * step
        found = [self._measure_near(image, p, near, far) for p in ((far, near) if intervals > 1 else (near,))]
        good = [m for m in found if isinstance(m, Measurement)]
        if not good:
            return self._lose(found[0])
        if len(good) == 2 and math.hypot(good[0].u - good[1].u, good[0].v - good[1].v) > 1.0:
            return self._lose('two features along the predicted path after dropped frames: '
                              'lost, not guessing which')
        m = good[0]
        if m.quality < self.config.min_quality:
            return self._lose(f'quality {m.quality:.2f} below {self.config.min_quality:g} '
                              f'(contrast {m.contrast:.0f}, roundness {m.roundness:.2f})')
        self._velocity = (np.array([m.u, m.v]) - prev) / intervals
        return self._track(m)

    def _intervals(self, t: float | None) -> int:
        """Frame intervals since the last processed frame: 1, or more after dropped frames."""
        if t is None or self._t is None or not t > self._t:
            self._t = t if t is not None else self._t
            return 1  # no times, or not increasing (a replay restarted, stamps left at 0)
        dt, self._t = t - self._t, t
        if self._period is None or dt < self._period:
            self._period = dt
        # A few dropped frames at most: beyond that the motion is not worth extrapolating.
        return int(min(max(round(dt / self._period), 1), MAX_EXTRAPOLATION_INTERVALS))

    def _measure_near(self, image, centre, near, far) -> Measurement | str:
        """The feature measured in a window at `centre`, if within max_jump of the segment
        near..far (where the motion model puts it); else the reason it is not."""
        try:
            m = measure(image, float(centre[0]), float(centre[1]), self.config)
        except MeasureFailed as err:
            return str(err)
        jump = _distance_to_segment(np.array([m.u, m.v]), near, far)
        if jump > self.config.max_jump_px:
            return (f'the feature jumped {jump:.1f} px from the prediction '
                    f'(limit {self.config.max_jump_px:g} px): lost, not following a neighbour')
        return m

    def _track(self, m: Measurement) -> TrackResult:
        self.state = TrackState.TRACKING
        self._last = TrackResult(TrackState.TRACKING, m.u, m.v, m.quality, m.radius_px)
        return self._last

    def _lose(self, reason: str) -> TrackResult:
        self.state = TrackState.LOST
        self._last = replace(self._last, state=TrackState.LOST, reason=reason, quality=0.0)
        return self._last


def _distance_to_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    denom = float(ab @ ab)
    k = 0.0 if denom == 0.0 else min(max(float((p - a) @ ab) / denom, 0.0), 1.0)
    return float(np.hypot(*(p - a - k * ab)))


def detect(image: np.ndarray, config: TrackerConfig | None = None) -> list[Measurement]:
    """All candidate point features (small dark round blobs) in a frame, best quality first."""
    config = config or TrackerConfig()
    size = 2 * math.ceil(config.max_radius_px) + 3
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
    blackhat = cv2.morphologyEx(image, cv2.MORPH_BLACKHAT, kernel)
    seeds = (blackhat >= config.min_contrast).astype(np.uint8)
    count, _, stats, centroids = cv2.connectedComponentsWithStats(seeds, connectivity=8)
    max_area = math.pi * (config.max_radius_px + 1) ** 2
    found: list[Measurement] = []
    for i in range(1, count):
        if stats[i, cv2.CC_STAT_AREA] > max_area:
            continue
        try:
            m = measure(image, float(centroids[i, 0]), float(centroids[i, 1]), config)
        except MeasureFailed:
            continue
        if m.quality >= config.min_quality:
            found.append(m)
    found.sort(key=lambda m: -m.quality)
    unique: list[Measurement] = []
    for m in found:  # two seeds of one blob measure the same feature: keep the best one
        if all(math.hypot(m.u - k.u, m.v - k.v) > 1.0 for k in unique):
            unique.append(m)
    return unique


def nearest(candidates: list[Measurement], u: float, v: float) -> tuple[Measurement | None, float]:
    """The candidate nearest (u, v) and its distance (None, inf when there are none)."""
    if not candidates:
        return None, math.inf
    best = min(candidates, key=lambda m: math.hypot(m.u - u, m.v - v))
    return best, math.hypot(best.u - u, best.v - v)
