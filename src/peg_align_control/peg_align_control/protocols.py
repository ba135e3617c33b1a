"""What the alignment loop needs from a robot and from a vision system, and how they fail.

The loop (`alignment.py`) drives these two protocols only, so it runs unchanged against the
ROS adapters in `align_server.py` and against the synthetic pinhole camera of the unit tests.
No ROS here. Every blocking call of an implementation must be bounded in time and raise
`WaitTimeout` when it is not answered.

The method, outcome and phase codes mirror `peg_align_interfaces/action/Align.action`
(a unit test checks that they are the same numbers).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    import numpy as np


class Method(IntEnum):
    """Align.Goal.METHOD_*: which loop a goal runs."""

    PRODUCT = 0  # product_loop.py
    PAPER = 1  # paper_loop.py


class Outcome(IntEnum):
    """Align.Result.OUTCOME_*."""

    ALIGNED = 0
    INVALID_GOAL = 1
    FEATURE_LOST = 2
    JACOBIAN_SINGULAR = 3
    NOT_CONVERGED = 4
    ROBOT_REFUSED = 5
    TIMEOUT = 6
    CANCELED = 7
    FIT_FAILED = 8
    INSERTION_FAILED = 9
    AXIS_NOT_VISIBLE = 10
    STALE_INPUT = 11


def outcome_name(value: int) -> str:
    """'ALIGNED' for Align.Result.OUTCOME_ALIGNED; the number itself for one this build does not know."""
    try:
        return Outcome(value).name
    except ValueError:
        return str(value)


class Phase(IntEnum):
    """Align.Feedback.PHASE_*."""

    SELECTING = 0
    SWEEPING = 1
    PROBING = 2
    FITTING = 3
    STEPPING = 4
    INSERTING = 5


class AlignmentFailure(Exception):
    """A reason to end the alignment early; `outcome` is the code the result carries. A subclass
    names its own in its header (`class FitFailed(AlignmentFailure, outcome=Outcome.FIT_FAILED)`)
    or inherits its base's."""

    outcome = Outcome.INVALID_GOAL

    def __init_subclass__(cls, outcome: Outcome | None = None, **kwargs: object) -> None:
        super().__init_subclass__(**kwargs)
        if outcome is not None:
            cls.outcome = outcome


class FeatureLost(AlignmentFailure, outcome=Outcome.FEATURE_LOST):
    """The tracked feature is gone (LOST), or the tracker cannot select or list one."""


class FeatureOccluded(FeatureLost):
    """The tracker reports the feature hidden for now (OCCLUDED): it may reappear, unlike LOST."""


class RobotRefused(AlignmentFailure, outcome=Outcome.ROBOT_REFUSED):
    """The robot rejected or failed a move."""


class OutsideWorkspace(RobotRefused):
    """The robot refused a move because its target lies outside the robot's workspace."""


class JointLimit(RobotRefused):
    """The robot refused a move because it would pass a joint limit."""


class WaitTimeout(AlignmentFailure, outcome=Outcome.TIMEOUT):
    """A service, action or sensor did not answer in time."""


class StaleInput(AlignmentFailure, outcome=Outcome.STALE_INPUT):
    """A sensor stream stopped or froze while the robot's clock ran: nothing new to align on."""


class Canceled(AlignmentFailure, outcome=Outcome.CANCELED):
    """The goal was canceled by request."""


class FitFailed(AlignmentFailure, outcome=Outcome.FIT_FAILED):
    """The ellipse fitter could not fit a sweep."""


class InvalidGoal(AlignmentFailure, outcome=Outcome.INVALID_GOAL):
    """The goal cannot be run as given; the message says why."""


class AxisNotVisible(AlignmentFailure, outcome=Outcome.AXIS_NOT_VISIBLE):
    """The first sweep puts the rotation axis's image outside the image (or too near its border
    for the tracker): the camera mount cannot see where the peg goes."""


@dataclass(frozen=True)
class Pose:
    """Peg-tip pose with the tool pointing straight down: base_link metres, joint-6 radians."""

    x: float
    y: float
    z: float
    theta6: float


class EllipseFit(Protocol):
    """What the loop reads of an image-ellipse fit: `peg_align_vision.image_ellipse.ImageEllipseFit`
    in the unit tests, the fitter's ImageEllipse message over ROS (the same field names)."""

    a: float
    b: float
    c: float  # px, the centre (C, F)
    d: float
    e: float
    f: float
    size_px2: float  # the paper's eq. 3
    area_px2: float
    rms_px: float
    size_sigma_px2: float
    size_noise_px2: float


@dataclass(frozen=True)
class Sweep:
    """One closed sweep: the image-ellipse fit and the samples it was fitted to."""

    sweep_id: int
    fit: EllipseFit
    theta: tuple[float, ...] = field(default=(), repr=False)  # rad
    u: tuple[float, ...] = field(default=(), repr=False)  # px
    v: tuple[float, ...] = field(default=(), repr=False)  # px


@dataclass(frozen=True)
class FeatureView:
    """The tracker's latest word on the feature, without waiting (`Vision.peek`)."""

    state: str  # 'tracking', 'occluded' or 'lost'
    u: float  # px, measured, or predicted while occluded
    v: float
    mask_clearance_px: float  # px to the peg's self-mask (inf: none learned)
    message: str = ''


class Robot(Protocol):
    def pose(self) -> Pose:
        """The robot's own idea of where the peg tip is now (never ground truth)."""

    def move_to(self, x: float, y: float, z: float, theta6: float) -> Pose:
        """Move in a straight line and turn joint 6; return the pose reached.

        Raises RobotRefused (rejected or failed; OutsideWorkspace when the target is outside the
        robot's workspace; JointLimit when it would pass a joint limit), WaitTimeout, Canceled.
        """

    def joint_limits(self) -> tuple[float, float] | None:
        """The final joint's (lower, upper) limits in rad, as the driver publishes them, or None
        when it publishes none (then only its refusals bound the sweeps). Does not wait."""


class Vision(Protocol):
    def select(self, u: float, v: float) -> tuple[float, float]:
        """Start tracking the feature nearest pixel (u, v); return where it is. FeatureLost if none."""

    def feature(self) -> tuple[float, float]:
        """The tracked feature's image position (px), settled and averaged over a few frames
        captured after this call began. Raises FeatureOccluded (hidden for now), FeatureLost,
        WaitTimeout."""

    def peek(self) -> FeatureView:
        """The newest tracked frame's view of the feature, from a frame captured after the robot's
        last move ended. Raises FeatureLost (never tracked), WaitTimeout."""

    def image_size(self) -> tuple[int, int]:
        """(width, height) of the camera image, px."""

    def self_mask(self) -> np.ndarray | None:
        """The peg's self-mask as the tracker learned it in this goal (a 2-D array, non-zero on
        the peg's image), or None while it has not learned one. Does not wait."""

    def start_sweep(self) -> int:
        """Begin collecting (theta6, u, v) samples for a new image-ellipse; returns its id."""

    def pause_sweep(self) -> None:
        """Stop collecting while the robot translates (probe moves must not enter the fit)."""

    def resume_sweep(self) -> None:
        """Collect again."""

    def stop_sweep(self) -> Sweep:
        """Close the sweep and fit it. Raises FitFailed with the fitter's reason."""
