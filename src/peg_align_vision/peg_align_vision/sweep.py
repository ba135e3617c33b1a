"""Sample collection for one image-ellipse sweep: join features with joint 6's angle by time.

Each tracked feature (stamp t, u, v) is paired with theta6 interpolated at t from the buffered
joint states. A feature outside the buffered span is not guessed: it waits while joint states
newer than it may still come, and is dropped (and counted) when it is older than the buffer or
when the sweep closes with it still uncovered. A sweep collects over time intervals
(START..PAUSE, RESUME..STOP), judged by the feature's stamp, so frames still in flight when a
PAUSE or STOP arrives land on the right side of it.

Times are float seconds on the clock the stamps use (sim time in this product). No ROS here.
"""

from __future__ import annotations

import bisect
import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from peg_align_vision import image_ellipse


class OutsideSpan(LookupError):
    """No joint state brackets the requested time; str() says why."""


def wrap_angle(angle: float) -> float:
    """An angle (rad) in [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


# A sample this much older than the newest is not late: the robot's clock started again (a
# restarted simulator), and what came before it belongs to another time line.
CLOCK_JUMP_BACK_S = 5.0


@dataclass(frozen=True)
class FitterConfig:
    """The ellipse fitter's configuration (its node's parameters, one per field)."""

    joint_buffer_s: float = 60.0  # joint-state history kept for pairing, s (stamp clock)
    max_joint_gap_s: float = 0.5  # no interpolation between joint states further apart, s
    running_fit_period_s: float = 0.5  # wall-clock period of running fits; 0 = none
    stop_wait_s: float = 1.0  # STOP and FIT wait this long (wall clock) for frames in flight, s


class JointAngleBuffer:
    """Time-ordered joint angles over a bounded horizon, linearly interpolated (the shorter way
    round; with wrap=False, any scalar: a tool coordinate in metres)."""

    def __init__(self, horizon_s: float = FitterConfig.joint_buffer_s,
                 max_gap_s: float = FitterConfig.max_joint_gap_s, wrap: bool = True) -> None:
        self.horizon_s = horizon_s
        self.max_gap_s = max_gap_s
        self.wrap = wrap
        self._t: list[float] = []
        self._theta: list[float] = []

    def __len__(self) -> int:
        return len(self._t)

    def add(self, t: float, theta: float) -> None:
        """Store one angle (rad) at time t (s). Non-finite values raise ValueError."""
        if not (math.isfinite(t) and math.isfinite(theta)):
            raise ValueError(f'non-finite joint sample (t={t}, theta={theta})')
        if self._t and t < self._t[-1] - CLOCK_JUMP_BACK_S:  # a restarted robot clock (simulator)
            self._t.clear()
            self._theta.clear()
        i = bisect.bisect_right(self._t, t)
        if i > 0 and self._t[i - 1] == t:
            self._theta[i - 1] = theta
        else:
            self._t.insert(i, t)
            self._theta.insert(i, theta)
        cut = bisect.bisect_left(self._t, self._t[-1] - self.horizon_s)
        if cut:
            del self._t[:cut], self._theta[:cut]

    def span(self) -> tuple[float, float] | None:
        return (self._t[0], self._t[-1]) if self._t else None

    def newest(self) -> float:
        return self._t[-1] if self._t else -math.inf

    def at(self, t: float) -> float:
        """theta at time t; raises OutsideSpan when t is not bracketed by close-enough samples."""
        if not self._t:
            raise OutsideSpan('no joint states received yet')
        if t < self._t[0] or t > self._t[-1]:
            raise OutsideSpan(f'stamp {t:.3f} s is outside the buffered joint-state span '
                              f'[{self._t[0]:.3f}, {self._t[-1]:.3f}] s')
        i = bisect.bisect_left(self._t, t)
        if self._t[i] == t:
            return self._theta[i]
        t0, t1 = self._t[i - 1], self._t[i]
        if t1 - t0 > self.max_gap_s:
            raise OutsideSpan(f'joint states around {t:.3f} s are {t1 - t0:.3f} s apart '
                              f'(more than {self.max_gap_s:g} s): not interpolating')
        th0 = self._theta[i - 1]
        # The shorter way round: correct whether or not the driver wraps the angle.
        change = self._theta[i] - th0
        return th0 + (wrap_angle(change) if self.wrap else change) * (t - t0) / (t1 - t0)


@dataclass
class Sweep:
    sweep_id: int
    intervals: list[list[float]]  # [start, end) in stamp time; end = inf while collecting
    theta: list[float] = field(default_factory=list)
    u: list[float] = field(default_factory=list)
    v: list[float] = field(default_factory=list)
    stamps: list[float] = field(default_factory=list)
    pending: list[tuple[float, float, float]] = field(default_factory=list)
    dropped: Counter = field(default_factory=Counter)

    @property
    def paused(self) -> bool:
        return math.isfinite(self.intervals[-1][1])

    def covers(self, t: float) -> bool:
        return any(start <= t < end for start, end in self.intervals)

    @property
    def n_dropped(self) -> int:
        return sum(self.dropped.values())

    def arrays(self) -> tuple[np.ndarray, ...]:
        """Samples in time order: theta, u, v (numpy arrays)."""
        order = np.argsort(self.stamps, kind='stable')
        return tuple(np.asarray(x, dtype=float)[order] for x in (self.theta, self.u, self.v))

    def fit(self) -> image_ellipse.ImageEllipseFit:
        """The image-ellipse of the samples so far; raises image_ellipse.FitRefused."""
        return image_ellipse.fit(*self.arrays())


class SweepError(ValueError):
    """A sweep command that cannot apply (wrong id, nothing open); str() says why."""


class SweepCollector:
    """One open sweep at a time: START / PAUSE / RESUME / STOP and the feature stream."""

    def __init__(self, joints: JointAngleBuffer) -> None:
        self.joints = joints
        self.sweep: Sweep | None = None
        self._next_id = 1

    def start(self, t: float) -> Sweep:
        self.sweep = Sweep(self._next_id, [[t, math.inf]])
        self._next_id += 1
        return self.sweep

    def _open(self, sweep_id: int) -> Sweep:
        if self.sweep is None:
            raise SweepError('no sweep is open: send START first')
        if sweep_id not in (0, self.sweep.sweep_id):
            raise SweepError(f'sweep {sweep_id} is not the open sweep ({self.sweep.sweep_id})')
        return self.sweep

    def pause(self, sweep_id: int, t: float) -> Sweep:
        sweep = self._open(sweep_id)
        if sweep.paused:
            raise SweepError(f'sweep {sweep.sweep_id} is already paused')
        sweep.intervals[-1][1] = t
        return sweep

    def resume(self, sweep_id: int, t: float) -> Sweep:
        sweep = self._open(sweep_id)
        if not sweep.paused:
            raise SweepError(f'sweep {sweep.sweep_id} is not paused')
        sweep.intervals.append([t, math.inf])
        return sweep

    def open_sweep(self, sweep_id: int) -> Sweep:
        """The open sweep (for a running fit); SweepError when `sweep_id` is not it."""
        self.resolve()
        return self._open(sweep_id)

    def stop(self, sweep_id: int, t: float) -> Sweep:
        """Close the sweep at t; features still waiting for joint states are dropped."""
        sweep = self._open(sweep_id)
        if not sweep.paused:
            sweep.intervals[-1][1] = t
        self.resolve()
        for _ in sweep.pending:
            sweep.dropped['no joint state after the stamp'] += 1
        sweep.pending.clear()
        self.sweep = None
        return sweep

    def add_feature(self, t: float, u: float, v: float, tracking: bool = True,
                    occluded: bool = False) -> None:
        """One feature from the tracker; ignored outside the sweep's collecting intervals.

        Only measured (tracking) positions are samples: an occluded one is the tracker's
        prediction, which would fit the ellipse to itself. The sweep is fitted from the rest.
        """
        sweep = self.sweep
        if sweep is None or not sweep.covers(t):
            return
        if occluded:
            sweep.dropped['occluded'] += 1
            return
        if not tracking:
            sweep.dropped['track lost'] += 1
            return
        if not (math.isfinite(u) and math.isfinite(v)):
            sweep.dropped['non-finite feature position'] += 1
            return
        sweep.pending.append((t, u, v))
        self.resolve()

    def resolve(self) -> None:
        """Pair waiting features with theta now that more joint states may have arrived."""
        sweep = self.sweep
        if sweep is None or not sweep.pending:
            return
        newest = self.joints.newest()
        waiting = []
        for t, u, v in sweep.pending:
            if t > newest:
                waiting.append((t, u, v))
                continue
            try:
                theta = self.joints.at(t)
            except OutsideSpan:
                sweep.dropped['outside the joint-state span'] += 1
                continue
            sweep.stamps.append(t)
            sweep.theta.append(theta)
            sweep.u.append(u)
            sweep.v.append(v)
        sweep.pending = waiting
