"""The flights of the envelope: legs of depth and speed flown as a mission by the one control
sample (:mod:`sitl.closed_loop`), and measured against the envelope's goals.

A leg is a mission set-point: a speed change where the speed changes, then its depth, held for
``hold_s`` once within ``band_m`` (the mission's hold; the vehicle's own at-speed test: "hold
1.0 m until within ±0.2 m for 50 s"). :func:`fly` flies the legs in the offline closed loop,
with the service's control sample, failsafes and the board's wire; the controller is the
envelope MPC (:class:`~autopilot.core.control.envelope.controller.EnvelopeController`) or one
of its kind (the old software's scheme of :mod:`autopilot_tools.handover`), flown as a tuning
(:class:`~autopilot.core.control.envelope.tuned.EnvelopeTuning`). :func:`judge` measures a run.
A run ends with its mission, or at the first sample after a failsafe latched (the rows
that follow would be the emergency ascent's, not the controller's) — or, ``until_surface``,
once the vehicle is back at the surface, so that the commands through the latch and the ascent
are judged too. Deterministic for a given config, seed and faults (the SITL's,
:mod:`sitl.faults`).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from typing import Any, Protocol, cast

import numpy as np
from numpy.typing import NDArray

from autopilot.config import VehicleConfig
from autopilot.core.control.envelope.controller import EnvelopeController, EnvelopeStep
from autopilot.core.control.envelope.tuned import EnvelopeTuning
from autopilot.core.control.qp import SOLVED
from autopilot.mavlink.mission_items import MissionItem, change_speed, setpoints, waypoint
from sitl.closed_loop import closed_loop_steps
from sitl.faults import FaultSet

Vector = NDArray[np.float64]
DEFAULT_BAND_M = 0.2
"""The paper's ±0.2 m band (section 4), which the at-speed test also uses."""
MAX_DURATION_S = 1200.0
LIMIT_TOL = 1e-9
"""A command this far beyond a limit is float rounding, not beyond it."""


@dataclass(frozen=True)
class Leg:
    """Hold ``depth_m`` at ``speed_m_s`` for ``hold_s`` within ``band_m``: a mission set-point,
    whose hold counts inside its band. ``settle`` names the legs whose hold is meant to start
    only there (every hold does, as the mission flies it)."""

    depth_m: float
    speed_m_s: float
    hold_s: float
    settle: bool = False
    band_m: float = DEFAULT_BAND_M


TRANSIT = (
    Leg(1.0, 0.0, 30.0, settle=True),
    Leg(1.0, 1.0, 60.0),
    Leg(2.0, 1.0, 90.0),
    Leg(1.0, 0.0, 120.0),
)
"""Hover at 1 m, accelerate to 1.0 m/s, hold 2 m at speed, decelerate and hover at 1 m."""
AT_SPEED = (
    Leg(1.0, 0.0, 50.0, settle=True),
    Leg(1.0, 0.8, 80.0),
    Leg(1.0, 0.0, 60.0),
)
"""The Delphin2's own at-speed test: 1.0 m within ±0.2 m for 50 s, 0.8 m/s for 80 s, stop."""
CLIMB = (
    Leg(1.0, 0.0, 30.0, settle=True),
    Leg(1.0, 0.8, 60.0),
    Leg(2.0, 0.8, 60.0),
    Leg(1.0, 0.8, 60.0),
    Leg(1.0, 0.0, 30.0),
)
"""Down a metre and back up at the at-speed test's 0.8 m/s: the climb is the buoyancy's and the
pitch's, the thrusters pushing down only."""
CASES = {"transit": TRANSIT, "at_speed": AT_SPEED, "climb": CLIMB}


class FlightController(Protocol):
    """What the loop needs of a controller of the envelope."""

    def start(self, y0: Vector, speed_m_s: float = 0.0) -> Any: ...

    def step(
        self,
        state: Any,
        y: Vector,
        reference: Vector,
        speed_demand_m_s: float,
        measured_speed_m_s: float | None = None,
    ) -> tuple[EnvelopeStep, Any]: ...


@dataclass(frozen=True)
class FlightRow:
    """One control sample of a flight: the truth, the demands and every actuator's command."""

    t_s: float
    leg: int
    depth_m: float
    pitch_rad: float
    surge_m_s: float
    depth_setpoint_m: float
    speed_demand_m_s: float
    thrust_n: tuple[float, float]
    sternplane_deg: float
    propeller_setpoint: float
    speed_estimate_m_s: float
    plan_ok: bool
    mode: str = "AUTO"
    """The vehicle's mode (the run log's): SURFACE once a failsafe has latched (the set-point
    and speed demand then NaN: the vehicle flies its own ascent)."""
    complete: bool = False
    """The mission has completed with this sample (the last leg's hold is done)."""


