"""Missions of depth set-points as the vehicle flies them: their checks and the sequencer (pure).

A mission is flown as a list of :class:`Setpoint`; the MAVLink layer turns the items a ground
station uploads into these (:mod:`autopilot.mavlink.mission_items`) and maps the reasons a
set-point is refused here (:class:`Problem`) to the protocol's result codes. The conventions,
after ArduSub's and section 4 of the paper:

* a depth set-point holds ``depth_m`` within ``band_m`` for ``hold_s``; the next set-point starts
  once the depth has stayed inside the band for the hold time (section 4: ±0.2 m for 60 s);
  leaving the band restarts the clock. After the last one the vehicle holds its depth and the
  mission is complete;
* the identification manoeuvre (:mod:`autopilot.core.vehicle.excitation`) at a depth settles,
  then steps the thrust sum and difference for its duration inside its safe band, and is reached
  when the duration is over;
* a speed change (MAV_CMD_DO_CHANGE_SPEED) is not flown itself: it sets the forward speed
  through the water, ``speed_m_s``, of every set-point after it, until the next one (ArduSub
  applies its DO_CHANGE_SPEED to the navigation that follows in the same way). Before any, a
  set-point's speed is 0: the vehicle hovers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from autopilot.core.vehicle import excitation as ex
from autopilot.core.vehicle.excitation import Excitation

DEFAULT_BAND_M = 0.2
"""Section 4: the vehicle must stay within ±0.2 m of the set-point."""
MAX_HOLD_S = 86_400.0
"""A day: a longer hold is taken as a typing error."""
HOVER_SPEED_M_S = 0.0
"""The speed of a set-point no speed change has set, and the vehicle's default speed: hover."""
SPEED_NO_CHANGE = -1.0
"""DO_CHANGE_SPEED's param2 (and param3) for "no change" (common.xml)."""
SPEED_DEFAULT = -2.0
"""DO_CHANGE_SPEED's param2 (and param3) for "return to the vehicle's default" (common.xml)."""
SPEED_TYPE_THROUGH_WATER = 0
"""SPEED_TYPE_AIRSPEED, for a vehicle in water its speed through the water: the only speed type
this vehicle holds (it has no velocity over the ground, no DVL), and the one MAVProxy's
``setspeed`` and QGroundControl's mission speed send for a vehicle that is not a multirotor."""


class Problem(Enum):
    """Why a set-point cannot be flown (the MAVLink layer names the field it came in)."""

    HOLD = "hold time"
    BAND = "band"
    DEPTH = "depth"
    DURATION = "duration of the steps"
    STEP_SUM = "step on the thrust sum"
    STEP_DIFFERENCE = "step on the thrust difference"
    NO_STEPS = "no steps: a hold, not an identification"
    BAND_OUTSIDE = "band reaching the surface or the floor"
    SPEED_TYPE = "speed type (only 0, through the water)"
    SPEED = "speed"
    HOVER_ONLY = "speed on a hover-only vehicle"
    THROTTLE = "throttle (this vehicle sets a speed, not a throttle)"


def check_waypoint(
    depth_m: float, hold_s: float, band_m: float, max_depth_m: float
) -> Problem | None:
    """A depth set-point: a hold of 0 to :data:`MAX_HOLD_S`, a band ≥ 0 (0: the default), a
    depth from the surface to ``max_depth_m``."""
    if not (math.isfinite(hold_s) and 0.0 <= hold_s <= MAX_HOLD_S):
        return Problem.HOLD
    if not (math.isfinite(band_m) and band_m >= 0.0):
        return Problem.BAND
    if not (math.isfinite(depth_m) and 0.0 <= depth_m <= max_depth_m):
        return Problem.DEPTH
    return None


def check_identify(
    depth_m: float,
    duration_s: float,
    band_m: float,
    sum_n: float,
    difference_n: float,
    max_depth_m: float,
) -> Problem | None:
    """The identification manoeuvre: steps that are something, its band inside the water."""
    if not (math.isfinite(duration_s) and 0.0 < duration_s <= ex.MAX_DURATION_S):
        return Problem.DURATION
    if not (math.isfinite(band_m) and band_m >= 0.0):
        return Problem.BAND
    for value, problem in ((sum_n, Problem.STEP_SUM), (difference_n, Problem.STEP_DIFFERENCE)):
        if not (math.isfinite(value) and 0.0 <= value <= ex.MAX_AMPLITUDE_N):
            return problem
    if sum_n == 0.0 and difference_n == 0.0:
        return Problem.NO_STEPS
    if not (math.isfinite(depth_m) and 0.0 <= depth_m <= max_depth_m):
        return Problem.DEPTH
    band = identify_band(band_m)
    if depth_m - band < ex.SURFACE_CLEARANCE_M or depth_m + band > max_depth_m:
        return Problem.BAND_OUTSIDE
    return None


