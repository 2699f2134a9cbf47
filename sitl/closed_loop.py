"""The offline closed loop: the vehicle's own control sample flying a mission against the physics.

No network, no threads: per control sample k (t = k·h) the pipeline is

    sensors(vehicle) → control sample (autopilot/core/vehicle/sample.py: depth, mission, failsafes,
    observer, QP, eq. (3), safe thrust) → ESC command → vehicle.step(h)

with exactly the function the service runs for each board sample, so a tuning found here, and
the failsafes it trips, carry over to the vehicle. Deterministic for a given config and seed.
A reading that makes no control instant (one the autopilot drops, or waits on the next to
judge, under a fault of the board's clock) runs no control sample: the ESCs hold the last
command, as on the vehicle.

What crosses the link crosses it as MAVLink carries it: the readings, the board's health
reports among them, are gathered into board samples by the service's own
:class:`~autopilot.core.vehicle.board.BoardReadings`, rounded as SCALED_PRESSURE2, ATTITUDE,
ESC_STATUS, BATTERY_STATUS and SCALED_PRESSURE carry them (:mod:`sitl.wire` builds both the
board's messages and these values, faults applied), and the ESCs get the sample's
:class:`~autopilot.core.control.thrusters.ActuatorCommand` as SET_ACTUATOR_CONTROL_TARGET carries
it, so a run here equals, row for row, the service flying the same samples
(tests/service/test_one_sample.py). The context is the service's assembly
(:func:`autopilot.core.vehicle.assembly.assemble`). The surface pressure is known (as if the
operator had configured the simulator's), and the run starts as an operator starts one: the
first sample finds the vehicle disarmed and gives the first estimate (READY); then the
operator's own transitions arm it and start the mission (:func:`autopilot.core.vehicle.flight.arm`,
:func:`~autopilot.core.vehicle.flight.mission_start`). It ends when the mission completes,
``FAILSAFE_TAIL_S`` after a failsafe latched (the vehicle is then surfacing and the mission
cannot complete) — with ``until_surface``, not before the vehicle is at the surface in truth
(shallower than FS_SURF_DEPTH), so that the run shows the whole ascent — or at
``max_duration_s``.

The controller is the paper's MPC unless the caller passes another with the same shape
(:class:`autopilot.core.vehicle.sample.SampleController`), such as the PID baseline of
:mod:`autopilot_tools.pid`. ``design`` is the config the vehicle believes (its failsafe settings
and limits; by default ``config``); the vehicle is always built from ``config``: a caller that
designs its controller on another config flies a model mismatch.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace

import numpy as np

from autopilot.config import VehicleConfig
from autopilot.config.control import Limits, SolverSettings, Tuning
from autopilot.core.control.thrusters import ActuatorCommand, plane_controls
from autopilot.core.vehicle import assembly
from autopilot.core.vehicle import flight as fl
from autopilot.core.vehicle import sample as cs
from autopilot.core.vehicle.board import BoardReadings, BoardSample
from autopilot.core.vehicle.events import Say
from autopilot.mavlink.health import battery_report
from autopilot.mavlink.mission_items import MissionItem, setpoints
from autopilot.runlog import Sample
from sitl import wire as board_wire
from sitl.faults import LINK_KINDS, FaultSet, physics
from sitl.sensors import Sensors
from sitl.vehicle import NO_COMMAND, Command, VehicleState, command_from_controls

DEFAULT_MAX_DURATION_S = 1800.0
FAILSAFE_TAIL_S = 20.0
"""How long a run goes on after a failsafe latched, so the log shows the vehicle's reaction."""
OFFLINE_TIME_LIMIT_S = 1.0
"""OSQP's wall-clock cap offline, where determinism matters more than real time."""


@dataclass(frozen=True)
class RunOutcome:
    """How a run ended: ``complete`` when the last set-point's hold finished."""

    complete: bool
    duration_s: float
    samples: int
    failsafe: str | None = None
    """The failsafes the loop latched (``sensor``, ``depth``, ``disturbance`` …), or None."""
    failsafe_t_s: float = math.nan
    """When the first of them latched."""
    announcements: tuple[str, ...] = ()
    """What the vehicle said to its operator during the run (STATUSTEXT), in order."""
    surfaced_t_s: float = math.nan
    """When the vehicle, after the first failsafe latched, was first at the surface in truth
    (its true depth shallower than FS_SURF_DEPTH); NaN if it was not before the run ended."""


def wire(value: float) -> float:
    """A float as a MAVLink float field carries it (float32)."""
    return float(np.float32(value))