def mission_of(legs: Sequence[Leg]) -> tuple[MissionItem, ...]:
    """The legs as mission items: a speed change before each leg whose speed differs from the
    one before it (0 before the first), then its set-point."""
    items: list[MissionItem] = []
    speed = 0.0
    for leg in legs:
        if leg.speed_m_s != speed:
            items.append(change_speed(len(items), leg.speed_m_s))
            speed = leg.speed_m_s
        items.append(waypoint(len(items), leg.depth_m, leg.hold_s, leg.band_m))
    return tuple(items)


def fly(
    config: VehicleConfig,
    legs: Sequence[Leg],
    controller: FlightController | None = None,
    seed: int | None = None,
    max_duration_s: float = MAX_DURATION_S,
    faults: FaultSet | None = None,
    until_surface: bool = False,
) -> Iterator[FlightRow]:
    """Yield one row per control sample of the mission, until the last leg ends (module
    docstring); ``seed`` is the sensors' noise generator's (default: the config's), ``faults``
    the SITL's. ``until_surface``: a run whose failsafe latched goes on until the vehicle is at
    the surface in truth (:func:`~sitl.closed_loop.closed_loop_steps`'), its rows carrying the
    leg flown when the failsafe latched."""
    if config.vertical_plane is None:
        raise ValueError("the flight loop needs the config's vertical_plane")
    if seed is not None:
        sensors = replace(config.simulator.sensors, seed=seed)
        config = replace(config, simulator=replace(config.simulator, sensors=sensors))
    flying = controller if controller is not None else EnvelopeController(config)
    mission = mission_of(legs)
    leg_of = {sp.seq: i for i, sp in enumerate(setpoints(mission))}
    tuning = EnvelopeTuning(config, cast(EnvelopeController, flying))
    steps = closed_loop_steps(
        config,
        mission,
        controller=tuning,
        label=type(flying).__name__,
        max_duration_s=max_duration_s,
        faults=faults,
        until_surface=until_surface,
    )
    leg: int | None = None
    for step in steps:
        row, command = step.row, step.command
        if row.mission_seq >= 0:
            leg = leg_of[row.mission_seq]
        elif not (until_surface and row.mode == "SURFACE" and leg is not None):
            continue  # before the mission, or the ascent of a run judged up to its latch
        if command is None:
            continue
        truth = step.truth
        yield FlightRow(
            row.t_s,
            leg,
            truth.body.depth_m,
            truth.body.pitch_rad,
            truth.surge_m_s,
            row.depth_ref_m,
            row.speed_ref_m_s,
            command.thrust_n,
            command.sternplane_deg,
            command.propeller_setpoint,
            row.surge_m_s,
            row.solver_status == SOLVED,
            row.mode,
            step.complete,
        )
        if row.mode == "SURFACE" and not until_surface:  # the controller flies no more
            return


@dataclass(frozen=True)
class Verdict:
    """A run measured against the envelope's goals."""

    complete: bool
    """The mission completed with no failsafe (every leg's hold done, never in SURFACE)."""
    duration_s: float
    rms_error_m: float
    """RMS of the depth error over the samples after each leg's depth was first reached."""
    peak_error_m: float
    """The largest depth error over those samples."""
    peak_pitch_deg: float
    """The largest |pitch| over the samples after the first depth was first reached."""
    beyond_limits: int
    """Samples with any command beyond its amplitude or rate limit (:func:`beyond_limits`)."""
    failed_solves: int
    leg_peaks_m: tuple[float, ...] = ()
    """The largest depth error of each leg once reached (nan: never reached); for a leg that
    changes the depth this is about the band itself, the error at which it was reached."""
    leg_overshoots_m: tuple[float, ...] = ()
    """How far each leg went past its depth on the far side from where it started (0: never)."""
    excursions: int = 0
    """Samples outside a leg's band after the leg had reached it."""


