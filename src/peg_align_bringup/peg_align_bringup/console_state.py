"""The operator console's model, without ROS: what the page shows and what it may ask.

The console node feeds it plain values from its subscriptions and action client; the web side
reads `snapshot()` (JSON-ready: no NaN, no numpy) and asks `parse_align_request` / `may_start`
before a goal goes out. One ConsoleState serves every browser tab: they all see the same
alignment, and only one runs at a time (align_server enforces it too).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from peg_align_interfaces.msg import PositionRecord

CONSOLE_READY = 'console ready'  # the ready line's start, followed by ': <url> (<mode>)'
STOP_RULES = ('noise-aware', 'paper')  # the goal's stop_rule, as align_client --stop-rule names them
FEATURE_STATES = {0: 'idle', 1: 'tracking', 2: 'lost', 3: 'candidate', 4: 'occluded', 5: 'stale'}
PHASES = {0: 'selecting', 1: 'sweeping', 2: 'probing', 3: 'fitting', 4: 'stepping', 5: 'inserting'}
ELLIPSE_POINTS = 72  # polyline vertices of a drawn image-ellipse
MAX_SAMPLES = 600  # sweep samples sent to the page (a quarter turn at 30 Hz is ~100)
VIEW_ONLY = ('view only: this console was started without motion, so it cannot start an alignment '
             '(start it with enable_motion:=true, e.g. launcher --console -p console.enable_motion=true)')


class BadRequest(ValueError):
    """A request the page (or anything else) sent that cannot be a goal; the text says why."""


@dataclass(frozen=True)
class AlignRequest:
    u: float
    v: float
    stop_rule: str = STOP_RULES[0]
    insert: bool = True


def parse_align_request(body: object) -> AlignRequest:
    """A click's goal from the request's JSON body, or BadRequest with the reason."""
    if not isinstance(body, dict):
        raise BadRequest('the body must be a JSON object like {"u": 120.5, "v": 88.0}')
    unknown = sorted(set(body) - {'u', 'v', 'stop_rule', 'insert'})
    if unknown:
        raise BadRequest(f'unknown field(s) {unknown}: expected u, v, stop_rule, insert')
    values = {}
    for name in ('u', 'v'):
        value = body.get(name)
        try:
            numeric = isinstance(value, (int, float)) and not isinstance(value, bool)
            number = float(value) if numeric else math.nan
        except OverflowError:  # an integer of hundreds of digits
            number = math.nan
        if not math.isfinite(number):
            shown = repr(value) if len(repr(value)) < 40 else repr(value)[:37] + '...'
            raise BadRequest(f'{name} must be a finite number of pixels, not {shown}')
        values[name] = number
    stop_rule = body.get('stop_rule', STOP_RULES[0])
    if stop_rule not in STOP_RULES:
        raise BadRequest(f'stop_rule must be one of {list(STOP_RULES)}, not {stop_rule!r}')
    insert = body.get('insert', True)
    if not isinstance(insert, bool):
        raise BadRequest(f'insert must be true or false, not {insert!r}')
    return AlignRequest(values['u'], values['v'], stop_rule, insert)


def nearest_candidate(candidates: Sequence[Mapping[str, float]], u: float, v: float,
                      radius_px: float) -> tuple[int | None, float]:
    """(index, distance) of the candidate nearest (u, v) within radius_px, or (None, distance or inf)."""
    if not candidates:
        return None, math.inf
    distances = [math.hypot(c['u'] - u, c['v'] - v) for c in candidates]
    best = int(np.argmin(distances))
    return (best if distances[best] <= radius_px else None), distances[best]


def ellipse_polyline(a: float, b: float, c: float, d: float, e: float, f: float,
                     n: int = ELLIPSE_POINTS) -> list[list[float]]:
    """u = a cos t + b sin t + c, v = d cos t + e sin t + f over a whole turn (the fitted model)."""
    t = np.linspace(0.0, 2.0 * math.pi, n)
    return np.round(np.stack([a * np.cos(t) + b * np.sin(t) + c, d * np.cos(t) + e * np.sin(t) + f], 1),
                    2).tolist()


def finite(x: float | None) -> float | None:
    """JSON has no NaN or infinity: None instead."""
    return float(x) if x is not None and math.isfinite(x) else None


class ConsoleState:
    """Everything the page shows, updated from the ROS side, read by the web side (thread-safe)."""

    def __init__(self, motion_enabled: bool, select_radius_px: float,
                 clock: Callable[[], float] = time.time):
        self.motion_enabled = motion_enabled
        self.select_radius_px = select_radius_px
        self._clock = clock
        self._lock = threading.Lock()
        self.frame: np.ndarray | None = None  # the latest grey camera frame
        self.frame_seq = 0
        self.mask: np.ndarray | None = None  # uint8 0/1, the tracker's self-mask
        self.mask_seq = 0
        self._candidates: list[dict] = []
        self._feature: dict | None = None
        self._fits: dict[int, dict] = {}  # sweep_id -> the newest fit of that sweep
        self._samples: list[list[float]] = []  # the open sweep's samples (newest running fit)
        self._alignment: dict | None = None  # the running goal (or the last one)
        self._result: dict | None = None
        self._notice = ''  # the last refusal or error, for every tab
        self._notice_seq = 0

    # --- fed by the ROS side -----------------------------------------------------------------
    def set_frame(self, frame: np.ndarray) -> None:
        with self._lock:
            self.frame, self.frame_seq = frame, self.frame_seq + 1

    def set_mask(self, mask: np.ndarray | None) -> None:
        with self._lock:
            self.mask, self.mask_seq = mask, self.mask_seq + 1

    def set_candidates(self, candidates: list[tuple[float, float, float]]) -> None:
        with self._lock:
            self._candidates = [dict(u=round(u, 2), v=round(v, 2), radius=round(r, 2))
                                for u, v, r in candidates if all(map(math.isfinite, (u, v, r)))]

    def set_feature(self, u: float, v: float, state: int, message: str) -> None:
        with self._lock:
            self._feature = dict(u=finite(u), v=finite(v), state=FEATURE_STATES.get(state, str(state)),
                                 message=message)

    def add_fit(self, sweep_id: int, final: bool, valid: bool, coefficients: Sequence[float],
                size_px2: float, center_sigma_px: float, samples: Iterable[tuple[float, float]]) -> None:
        """A fit from the ellipse fitter (running or final); its samples are the sweep's so far."""
        with self._lock:
            if not final:
                self._samples = [[round(u, 2), round(v, 2)] for u, v in samples
                                 if math.isfinite(u) and math.isfinite(v)][-MAX_SAMPLES:]
            if not valid or not all(map(math.isfinite, coefficients)):
                return
            a, b, c, d, e, f = coefficients
            self._fits[sweep_id] = dict(sweep_id=sweep_id, final=final, center=[finite(c), finite(f)],
                                        size_px2=finite(size_px2), center_sigma_px=finite(center_sigma_px),
                                        points=ellipse_polyline(a, b, c, d, e, f))

    def goal_sent(self, request: AlignRequest) -> None:
        """A goal went out: the previous alignment's drawings are cleared."""
        with self._lock:
            self._fits.clear()
            self._samples = []
            self._candidates = []  # they move with the arm: detected again once the goal has ended
            self._result = None
            self._notice, self._notice_seq = '', self._notice_seq + 1
            self._alignment = dict(running=True, accepted=False, click=[request.u, request.v],
                                   stop_rule=request.stop_rule, insert=request.insert, phase='sending',
                                   position=0, x=None, y=None, last_size_px2=None, note='', step_mm=None,
                                   bases={}, started=self._clock())

    def goal_answered(self, accepted: bool, reason: str = '') -> None:
        with self._lock:
            if self._alignment is None:
                return
            self._alignment.update(accepted=accepted, running=accepted,
                                   phase='accepted' if accepted else 'rejected')
        if not accepted:
            self.notice(f'goal rejected: {reason}' if reason else 'goal rejected')

    def feedback(self, position: int, phase: int, phase_name: str, message: str, x: float, y: float,
                 last_size_px2: float) -> None:
        with self._lock:
            if self._alignment is None:
                return
            bases = self._alignment['bases']
            if phase == 1 and str(position) not in bases:  # a new position's sweep: its base point
                self._samples = []
                bases[str(position)] = [finite(x), finite(y)]
                before = bases.get(str(position - 1))
                if before and None not in before and math.isfinite(x) and math.isfinite(y):
                    self._alignment['step_mm'] = [round((x - before[0]) * 1e3, 3),
                                                  round((y - before[1]) * 1e3, 3)]
            self._alignment.update(position=position, phase=PHASES.get(phase, str(phase)),
                                   phase_name=phase_name,
                                   x=finite(x), y=finite(y), last_size_px2=finite(last_size_px2))
            if message:
                self._alignment['note'] = message

    def finished(self, result: dict) -> None:
        """The alignment's result (from this console's goal or the server's latched topic). An
        invalid goal's reason is also the notice: the goal never started."""
        with self._lock:
            self._result = result
            if self._alignment is not None:
                self._alignment.update(running=False, phase='done')
        if result.get('outcome') == 'INVALID_GOAL':
            self.notice(result.get('message') or 'invalid goal')

    def notice(self, text: str) -> None:
        with self._lock:
            self._notice, self._notice_seq = text, self._notice_seq + 1

    # --- read by the web side ----------------------------------------------------------------
    def latest_frame(self) -> tuple[np.ndarray | None, int]:
        with self._lock:
            return self.frame, self.frame_seq

    @property
    def running(self) -> bool:
        with self._lock:
            return bool(self._alignment and self._alignment['running'])

    def may_start(self, request: AlignRequest) -> tuple[int, str]:
        """(HTTP status, reason) for a click's goal: 0 when it may go out."""
        if not self.motion_enabled:
            return 403, VIEW_ONLY
        if self.running:
            return 409, 'an alignment is running: cancel it or wait for its result (one goal at a time)'
        with self._lock:
            height, width = self.frame.shape if self.frame is not None else (0, 0)
            candidates = list(self._candidates)
        if not width:
            return 503, 'no camera image yet'
        if not (-0.5 <= request.u <= width - 0.5 and -0.5 <= request.v <= height - 0.5):
            return 400, f'pixel ({request.u:.1f}, {request.v:.1f}) is outside the {width}x{height} image'
        best, distance = nearest_candidate(candidates, request.u, request.v, self.select_radius_px)
        if best is None:
            where = 'no holes detected' if not candidates else f'the nearest is {distance:.1f} px away'
            return 422, (f'no hole within {self.select_radius_px:g} px of '
                         f'({request.u:.1f}, {request.v:.1f}): '
                         f'{where}; click on a marked hole')
        return 0, ''

    def snapshot(self) -> dict:
        with self._lock:
            height, width = self.frame.shape if self.frame is not None else (0, 0)
            return dict(
                motion_enabled=self.motion_enabled, view_only_reason='' if self.motion_enabled else VIEW_ONLY,
                select_radius_px=self.select_radius_px,
                image=dict(width=width, height=height, seq=self.frame_seq),
                mask_seq=self.mask_seq if self.mask is not None else 0, candidates=list(self._candidates),
                feature=self._feature, samples=list(self._samples),
                fits=[self._fits[k] for k in sorted(self._fits)],
                alignment=None if self._alignment is None else
                {k: v for k, v in self._alignment.items() if k != 'bases'},
                result=self._result, notice=dict(text=self._notice, seq=self._notice_seq))


def result_summary(outcome_name: str, success: bool, message: str, positions: Iterable[PositionRecord],
                   probe_moves: int,
                   swept_angle: float, duration: float, final_x: float, final_y: float) -> dict:
    """The result as the page shows it: the outcome and the positions table (the paper's Table I)."""
    return dict(outcome=outcome_name, success=success, message=message, probe_moves=probe_moves,
                swept_angle_rad=finite(swept_angle), duration_s=finite(duration), final_x=finite(final_x),
                final_y=finite(final_y),
                positions=[dict(position=p.position, x_mm=finite(p.x * 1e3), y_mm=finite(p.y * 1e3),
                                size_px2=finite(p.size_px2), rms_px=finite(p.rms_px),
                                swept_deg=finite(math.degrees(p.swept_angle)),
                                step_mm=[finite(p.step_x * 1e3), finite(p.step_y * 1e3)]) for p in positions])