def check_speed(
    speed_type: float, speed_m_s: float, throttle: float, max_speed_m_s: float
) -> Problem | None:
    """A speed change: through the water (:data:`SPEED_TYPE_THROUGH_WATER`), 0 to
    ``max_speed_m_s`` or MAVLink's "no change" / "default" (:data:`SPEED_NO_CHANGE`,
    :data:`SPEED_DEFAULT`); no throttle set-point (its "no change", "default", 0 or NaN).
    ``max_speed_m_s`` 0 is a hover-only vehicle: only speed 0 is accepted there."""
    if speed_type != SPEED_TYPE_THROUGH_WATER:
        return Problem.SPEED_TYPE
    if speed_m_s in (SPEED_NO_CHANGE, SPEED_DEFAULT):
        pass
    elif not (math.isfinite(speed_m_s) and speed_m_s >= 0.0):
        return Problem.SPEED
    elif speed_m_s > max_speed_m_s:
        return Problem.HOVER_ONLY if max_speed_m_s <= HOVER_SPEED_M_S else Problem.SPEED
    if not (math.isnan(throttle) or throttle in (SPEED_NO_CHANGE, SPEED_DEFAULT, 0.0)):
        return Problem.THROTTLE
    return None


def speed_after(speed_now_m_s: float, speed_m_s: float) -> float:
    """The speed in force after a checked speed change of ``speed_m_s`` (param2)."""
    if speed_m_s == SPEED_NO_CHANGE:
        return speed_now_m_s
    if speed_m_s == SPEED_DEFAULT:
        return HOVER_SPEED_M_S
    return speed_m_s


def identify_band(band_m: float) -> float:
    """The safe band an identification item asks for (0: the default)."""
    return band_m if band_m > 0.0 else ex.DEFAULT_BAND_M


def waypoint_setpoint(seq: int, depth_m: float, hold_s: float, band_m: float) -> Setpoint:
    """A checked depth set-point as flown (band 0: :data:`DEFAULT_BAND_M`)."""
    return Setpoint(seq, depth_m, hold_s, band_m if band_m > 0.0 else DEFAULT_BAND_M)


def identify_setpoint(
    seq: int, depth_m: float, duration_s: float, band_m: float, sum_n: float, difference_n: float
) -> Setpoint:
    """A checked identification manoeuvre as flown."""
    steps = Excitation(duration_s, sum_n, difference_n, seq)
    return Setpoint(seq, depth_m, steps.item_s, identify_band(band_m), 0.0, steps)


@dataclass(frozen=True)
class Setpoint:
    """A flown item: hold ``depth_m`` within ``band_m`` for ``hold_s``; ``seq`` is its index.

    With ``excite`` it is the identification manoeuvre: ``band_m`` is its safe band and
    ``hold_s`` the item's time once settled.
    """

    seq: int
    depth_m: float
    hold_s: float
    band_m: float
    pitch_rad: float = 0.0
    excite: Excitation | None = None
    speed_m_s: float = HOVER_SPEED_M_S
    """The forward (surge) speed through the water to hold while flying this item, m/s: the
    speed set-point of the mission's last speed change before it (0: hover)."""
    speed_seq: int = -1
    """The seq of the speed change that set ``speed_m_s`` (-1: none)."""

    @property
    def deepest_m(self) -> float:
        """The deepest the item may take the vehicle: the manoeuvre's band counts."""
        return self.depth_m + self.band_m if self.excite is not None else self.depth_m


@dataclass(frozen=True)
class Progress:
    """Where a mission stands: the index into its set-points, and since when it is in band."""

    index: int = 0
    inside_since_s: float | None = None
    complete: bool = False
    stepping_since_s: float | None = None
    """An identification item: when its steps started (None: still settling)."""


def advance(
    plan: tuple[Setpoint, ...], progress: Progress, depth_m: float, t_s: float
) -> tuple[Progress, Setpoint | None]:
    """Update progress with the depth at time t_s; returns the set-point just reached, if any.

    Pure: the caller passes the time (sensor time, not wall time).
    """
    if progress.complete or not plan:
        return Progress(progress.index, None, True), None
    current = plan[progress.index]
    if current.excite is not None and progress.stepping_since_s is not None:
        if t_s - progress.stepping_since_s < current.excite.duration_s:
            return progress, None  # the manoeuvre's guards keep the depth; its clock runs on
        return _passed(plan, progress, current)
    band, hold = current.band_m, current.hold_s
    if current.excite is not None:  # settling before the steps
        band, hold = min(band, ex.SETTLE_BAND_M), ex.SETTLE_S
    if abs(depth_m - current.depth_m) > band:
        return Progress(progress.index, None, False), None
    since = progress.inside_since_s if progress.inside_since_s is not None else t_s
    if t_s - since < hold:
        return Progress(progress.index, since, False), None
    if current.excite is not None:
        return Progress(progress.index, None, False, t_s), None
    return _passed(plan, progress, current)


def _passed(
    plan: tuple[Setpoint, ...], progress: Progress, current: Setpoint
) -> tuple[Progress, Setpoint | None]:
    """The item just reached: the next one, or the mission complete."""
    if progress.index + 1 >= len(plan):
        return Progress(progress.index, None, True), current
    return Progress(progress.index + 1, None, False), current


def target(plan: tuple[Setpoint, ...], progress: Progress) -> Setpoint | None:
    """The set-point being flown (the last one is held once complete)."""
    if not plan:
        return None
    return plan[min(progress.index, len(plan) - 1)]