def board_sample(
    readings: BoardReadings, reported: board_wire.Sample, truth: VehicleState
) -> BoardSample | None:
    """The board sample the service gathers from the SITL board's messages for this instant,
    each value as its field carries it (float32 floats, ESC_STATUS's int32 rpm, BATTERY_STATUS's
    mV and cA, SCALED_PRESSURE's cdegC), in the order the board sends them; None when the
    readings make no control instant (a reading the autopilot drops or waits to judge)."""
    s = reported
    if s.attitude:
        readings.attitude(s.t_ms, wire(s.pitch_rad), wire(s.pitch_rate_rad_s))
    readings.esc(float(round(s.rpm[0])), float(round(s.rpm[1])))
    if s.hull:
        readings.hull(board_wire.cdeg(s.health.hull_temp_c) / 100.0)
    if s.battery:
        readings.battery(*battery_report(board_wire.battery_status(s.health)))
    readings.leak_detector(s.leak if s.leak_detector else None)
    readings.truth(wire(truth.body.depth_m), wire(truth.body.pitch_rad), truth.buoyancy_surplus_n)
    sample = readings.pressure(s.t_ms, wire(s.press_hpa)) if s.pressure else None
    readings.notes.clear()
    return sample


def vehicle_context(
    design: VehicleConfig,
    surface_hpa: float,
    tuning: Tuning | None = None,
    limits: Limits | None = None,
    solver: SolverSettings | None = None,
    controller: cs.SampleController | None = None,
    label: str | None = None,
) -> cs.Context:
    """The control sample's context: the MPC of ``tuning`` (or ``controller``) on ``design``."""
    if solver is None:
        # The vehicle's wall-clock cap (20 ms) would make an offline run depend on how busy
        # the machine is: a solve preempted past it fails and the run takes the fallback.
        solver = replace(design.controller.solver, time_limit_s=OFFLINE_TIME_LIMIT_S)
    settings = assembly.resolved(design, tuning, limits, solver)
    if controller is not None and label is None:
        label = ""
    return assembly.assemble(design, settings, surface_hpa, controller, label)


@dataclass(frozen=True)
class Step:
    """One control sample of a run: its run-log row, the vehicle's true state it read, and the
    command it sent."""

    row: Sample
    truth: VehicleState
    command: ActuatorCommand | None
    complete: bool
    """The mission completed with this sample."""


def closed_loop(
    config: VehicleConfig,
    mission: tuple[MissionItem, ...],
    tuning: Tuning | None = None,
    limits: Limits | None = None,
    solver: SolverSettings | None = None,
    max_duration_s: float = DEFAULT_MAX_DURATION_S,
    clock: Callable[[], float] | None = None,
    outcome: list[RunOutcome] | None = None,
    controller: cs.SampleController | None = None,
    label: str | None = None,
    design: VehicleConfig | None = None,
    faults: FaultSet | None = None,
    until_surface: bool = False,
) -> Iterator[Sample]:
    """Yield one run-log sample per control sample until the run ends (module docstring);
    the arguments are :func:`closed_loop_steps`'."""
    for step in closed_loop_steps(
        config,
        mission,
        tuning,
        limits,
        solver,
        max_duration_s,
        clock,
        outcome,
        controller,
        label,
        design,
        faults,
        until_surface,
    ):
        yield step.row


