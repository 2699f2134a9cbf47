"""Failsafe decisions (pure): which fault is present, which is latched, and what the vehicle does.

Faults, each with the action the service takes (the vehicle is positively buoyant: at minimum
thrust it rises):

    SENSOR       depth or attitude stale (> FS_SENS_TOUT of board time, or of wall time when
                 the board falls silent) or invalid (NaN, impossible) → no MPC on bad data,
                 SURFACE at minimum thrust
    DEPTH        deeper than FS_MAX_DEPTH → SURFACE
    SOLVER       the QP failed and the last plan ran out (FS_SOLVER_MAX samples) → SURFACE
    GCS          no ground-station heartbeat for FS_GCS_TOUT, once one was seen, while armed →
                 FS_GCS_ACTION: continue (report only), hold (DEPTH_HOLD here) or surface
    DISTURBANCE  the heave force has been held back by a thrust limit for FS_SAT_TOUT while the
                 depth error stayed outside the band and did not shrink: a disturbance the
                 thrusters cannot hold (for example lost buoyancy larger than the thrust range)
                 → reported and SURFACE (:class:`DisturbanceWatch`)
    STALL        the autopilot itself stopped (its event loop blocked) for longer than
                 FS_SENS_TOUT while armed, so the board went unanswered → SURFACE

SENSOR also covers a reading that is frozen for FS_STUCK_TOUT while its timestamps advance
(:class:`autopilot.core.vehicle.sensing.Repeats`). Latching and clearing are
:class:`autopilot.core.vehicle.flight.Failsafes`; the decisions are made in the control sample
(:mod:`autopilot.core.vehicle.sample`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from enum import Enum

from autopilot.config.control import Limits
from autopilot.config.failsafe import FailsafeParams
from autopilot.core.vehicle.mission import DEFAULT_BAND_M

PITCH_LIMIT_RAD = math.pi / 2
DEPTH_SLACK_M = 1.0
"""A measured depth this far above the surface or below the deepest the vehicle can be is
impossible."""


class Fault(Enum):
    SENSOR = "sensor"
    DEPTH = "depth"
    SOLVER = "solver"
    GCS = "gcs"
    DISTURBANCE = "disturbance"
    STALL = "stall"
    LEAK = "leak"
    BATTERY = "battery"
    """Below BATT_LOW_VOLT: end the mission and surface."""
    BATTERY_CRITICAL = "battery_critical"
    TEMPERATURE = "temperature"
    THRUSTER = "thruster"
    """A thruster that does not follow its command: stalled, disconnected or reversed."""
    HEALTH = "health"
    """The board's health reports (battery, leak, hull) stopped coming."""
    ENVELOPE = "envelope"
    """Pitch, roll or vertical rate beyond its limit, the dive too long, an item not reached."""
    ESTIMATOR = "estimator"
    LOGGING = "logging"


class Action(Enum):
    NONE = "none"
    REPORT = "report"
    HOLD = "hold"
    SURFACE = "surface"
    ASCENT = "ascent"
    """SURFACE with the emergency ascent from its first step: reverse thrust at once."""


SEVERE = frozenset(
    {
        Fault.SENSOR,
        Fault.SOLVER,
        Fault.DISTURBANCE,
        Fault.STALL,
        Fault.LEAK,
        Fault.BATTERY_CRITICAL,
        Fault.THRUSTER,
        Fault.ESTIMATOR,
    }
)
"""Faults that mean control is lost (HEARTBEAT system_status EMERGENCY rather than CRITICAL)."""


def sensor_problem(
    depth_m: float, pitch_rad: float, data_age_s: float, timeout_s: float, deepest_m: float
) -> str | None:
    """Why this depth/attitude sample must not be controlled on, or None.

    ``deepest_m`` is the deepest the vehicle can be: on the vehicle its depth rating
    (``vehicle.depth_rating_m``), never the simulator's tank.
    """
    if not (math.isfinite(depth_m) and math.isfinite(pitch_rad)):
        return "depth or pitch is not a number"
    if (impossible := impossible_depth(depth_m, deepest_m)) is not None:
        return impossible
    if abs(pitch_rad) > PITCH_LIMIT_RAD:
        return f"impossible pitch {pitch_rad:.2f} rad"
    if data_age_s > timeout_s:
        return f"sensor data {data_age_s:.2f} s old"
    return None


def impossible_depth(depth_m: float, deepest_m: float) -> str | None:
    """Why ``depth_m`` cannot be a measurement (above the surface, below the deepest the vehicle
    can be, each by more than :data:`DEPTH_SLACK_M`), or None."""
    if depth_m < -DEPTH_SLACK_M or depth_m > deepest_m + DEPTH_SLACK_M:
        return f"impossible depth {depth_m:.2f} m"
    return None


@dataclass
class SaturationWatch:
    """Tracks how long the thrust has sat on one limit while the depth error is not shrinking.

    The error is judged against the set-point it started on: a new set-point (``setpoint_m``)
    restarts the clock, so that the vehicle rising at minimum thrust toward a shallower item,
    its error growing by the step and then shrinking, is not taken for one losing ground.
    """

    since_s: float | None = None
    error_at_start_m: float = 0.0
    setpoint_m: float | None = None

    def update(
        self,
        t_s: float,
        saturated: bool,
        error_m: float,
        band_m: float,
        setpoint_m: float | None = None,
    ) -> float:
        """Seconds saturated and losing ground (0 when not)."""
        losing = saturated and abs(error_m) > band_m
        if not losing:
            self.since_s = None
            return 0.0
        moved = setpoint_m != self.setpoint_m
        if self.since_s is None or moved or abs(error_m) < self.error_at_start_m - band_m:
            # started, a new set-point, or the error is shrinking noticeably: restart the clock
            self.since_s = t_s
            self.error_at_start_m = abs(error_m)
            self.setpoint_m = setpoint_m
        return t_s - self.since_s