def judge(config: VehicleConfig, legs: Sequence[Leg], rows: Sequence[FlightRow]) -> Verdict:
    """Depth error from the sample each leg's depth was first within its band (or, for a leg
    of the same depth as the one before, from the leg's start); pitch from the first reach on;
    each command against the config's limits (:func:`beyond_limits`). The depth, pitch and
    solves are the controller's: the rows with a set-point, not the ascent's after a failsafe."""
    if config.vertical_plane is None:
        raise ValueError("judging a flight needs the config's vertical_plane")
    h = config.controller.sample_time_s
    errors: list[float] = []
    peaks = [math.nan] * len(legs)
    overshoots = [0.0] * len(legs)
    excursions = 0
    starts: dict[int, float] = {}
    pitches: list[float] = []
    reached: set[int] = set()
    flown = [row for row in rows if not math.isnan(row.depth_setpoint_m)]
    for row in flown:
        leg = legs[row.leg]
        error = row.depth_m - row.depth_setpoint_m
        start = starts.setdefault(row.leg, error)
        if start != 0.0 and error * start < 0.0:
            overshoots[row.leg] = max(overshoots[row.leg], abs(error))
        same_depth = row.leg > 0 and legs[row.leg - 1].depth_m == leg.depth_m
        if abs(error) <= leg.band_m or (same_depth and row.leg - 1 in reached):
            reached.add(row.leg)
        if row.leg in reached:
            errors.append(error)
            excursions += int(abs(error) > leg.band_m)
            peak = peaks[row.leg]
            peaks[row.leg] = abs(error) if math.isnan(peak) else max(peak, abs(error))
        if reached:
            pitches.append(abs(row.pitch_rad))
    done = bool(rows) and rows[-1].complete and all(row.mode != "SURFACE" for row in rows)
    array = np.array(errors) if errors else np.array([math.nan])
    return Verdict(
        complete=done,
        duration_s=(rows[-1].t_s + h) if rows else 0.0,
        rms_error_m=float(np.sqrt(np.mean(array**2))),
        peak_error_m=float(np.max(np.abs(array))),
        peak_pitch_deg=math.degrees(max(pitches)) if pitches else math.nan,
        beyond_limits=beyond_limits(config, rows),
        failed_solves=sum(not row.plan_ok for row in flown),
        leg_peaks_m=tuple(peaks),
        leg_overshoots_m=tuple(overshoots),
        excursions=excursions,
    )


def beyond_limits(config: VehicleConfig, rows: Sequence[FlightRow]) -> int:
    """The samples with a command beyond its amplitude or rate limit: the thrust's (17)–(18),
    the sternplanes' range and rate, the propeller's range and rate. A row without a set-point
    (the emergency ascent after a failsafe) is held to every limit but the thrust's range (17):
    the ascent reverses the thrust below u_min by design (:mod:`autopilot.core.vehicle.ascent`)."""
    plane = config.vertical_plane
    if plane is None:
        raise ValueError("judging a flight needs the config's vertical_plane")
    lim, h = config.limits, config.controller.sample_time_s
    fins, prop = plane.sternplanes, plane.propeller
    lows = (*lim.u_min_n, fins.min_deg, 0.0)
    highs = (*lim.u_max_n, fins.max_deg, prop.max_setpoint)
    rates = (
        *zip(lim.du_min_n, lim.du_max_n, strict=True),
        (-fins.rate_deg_per_s * h, fins.rate_deg_per_s * h),
        (-prop.rate_setpoint_per_s * h, prop.rate_setpoint_per_s * h),
    )
    beyond = 0
    prev: FlightRow | None = None
    for row in rows:
        values = (*row.thrust_n, row.sternplane_deg, row.propeller_setpoint)
        first = 0 if not math.isnan(row.depth_setpoint_m) else len(row.thrust_n)
        outside = any(
            values[i] < lows[i] - LIMIT_TOL or values[i] > highs[i] + LIMIT_TOL
            for i in range(first, len(values))
        )
        if prev is not None:
            before = (*prev.thrust_n, prev.sternplane_deg, prev.propeller_setpoint)
            outside |= any(
                not lo - LIMIT_TOL <= v - b <= hi + LIMIT_TOL
                for v, b, (lo, hi) in zip(values, before, rates, strict=True)
            )
        beyond += int(outside)
        prev = row
    return beyond


def with_noise(config: VehicleConfig, depth_noise_m: float) -> VehicleConfig:
    """The config with the simulator's depth noise set (the goals' 1 cm)."""
    sensors = replace(config.simulator.sensors, depth_noise_m=depth_noise_m)
    return replace(config, simulator=replace(config.simulator, sensors=sensors))