def closed_loop_steps(
    config: VehicleConfig,
    mission: tuple[MissionItem, ...],
    tuning: Tuning | None = None,
    limits: Limits | None = None,
    solver: SolverSettings | None = None,
    max_duration_s: float = DEFAULT_MAX_DURATION_S,
    clock: Callable[[], float] | None = None,
    outcome: list[RunOutcome] | None = None,
    controller: cs.SampleController | None = None,
    label: str | None = None,
    design: VehicleConfig | None = None,
    faults: FaultSet | None = None,
    until_surface: bool = False,
) -> Iterator[Step]:
    """Yield each control sample's :class:`Step` until the run ends (module docstring).

    ``clock`` (for example ``time.perf_counter``) times each control sample into ``step_us``;
    without it the run is fully deterministic. ``outcome``, if given, receives a RunOutcome.
    ``controller``, if given, flies instead of the MPC built from ``tuning``, ``limits`` and
    ``solver``; ``label`` names it in the run log's ``tuning`` column. ``faults`` are the SITL's
    ``--fault`` kinds (:mod:`sitl.faults`) but those of the link (:data:`LINK_KINDS`), which
    the SITL process has; a fault waiting for SIGUSR1 never starts here. ``until_surface``: a
    run that latched a failsafe goes on until the vehicle is at the surface (module docstring).
    """
    faults = faults if faults is not None else FaultSet()
    link = sorted(set(faults.kinds()) & LINK_KINDS)
    if link:
        raise ValueError(f"{', '.join(link)}: a fault of the link, flown by the SITL process")
    design = design if design is not None else config
    plan = setpoints(mission)
    if not plan:
        raise ValueError("the mission has no set-points to fly")
    sim = config.simulator.sensors
    ctx = vehicle_context(
        design, sim.surface_pressure_hpa, tuning, limits, solver, controller, label
    )
    h = design.controller.sample_time_s
    vehicle = physics(config, faults)
    sensors = Sensors(sim, config.vehicle.rho_kg_m3)
    sizes, water_c = config.simulator.faults, config.simulator.hull.water_temperature_c
    readings = BoardReadings(h)
    body, command = vehicle.initial_state(), NO_COMMAND
    loop = cs.start(fl.Flight(plan=plan), ctx.surface, None)
    said: list[str] = []
    tail = _Tail(design.failsafe.surface_depth_m, until_surface)
    plane = config.vertical_plane
    max_setpoint = plane.propeller.max_setpoint if plane is not None else 0.0
    k = 0
    while k < round(max_duration_s / h) and not loop.flight.progress.complete:
        t_s = k * h
        started = clock() if clock is not None else 0.0
        health = sensors.read_health(body, vehicle.power)
        reported = board_wire.reported(
            sensors.read(body), health, faults, body.t_s, h, sizes, sensors.hpa_per_m, water_c
        )
        sample = board_sample(readings, reported, body)
        if sample is not None:
            loop, effects = cs.control_sample(ctx, loop, sample)
            if effects.row is not None and clock is not None:
                row = replace(effects.row, step_us=(clock() - started) * 1e6)
                yield Step(row, body, effects.command, loop.flight.progress.complete)
            elif effects.row is not None:
                yield Step(effects.row, body, effects.command, loop.flight.progress.complete)
            said += [e.text for e in effects.events if isinstance(e, Say)]
            loop = _operator(loop, said)
            command = _esc(
                effects.command, command, ctx.controller.thrust_map.max_rpm, t_s, max_setpoint
            )
        read, body = body, vehicle.step(body, command, h)
        k += 1
        if loop.flight.failsafes.latched and tail.ended(t_s, read):
            break
    if outcome is not None:
        flight = loop.flight
        complete = flight.progress.complete
        failsafe = flight.failsafes.active
        outcome.append(
            RunOutcome(
                complete, k * h, k, failsafe, tail.failsafe_t_s, tuple(said), tail.surfaced_t_s
            )
        )


@dataclass
class _Tail:
    """The run after its first failsafe: when that latched, when the vehicle was at the surface
    in truth, and whether the run has shown enough of it."""

    surface_m: float
    until_surface: bool
    failsafe_t_s: float = math.nan
    surfaced_t_s: float = math.nan

    def ended(self, t_s: float, truth: VehicleState) -> bool:
        """Called each sample once a failsafe is latched, with the state the sample read."""
        if math.isnan(self.failsafe_t_s):
            self.failsafe_t_s = t_s
        if math.isnan(self.surfaced_t_s) and truth.body.depth_m <= self.surface_m:
            self.surfaced_t_s = t_s
        if t_s - self.failsafe_t_s < FAILSAFE_TAIL_S:
            return False
        return not (self.until_surface and math.isnan(self.surfaced_t_s))


def _esc(
    sent: ActuatorCommand | None, last: Command, max_rpm: float, t_s: float, max_setpoint: float
) -> Command:
    """The command the ESCs, the propeller and the sternplanes hold after this sample: the
    sample's, as the link carries it (SET_ACTUATOR_CONTROL_TARGET, the SITL board's decoding)."""
    if sent is None:
        return last
    front, rear = wire(sent.controls[0]), wire(sent.controls[1])
    propeller, fins = (wire(c) for c in plane_controls(sent, max_setpoint))
    release = 1.0 if sent.drop_weight else 0.0
    received = command_from_controls(
        front, rear, max_rpm, t_s, release, propeller, fins, max_setpoint
    )
    return received.after(last) if received is not None else last


def _operator(loop: cs.LoopState, said: list[str]) -> cs.LoopState:
    """The operator of an offline run: once the vehicle can be armed, arm it and start."""
    flight = loop.flight
    if flight.armed or flight.failsafes.latched or cs.not_ready(loop) is not None:
        return loop
    armed = fl.arm(flight, True, force=False, not_ready=None)
    started = fl.mission_start(armed.flight, 0)
    said += [e.text for e in (*armed.events, *started.events) if isinstance(e, Say)]
    return replace(loop, flight=started.flight)