SATURATION_MARGIN_N = 0.3
"""A thruster this close to a limit has no heave authority left to speak of.

Not the controllers' exact clip (1e-6 N): with the disturbance option on, the paper's MPC holds
both thrusters 0.1 N above their 0.7 N floor while a 10 N loss of buoyancy sinks the vehicle to
the tank floor (``tests/unit/test_disturbance_watch.py``), the feedforward adding back each sample a
little of what the plan takes off. 0.3 N is under half the smallest margin a holdable hover of
the shipped scenarios leaves (1.41 N front against the 0.7 N floor, B − W = 3 N)."""


def heave_limit(
    u_n: Iterable[float], limits: Limits, error_m: float, margin_n: float = SATURATION_MARGIN_N
) -> str | None:
    """The thrust limit that holds the heave force back in the direction it must go, or None.

    Too deep (``error_m`` = depth − set-point > 0) the vehicle needs less downward thrust; too
    shallow, more. For the pitch moment M = −(x_f T_f + x_r T_r) the controller holds, the heave
    force T_f + T_r can move only as far as the first thruster to reach its limit allows: both
    change together, in the ratio that keeps M. So the heave force is at its extreme, for that
    moment, as soon as *one* thruster is on the limit in that direction, not only when both are:
    a feedforward or a pitch correction that keeps the other thruster off it (the disturbance
    option splits its moves by the lever arms; the drag-aware MPC holds pitch) gives the
    controller no more heave force to use. "On" is within ``margin_n`` (see
    :data:`SATURATION_MARGIN_N`). Returns ``"floor"``, ``"ceiling"`` or None.
    """
    pairs = list(zip(u_n, limits.u_min_n, limits.u_max_n, strict=True))
    if error_m > 0.0 and any(u <= low + margin_n for u, low, _ in pairs):
        return "floor"
    if error_m < 0.0 and any(u >= high - margin_n for u, _, high in pairs):
        return "ceiling"
    return None


THRUST_FILTER_S = 2.0
"""Time constant of the low-pass filter on the thrust that :class:`DisturbanceWatch` judges.

A controller that has run out of heave force still moves its command: noise, a feedforward's
corrections (with the disturbance option on, bumps of up to 0.4 N off the floor every few
seconds while the vehicle sinks) or a pitch correction. Judged sample by sample, each bump
restarted the clock and the failsafe never latched; judged on the filtered thrust, it does."""


@dataclass
class DisturbanceWatch:
    """The DISTURBANCE decision: the heave force on a limit and losing ground for a timeout.

    Call :meth:`update` once per control sample with the thrust just commanded; it returns the
    failsafe's reason once :func:`heave_limit` of the thrust, low-pass filtered over
    :data:`THRUST_FILTER_S`, has held for ``timeout_s`` while the depth error stayed outside
    the band and did not shrink by a band (:class:`SaturationWatch`), else None. Pure: time is
    an argument, the watch owns its state.
    """

    watch: SaturationWatch = field(default_factory=SaturationWatch)
    filtered_n: tuple[float, ...] | None = None
    """The low-passed thrust of each thruster."""
    last_t_s: float | None = None

    def update(
        self,
        t_s: float,
        u_n: Iterable[float],
        error_m: float,
        band_m: float,
        limits: Limits,
        timeout_s: float,
        setpoint_m: float | None = None,
    ) -> str | None:
        """The reason to latch DISTURBANCE at time ``t_s``, or None; ``error_m`` = z − z_ref, on
        the set-point ``setpoint_m`` (a new one restarts the clock, :class:`SaturationWatch`)."""
        thrust = tuple(float(u) for u in u_n)
        if self.filtered_n is None or self.last_t_s is None:
            self.filtered_n = thrust
        else:
            share = 1.0 - math.exp(-max(t_s - self.last_t_s, 0.0) / THRUST_FILTER_S)
            self.filtered_n = tuple(
                f + share * (u - f) for f, u in zip(self.filtered_n, thrust, strict=True)
            )
        self.last_t_s = t_s
        side = heave_limit(self.filtered_n, limits, error_m)
        held_s = self.watch.update(
            t_s, side is not None, error_m, max(band_m, DEFAULT_BAND_M), setpoint_m
        )
        if side is None or held_s < timeout_s:
            return None
        return f"thrust on its {side} {held_s:.0f} s, depth off {error_m:+.2f} m"


ACTION_OF = {
    "disabled": Action.NONE,
    "continue": Action.REPORT,
    "warn": Action.REPORT,
    "hold": Action.HOLD,
    "surface": Action.SURFACE,
    "ascent": Action.ASCENT,
}
"""The configured choices (FS_GCS_ACTION, FS_LEAK_ENABLE, BATT_FS_*_ACT …) as actions."""


def action_for(fault: Fault, settings: FailsafeParams) -> Action:
    """What the vehicle does when ``fault`` latches, as its parameter says."""
    chosen = {
        Fault.GCS: settings.gcs_action,
        Fault.LEAK: settings.leak_action,
        Fault.BATTERY: settings.battery_low_action,
        Fault.BATTERY_CRITICAL: settings.battery_critical_action,
        Fault.TEMPERATURE: settings.temperature_action,
        Fault.THRUSTER: settings.thruster_action,
        Fault.LOGGING: settings.log_action,
    }.get(fault)
    return Action.SURFACE if chosen is None else ACTION_OF[chosen]


def enabled(fault: Fault, settings: FailsafeParams) -> bool:
    """Whether ``fault`` is watched at all (its action is not ``disabled``)."""
    return action_for(fault, settings) is not Action.NONE
