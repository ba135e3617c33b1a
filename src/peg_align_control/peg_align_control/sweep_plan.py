"""Sweeps planned to stay in view: how far joint 6 may turn next, from what the images showed.

The paper sweeps a fixed quarter turn and assumes the feature stays in view. From a start an
operator would pick, the hole can reach the image border part-way, or pass behind the peg's own
image (the camera tilts towards the peg). A planned sweep turns in chunks. After each chunk the
feature's image motion per radian over the last chunk predicts, to first order, where the next
chunk takes it; the next chunk is as long as keeps the hole `border_margin_px` inside the image
and `mask_margin_px` clear of the peg's self-mask (the tracker reports the clearance; a hole
already closer, which does not approach measurably, `min_mask_clearance_px`), and
about `chunk_px` long in the image, so the prediction stays short-range. When a direction is
blocked, the rest of the sweep is made on the other side of the start angle: u(theta) and
v(theta) are functions of theta, so the fit does not care in which order the arc was covered.
When both sides are blocked the arc is shorter, and the fit's centre sigma says so. A side that
ends with the hole hidden or past a margin turns back to the last angle where it was clear, so
that the next move (the other side, or the step) starts with the hole tracked. A hole that
starts closer to the peg's image than the margin (visible, so the operator may pick it, and
where the hole sits once aligned on mounts that see the axis image next to the peg's tip) gets
a first chunk on each side, and a side goes on while it does not take the hole measurably
closer.

Nothing here knows the camera: image positions, the mask clearance and theta6 only. No ROS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

CLEARANCE_QUANTUM_PX = 1.0  # the tracker's mask clearance is read at the nearest pixel


@dataclass(frozen=True)
class SweepLimits:
    """Where the hole must stay during a sweep, and how finely the sweep is cut."""

    width: int  # px, image size
    height: int
    border_margin_px: float = 10.0  # > half the tracker's 15 px window: it never reaches the border
    mask_margin_px: float = 6.0  # clear of the peg's self-mask by this much while approaching it
    min_mask_clearance_px: float = 2.0  # ... and by this much always (the tracker's darkness rule
    #                                     sees a hole sliding under the peg from there on)
    chunk_px: float = 20.0  # aimed image motion per chunk (a 178 px radius bends 1 px off linear over it)
    first_chunk_rad: float = math.radians(2.0)  # before the motion is known: ~5 px at 150 px radius
    min_chunk_rad: float = math.radians(1.0)  # a shorter chunk than this is not worth a move
    max_chunk_rad: float = math.radians(15.0)


@dataclass(frozen=True)
class Look:
    """The feature seen at one joint-6 angle of the sweep (robot stopped)."""

    theta: float  # rad
    u: float  # px
    v: float
    mask_clearance_px: float = math.inf
    occluded: bool = False


@dataclass(frozen=True)
class NextChunk:
    turn_rad: float  # > 0: turn this much further in the sweep's direction; 0: this side is done
    reason: str = ''  # why this side stopped short ('' while going, or when the sweep is complete)


def border_distance_px(u: float, v: float, limits: SweepLimits) -> float:
    """Distance from (u, v) to the nearest image border (negative outside)."""
    return min(u, limits.width - 1 - u, v, limits.height - 1 - v)


def in_view(look: Look, limits: SweepLimits) -> bool:
    """The hole is visible there and inside the margins: a pose to sweep from or step from."""
    return (not look.occluded and border_distance_px(look.u, look.v, limits) >= limits.border_margin_px
            and look.mask_clearance_px >= limits.min_mask_clearance_px)


def _room(now: float, rate: float, margin: float) -> float:
    """The turn (rad) before a quantity falling at `rate` per rad reaches `margin` (inf if not falling)."""
    return (now - margin) / rate if rate > 0 else math.inf


def _closing_px_per_rad(prev: Look, last: Look, dtheta: float) -> float:
    """How fast the hole approaches the peg's image (px/rad, 0 if not measurably): the clearance
    is measured at the nearest pixel, so a change within CLEARANCE_QUANTUM_PX is no evidence
    (near the axis image the hole hardly moves, and such noise would end every sweep there)."""
    if not (math.isfinite(prev.mask_clearance_px) and math.isfinite(last.mask_clearance_px)):
        return 0.0
    drop = prev.mask_clearance_px - last.mask_clearance_px
    return drop / dtheta if drop > CLEARANCE_QUANTUM_PX else 0.0


def next_chunk(looks: list[Look], remaining_rad: float, limits: SweepLimits) -> NextChunk:
    """The next chunk of one side of a sweep, given the looks so far on that side (first = start)."""
    last = looks[-1]
    if last.occluded:
        return NextChunk(0.0, 'the hole went behind the peg\'s image (the tracker reports it occluded)')
    border = border_distance_px(last.u, last.v, limits)
    if border < limits.border_margin_px:
        return NextChunk(0.0, f'the hole is {border:.0f} px from the image border')
    if remaining_rad <= math.radians(0.1):
        return NextChunk(0.0)
    clear = last.mask_clearance_px
    if len(looks) < 2:
        # (A start closer than the margin, which the operator may click, gets a first chunk
        # too: to see which way the hole goes.)
        return NextChunk(min(limits.first_chunk_rad, remaining_rad))
    prev = looks[-2]
    dtheta = abs(last.theta - prev.theta)
    if dtheta <= 0:
        return NextChunk(min(limits.first_chunk_rad, remaining_rad))
    closing = _closing_px_per_rad(prev, last, dtheta)
    if clear < limits.min_mask_clearance_px or (clear < limits.mask_margin_px and closing > 0):
        return NextChunk(0.0, f'the hole is {clear:.0f} px from the peg\'s image')
    du, dv = (last.u - prev.u) / dtheta, (last.v - prev.v) / dtheta  # px per rad of this side's turn
    speed = math.hypot(du, dv)
    turn = limits.max_chunk_rad if speed == 0 else min(max(limits.chunk_px / speed, limits.min_chunk_rad),
                                                       limits.max_chunk_rad)
    # Each border, and the mask, by the rate at which the hole approaches it.
    rooms = {
        'image border': min(_room(last.u, -du, limits.border_margin_px),
                            _room(limits.width - 1 - last.u, du, limits.border_margin_px),
                            _room(last.v, -dv, limits.border_margin_px),
                            _room(limits.height - 1 - last.v, dv, limits.border_margin_px)),
    }
    # The mask by the margin; a hole already inside it (moving away, or hardly moving, as next
    # to the axis image) by the least clearance. It cannot approach faster than it moves.
    mask_margin = limits.mask_margin_px if clear >= limits.mask_margin_px else limits.min_mask_clearance_px
    if math.isfinite(clear):
        rooms["peg's image"] = _room(clear, min(closing, speed), mask_margin)
    what, room = min(rooms.items(), key=lambda item: item[1])
    if room < limits.min_chunk_rad and room < remaining_rad:
        margin = limits.border_margin_px if what == 'image border' else mask_margin
        return NextChunk(0.0, f'the next {math.degrees(limits.min_chunk_rad):.0f} deg would take the hole '
                              f'within {margin:g} px of the {what}')
    if remaining_rad - turn < limits.min_chunk_rad:
        turn = remaining_rad  # no sliver left for a last chunk
    return NextChunk(min(turn, room, remaining_rad))
