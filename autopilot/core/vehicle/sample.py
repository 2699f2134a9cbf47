"""The control sample: one board sample in, the thrust to command and what to announce out (pure).

Every closed loop of the project runs through :func:`control_sample` — the service for each
board sample at a control instant (``autopilot/service``), the offline loop for each simulated
sample (``sitl/closed_loop.py``), and so every campaign. Per sample, in this order:

1. depth from pressure against the surface reference (:mod:`autopilot.core.vehicle.surface`); until
   that is known the thrusters stay stopped and nothing is logged;
2. the sensor checks: a value that is not a number or impossible, attitude older than
   FS_SENS_TOUT, a reading frozen for FS_STUCK_TOUT
   (:class:`~autopilot.core.vehicle.sensing.Repeats`); on bad data no observer update and no MPC,
   the SENSOR failsafe, the safe thrust;
3. the DEPTH failsafe (deeper than FS_MAX_DEPTH);
4. the set-point: the mission sequenced on the measured depth and the board's time, the held
   depth, or none (:func:`autopilot.core.vehicle.flight.reference`);
5. the controller step (observer (19), QP of section 3, eq. (3)), the SOLVER failsafe when no
   plan is left — or, while an identification item steps, its thrust steps around hover
   (:mod:`autopilot.core.vehicle.excitation`) with the observer told what was applied; then the
   DISTURBANCE failsafe when the thrust sits on a limit losing ground, whoever set it;
6. the thrust: the step's u(k) (16), the manoeuvre's, or :func:`safe_thrust` when the
   controller does not fly or is degraded, with the observer told what was applied, and its
   actuator command by eq. (3), computed once (:meth:`ThrustMap.actuate`); a controller of the
   vertical plane (the envelope MPC, which the set-point's speed is passed to) adds the
   propeller's set-point and the sternplanes' angle, and with any other thrust brings them to
   rest (set-point 0, centre) from the last ones sent at most at their rates (:func:`resting`);
7. the run-log row.

Nothing here reads a clock, a socket or a file: time is the board's ``time_boot_ms``, state is
:class:`LoopState` (frozen) and what the caller must do comes back as :class:`Effects`: the
command to send, what to announce, the row to log. What the board reported comes in as a
:class:`~autopilot.core.vehicle.board.BoardSample` (:mod:`autopilot.core.vehicle.board`).
The service's wall-clock checks decide the same way, with the same safe thrust for the same
state (:mod:`autopilot.core.vehicle.watch`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from autopilot.config.failsafe import FailsafeParams
from autopilot.core.control.controller import StepResult
from autopilot.core.control.thrusters import STOP, ActuatorCommand, PlaneCommand, ThrustMap
from autopilot.core.vehicle import ascent as asc
from autopilot.core.vehicle import excitation as ex
from autopilot.core.vehicle import flight as fl
from autopilot.core.vehicle import predive
from autopilot.core.vehicle import supervisor as sv
from autopilot.core.vehicle import surface as sf
from autopilot.core.vehicle.board import BoardSample, slow_board
from autopilot.core.vehicle.events import Event, Ready, Say, Severity
from autopilot.core.vehicle.failsafe import (
    DisturbanceWatch,
    Fault,
    action_for,
    impossible_depth,
    sensor_problem,
)
from autopilot.core.vehicle.flight import Flight
from autopilot.core.vehicle.mission import Progress, Setpoint
from autopilot.core.vehicle.modes import Decision, Mode
from autopilot.core.vehicle.params import Resolved
from autopilot.core.vehicle.sensing import Repeats, depth_from_pressure
from autopilot.runlog import Sample

Vector = NDArray[np.float64]

NO_THRUST = (0.0, 0.0)


class SampleController(Protocol):
    """What the control sample needs of a controller: the MPC, or the PID baseline."""

    thrust_map: ThrustMap

    def start(self, y0: Vector, u0_n: Vector | None = None) -> Any: ...

    def step(
        self, state: Any, y: Vector, reference: Vector, speed_m_s: float = 0.0
    ) -> tuple[StepResult, Any]: ...

    def resting(self, state: Any, last: PlaneCommand) -> PlaneCommand | None: ...

    def applied(
        self, state: Any, u_n: Vector, y: Vector, plane: PlaneCommand | None = None
    ) -> Any: ...

    def handover(self, state: Any) -> Any: ...

    def heave_rate(self, state: Any) -> float: ...

    def surge(self, state: Any) -> float: ...

    def predicted(self, state: Any) -> tuple[float, float]: ...


@dataclass(frozen=True)
class Context:
    """What a sample is computed with: the controller in force and the settings around it
    (:func:`autopilot.core.vehicle.assembly.assemble` builds it from a config)."""

    controller: SampleController
    resolved: Resolved
    """The tuning, limits (17)–(18) and failsafe settings in force (the parameters)."""
    surface: sf.SurfaceSettings
    plausible_depth_m: float
    """A measured depth beyond this (plus a metre of slack) is impossible: a sensor fault."""
    label: str
    """Names the controller in the run log's ``tuning`` column."""
    geometry: ex.Geometry
    """How the identification steps split onto the thrusters (the lever arms of Table 1)."""
    sample_time_s: float
    """h: the controller's sample time, which the board must keep up with."""
    plane: bool = False
    """The controller commands the propeller and the sternplanes too (the envelope MPC): the
    run log carries their commands."""


@dataclass(frozen=True)
class LoopState:
    """Everything the loop carries from one sample to the next."""

    flight: Flight = field(default_factory=Flight)
    surface: sf.SurfaceRef = field(default_factory=sf.SurfaceRef)
    ctrl: Any = None
    """The controller's own state; None until the first good estimate."""
    u_n: tuple[float, float] = NO_THRUST
    """The thrust commanded at the last sample (front, rear), N."""
    stale: bool = False
    """The observer missed samples (bad data): restart it when data is good again."""
    saturation: DisturbanceWatch = field(default_factory=DisturbanceWatch)
    pressure_repeats: Repeats = field(default_factory=Repeats)
    attitude_repeats: Repeats = field(default_factory=Repeats)
    t_ms: int | None = None
    """Board time of the last control sample."""
    depth_m: float = math.nan
    """The last measured depth."""
    pitch_rad: float = 0.0
    pitch_rate_rad_s: float = 0.0
    heave_m_s: float = 0.0
    """The controller's estimate of the heave rate, for telemetry."""
    surge_m_s: float = 0.0
    """The estimate of the forward (surge) speed through the water, m/s, for the run log and
    VFR_HUD: the controller's own (the envelope MPC's û, from its propeller and surge model), 0.0
    for a controller that only hovers. It is not a measurement."""
    samples: int = 0
    """Control samples that ran the controller or its safe command (the service's count)."""
    manoeuvre: ex.Manoeuvre | None = None
    """The identification item being flown (None outside one)."""
    watches: sv.Watches = field(default_factory=sv.Watches)
    """The dive supervisor's timers and findings (:mod:`autopilot.core.vehicle.supervisor`)."""
    rpm_cmd: tuple[float, float] = NO_THRUST
    """The speeds commanded at the last sample, which the ESCs' reports are judged against."""
    propeller_setpoint: float = 0.0
    """The propeller's set-point commanded at the last sample (0: stopped, or none)."""
    sternplane_deg: float = 0.0
    """The sternplanes' angle commanded at the last sample (0: centre, or none)."""
    check: predive.ThrusterCheck | None = None
    """The pre-dive thruster check: under way, or its result (None: never run)."""


@dataclass(frozen=True)
class Effects:
    """What the caller does with a sample: send ``command`` (None: nothing to send), announce
    ``events``, log ``row``."""

    command: ActuatorCommand | None
    events: tuple[Event, ...] = ()
    row: Sample | None = None


@dataclass(frozen=True)
class Measured:
    """A sample's depth and its sensor checks (step 2)."""

    depth_m: float
    pressure_repeats: Repeats
    attitude_repeats: Repeats
    problem: str | None
    impossible: str | None = None
    """Why the depth cannot be a measurement, when that is all that is wrong with the sample: a
    glitch if it jumped there from a good depth (:func:`~autopilot.core.vehicle.supervisor.glitch`),
    else the sensor failsafe's reason."""


@dataclass(frozen=True)
class Flown:
    """What steps 3 to 6 decided on good data."""

    flight: Flight
    ctrl: Any
    u_n: tuple[float, float]
    reference: Setpoint | None
    result: StepResult | None
    saturation: DisturbanceWatch
    manoeuvre: ex.Manoeuvre | None
    events: tuple[Event, ...]
    plane: PlaneCommand | None = None
    """The propeller's and sternplanes' commands: the step's, or on their way to rest
    (:func:`resting`); None for a controller that only hovers."""


def start(flight: Flight, settings: sf.SurfaceSettings, stored_hpa: float | None) -> LoopState:
    """The state a loop starts from; ``stored_hpa`` is a surface calibration kept from before."""
    return LoopState(flight=flight, surface=sf.initial(settings, stored_hpa))


def safe_thrust(
    ctx: Context, flight: Flight, failed: frozenset[int], u_prev: tuple[float, float]
) -> tuple[float, float]:
    """The one safe command: SURFACE while armed flies the emergency ascent's step (gentle:
    u_min (17) at the rate limit, the positively buoyant vehicle rising with its thrusters
    turning; then reverse thrust; :mod:`autopilot.core.vehicle.ascent`), a failed thruster
    stopped; otherwise the thrusters stop."""
    if flight.armed and flight.mode is Mode.SURFACE:
        r = ctx.resolved
        return asc.thrust(flight.ascent, r.limits, r.failsafe, u_prev, failed)
    return NO_THRUST


def resting(ctx: Context, flight: Flight, st: LoopState, ctrl: Any) -> PlaneCommand | None:
    """The propeller's and sternplanes' command of a sample that applies a thrust of its own
    (the safe command, an identification step, no set-point): armed, the last ones sent, one
    sample nearer rest at most at their rates (the controller's
    :meth:`~SampleController.resting`); disarmed, stopped and centred at once, as the thrusters
    stop; None for a controller that only hovers."""
    if not flight.armed:
        return None
    last = PlaneCommand(st.propeller_setpoint, st.sternplane_deg)
    return ctx.controller.resting(ctrl, last)


def safe_command(
    ctx: Context, flight: Flight, st: LoopState, ctrl: Any, failed: frozenset[int]
) -> ActuatorCommand:
    """The command of a sample with no controller step: the safe thrust (:func:`safe_thrust`)
    and the propeller and sternplanes on their way to rest (:func:`resting`)."""
    thrust = safe_thrust(ctx, flight, failed, st.u_n)
    return actuate(ctx, flight, thrust, resting(ctx, flight, st, ctrl))


def actuate(
    ctx: Context, flight: Flight, u: tuple[float, float], plane: PlaneCommand | None = None
) -> ActuatorCommand:
    """The sample's command for thrust ``u``: eq. (3), once; the drop-weight released once the
    ascent has come to it; ``plane``, the propeller's and sternplanes' (default: stopped and
    centred)."""
    drop = flight.armed and flight.mode is Mode.SURFACE and flight.ascent.drop_weight
    return ctx.controller.thrust_map.actuate(u, drop, plane)


def record(
    ctx: Context, flight: Flight, findings: sv.Findings, depth_m: float
) -> tuple[Flight, tuple[Event, ...]]:
    """Each of the supervisor's findings recorded (:func:`apply_fault`)."""
    events: list[Event] = []
    for fault, reason in findings:
        flight, said = apply_fault(ctx, flight, fault, reason, depth_m)
        events += said
    return flight, tuple(events)


def apply_fault(
    ctx: Context, flight: Flight, which: Fault, reason: str | None, depth_m: float
) -> tuple[Flight, tuple[Event, ...]]:
    fs = ctx.resolved.failsafe
    return fl.fault(
        flight, which, reason, action_for(which, fs), fl.holdable(depth_m, fs.max_depth_m)
    )


def measure(
    ctx: Context, st: LoopState, bs: BoardSample, surface_hpa: float, fs: FailsafeParams
) -> Measured:
    """Step 2: depth from pressure, and the sensor checks."""
    settings = ctx.surface
    depth = depth_from_pressure(
        bs.press_hpa, surface_hpa, settings.rho_kg_m3, settings.gravity_m_s2
    )
    age_s = (bs.t_ms - bs.attitude_ms) / 1000.0 if bs.attitude_ms is not None else math.inf
    pressure_repeats = st.pressure_repeats.observe((bs.press_hpa,), bs.t_ms)
    attitude_repeats = st.attitude_repeats
    if bs.attitude_ms is not None:
        attitude_repeats = attitude_repeats.observe(
            (bs.pitch_rad, bs.pitch_rate_rad_s), bs.attitude_ms
        )
    impossible = impossible_depth(depth, ctx.plausible_depth_m) if math.isfinite(depth) else None
    problem = sensor_problem(
        0.0 if impossible else depth,
        bs.pitch_rad,
        abs(age_s),
        fs.sensor_timeout_s,
        ctx.plausible_depth_m,
    ) or slow_board(bs, ctx.sample_time_s)
    if problem is None and fs.stuck_timeout_s > 0.0:
        problem = pressure_repeats.stuck("pressure", bs.t_ms, fs.stuck_timeout_s) or (
            attitude_repeats.stuck("attitude", bs.t_ms, fs.stuck_timeout_s)
        )
    return Measured(
        depth, pressure_repeats, attitude_repeats, problem, None if problem else impossible
    )


def log_row(
    ctx: Context,
    bs: BoardSample,
    flight: Flight,
    depth_m: float,
    reference: Setpoint | None,
    command: ActuatorCommand,
    result: StepResult | None,
    status: str,
    u_prev: tuple[float, float] | None = None,
    surge_m_s: float = 0.0,
) -> Sample:
    """Step 7: the run-log row; ``du`` is the plan's, or with ``u_prev`` the change that was
    applied."""
    u, rpm = command.thrust_n, command.rpm
    du: tuple[float, float] | Vector
    if result is not None:
        du = result.du_n
    elif u_prev is not None:
        du = (u[0] - u_prev[0], u[1] - u_prev[1])
    else:
        du = NO_THRUST
    plan = result.plan if result is not None else None
    return Sample(
        t_s=bs.time_s,
        depth_m=depth_m,
        pitch_rad=bs.pitch_rad,
        pitch_rate_rad_s=bs.pitch_rate_rad_s,
        depth_ref_m=reference.depth_m if reference is not None else math.nan,
        pitch_ref_rad=reference.pitch_rad if reference is not None else math.nan,
        u_front_n=u[0],
        u_rear_n=u[1],
        du_front_n=float(du[0]),
        du_rear_n=float(du[1]),
        rpm_front=rpm[0],
        rpm_rear=rpm[1],
        solve_us=plan.solve_time_s * 1e6 if plan is not None else math.nan,
        solver_status=plan.status if plan is not None else status,
        mission_seq=reference.seq if reference is not None else -1,
        iterations=plan.iterations if plan is not None else 0,
        mode=flight.mode.name if flight.armed else "DISARMED",
        true_depth_m=bs.true_depth_m,
        true_pitch_rad=bs.true_pitch_rad,
        buoyancy_surplus_n=bs.buoyancy_surplus_n,
        tuning=ctx.label,
        esc_rpm_front=bs.esc_rpm[0],
        esc_rpm_rear=bs.esc_rpm[1],
        speed_ref_m_s=reference.speed_m_s if reference is not None else math.nan,
        surge_m_s=surge_m_s,
        fin_angle_rad=math.radians(command.sternplane_deg) if ctx.plane else math.nan,
        propeller_thrust_n=command.propeller_thrust_n if ctx.plane else math.nan,
    )


def _saturated(
    ctx: Context,
    watch: DisturbanceWatch,
    t_s: float,
    u: tuple[float, float],
    reference: Setpoint,
    depth_m: float,
) -> tuple[DisturbanceWatch, str | None]:
    """The DISTURBANCE failsafe's test (:class:`DisturbanceWatch`): the heave force on a limit,
    judged on the low-passed thrust, while the depth error is not shrinking."""
    # DisturbanceWatch updates itself: work on a copy, so the state passed in stays as it was.
    watch = DisturbanceWatch(replace(watch.watch), watch.filtered_n, watch.last_t_s)
    r = ctx.resolved
    losing = watch.update(
        t_s,
        u,
        depth_m - reference.depth_m,
        reference.band_m,
        r.limits,
        r.failsafe.saturation_timeout_s,
        reference.depth_m,
    )
    return watch, losing


def pair(values: Vector) -> tuple[float, float]:
    return (float(values[0]), float(values[1]))


def _stepped(
    ctx: Context, st: LoopState, progress: Progress, reference: Setpoint, t_s: float, depth: float
) -> tuple[tuple[float, float] | None, ex.Manoeuvre | None]:
    """The identification item's stepped thrust, or None where the MPC flies."""
    if reference.excite is None or progress.stepping_since_s is None:
        return None, st.manoeuvre if reference.excite is not None else None
    return ex.command(
        st.manoeuvre,
        reference.excite,
        reference.seq,
        progress.stepping_since_s,
        t_s,
        depth - reference.depth_m,
        reference.band_m,
        st.u_n,
        ctx.resolved.limits,
        ctx.geometry,
    )


def _fly(
    ctx: Context,
    st: LoopState,
    flight: Flight,
    ctrl: Any,
    y: Vector,
    t_s: float,
    failed: frozenset[int],
    idle_n: tuple[float, float] = NO_THRUST,
) -> Flown:
    """Steps 3 to 6 of the module docstring, on good data; ``idle_n`` is the thrust disarmed
    (the thruster check's, else none)."""
    controller, fs, depth = ctx.controller, ctx.resolved.failsafe, float(y[0])
    events: list[Event] = []
    too_deep = f"depth {depth:.2f} m below the {fs.max_depth_m:.2f} m limit"
    flight, said = apply_fault(
        ctx, flight, Fault.DEPTH, too_deep if depth > fs.max_depth_m else None, depth
    )
    events += said
    flight, reference, said = fl.reference(flight, depth, t_s)
    events += said
    result: StepResult | None = None
    saturation = st.saturation
    if reference is None:
        u = safe_thrust(ctx, flight, failed, st.u_n) if flight.armed else idle_n
        plane = resting(ctx, flight, st, ctrl)
        ctrl = controller.applied(ctrl, np.array(u), y, plane)
        return Flown(flight, ctrl, u, None, None, saturation, None, tuple(events), plane)
    progress = flight.progress
    stepped, manoeuvre = _stepped(ctx, st, progress, reference, t_s, depth)
    if stepped is not None:
        u = stepped
        plane = resting(ctx, flight, st, ctrl)
        ctrl = controller.applied(ctrl, np.array(u), y, plane)
    else:
        target = np.array([reference.depth_m, reference.pitch_rad])
        result, ctrl = controller.step(ctrl, y, target, reference.speed_m_s)
        u, plane = pair(result.u_n), result.plane
        solver = f"QP {result.plan.status}, no plan left" if result.degraded else None
        flight, said = apply_fault(ctx, flight, Fault.SOLVER, solver, depth)
        events += said
        if reference.excite is not None and progress.stepping_since_s is None:
            manoeuvre = ex.settling(manoeuvre, reference.seq, progress.inside_since_s, t_s, u)
    saturation, losing = _saturated(ctx, saturation, t_s, u, reference, depth)
    flight, said = apply_fault(ctx, flight, Fault.DISTURBANCE, losing, depth)
    events += said
    if result is not None and result.degraded:  # already slewing toward (17): the safe one
        u = safe_thrust(ctx, flight, failed, st.u_n)
        plane = resting(ctx, flight, st, ctrl)
        ctrl = controller.applied(ctrl, np.array(u), y, plane)
    return Flown(flight, ctrl, u, reference, result, saturation, manoeuvre, tuple(events), plane)


def _supervise(
    ctx: Context,
    st: LoopState,
    bs: BoardSample,
    flight: Flight,
    watches: sv.Watches,
    innovation_m: float,
    depth_m: float,
) -> tuple[Flight, sv.Watches, tuple[Event, ...]]:
    """The supervisor's checks on good data: the estimate, the envelope, the thrusters."""
    fs, t_s = ctx.resolved.failsafe, bs.time_s
    events: list[Event] = []
    watches, found = sv.estimate(fs, watches, innovation_m, t_s)
    flight, said = record(ctx, flight, found, depth_m)
    events += said
    watches, found = sv.envelope(fs, watches, flight, bs, st.heave_m_s, t_s)
    flight, said = record(ctx, flight, found, depth_m)
    events += said
    watches, found = sv.thrusters(fs, watches, st.rpm_cmd, bs.esc_rpm, t_s)
    flight, said = record(ctx, flight, found, depth_m)
    events += said
    return flight, watches, tuple(events)


def _thruster_check(
    ctx: Context,
    check: predive.ThrusterCheck | None,
    flight: Flight,
    bs: BoardSample,
    watches: sv.Watches,
) -> tuple[predive.ThrusterCheck | None, sv.Watches, tuple[float, float], tuple[Event, ...]]:
    """The thruster check's sample, when one is under way (disarmed): its thrust."""
    if check is None or check.result is not None or flight.armed:
        return check, watches, NO_THRUST, ()
    check, watches, said = predive.advance(check, bs.time_s, bs.esc_rpm, watches)
    if check.result is not None:
        return check, watches, NO_THRUST, said
    rpm = predive.check_rpm(check, bs.time_s)
    thrust_map = ctx.controller.thrust_map
    return (
        check,
        watches,
        (thrust_map.thrust_scalar(rpm[0]), thrust_map.thrust_scalar(rpm[1])),
        said,
    )


def _status(flight: Flight, stepped: bool) -> str:
    """The run log's status of a sample no plan flew: the manoeuvre, the ascent's step, idle."""
    if stepped:
        return "excitation"
    if flight.armed and flight.mode is Mode.SURFACE:
        return asc.STEP_NAMES[flight.ascent.step]
    return "idle"


def _glitch(
    fs: FailsafeParams, watches: sv.Watches, m: Measured
) -> tuple[sv.Watches, bool, str | None, tuple[Say, ...]]:
    """The glitch check of a sample with no other problem: whether its depth is rejected as a
    glitch, the sensor failsafe's reason (a run of them, or an impossible depth that jumped from
    no good one), and the report of it."""
    watches_after, glitched, problem = sv.glitch(fs, watches, m.depth_m)
    if m.impossible is not None and not glitched:
        return watches, False, m.impossible, ()
    report = sv.glitch_report(watches, watches_after, m.depth_m)
    said = (Say(Severity.WARNING, report),) if report is not None else ()
    return watches_after, glitched, problem, said


def control_sample(ctx: Context, st: LoopState, bs: BoardSample) -> tuple[LoopState, Effects]:
    """One control sample; see the module docstring for what it does, in order."""
    surface, said = sf.observe(ctx.surface, st.surface, bs.press_hpa)
    if surface.hpa is None:
        return replace(st, surface=surface, t_ms=bs.t_ms), Effects(STOP, said)
    events: list[Event] = list(said)
    fs = ctx.resolved.failsafe
    t_s = bs.time_s
    m = measure(ctx, st, bs, surface.hpa, fs)
    controller = ctx.controller
    ctrl = st.ctrl
    watches = st.watches if st.flight.armed else sv.disarmed(st.watches)
    watches, found = sv.health(fs, watches, bs, t_s)
    flight, said = record(ctx, st.flight, found, m.depth_m)
    events += said
    if ctrl is None:
        if m.problem is not None:
            waiting = LoopState(
                flight=flight,
                surface=surface,
                u_n=st.u_n,
                stale=st.stale,
                saturation=st.saturation,
                pressure_repeats=m.pressure_repeats,
                attitude_repeats=m.attitude_repeats,
                t_ms=bs.t_ms,
                depth_m=m.depth_m,
                pitch_rad=bs.pitch_rad,
                pitch_rate_rad_s=bs.pitch_rate_rad_s,
                heave_m_s=st.heave_m_s,
                surge_m_s=st.surge_m_s,
                samples=st.samples,
                manoeuvre=st.manoeuvre,
                watches=watches,
                rpm_cmd=NO_THRUST,
            )
            return waiting, Effects(STOP, tuple(events))
        ctrl = controller.start(np.array((m.depth_m, bs.pitch_rad)))
        events.append(Ready())
    problem, glitched = m.problem, False
    if problem is None:
        watches, glitched, problem, said = _glitch(fs, watches, m)
        events += said
    flight, said = apply_fault(ctx, flight, Fault.SENSOR, problem, m.depth_m)
    events += said
    if problem is not None:
        # No MPC and no observer update on bad data; restart the observer when it is back.
        command = safe_command(ctx, flight, st, ctrl, watches.failed)
        row = log_row(
            ctx, bs, flight, m.depth_m, None, command, None, "sensor_fault", None, st.surge_m_s
        )
        faulty = LoopState(
            flight=flight,
            surface=surface,
            ctrl=ctrl,
            u_n=command.thrust_n,
            stale=True,
            saturation=st.saturation,
            pressure_repeats=m.pressure_repeats,
            attitude_repeats=m.attitude_repeats,
            t_ms=bs.t_ms,
            depth_m=m.depth_m,
            pitch_rad=bs.pitch_rad,
            pitch_rate_rad_s=bs.pitch_rate_rad_s,
            heave_m_s=st.heave_m_s,
            surge_m_s=st.surge_m_s,
            samples=st.samples + 1,
            manoeuvre=st.manoeuvre,
            watches=sv.restarted(watches),
            rpm_cmd=command.rpm,
            propeller_setpoint=command.propeller_setpoint,
            sternplane_deg=command.sternplane_deg,
        )
        return faulty, Effects(command, tuple(events), row)
    predicted = controller.predicted(ctrl)
    depth = predicted[0] if glitched else m.depth_m  # a glitch: the prediction stands in
    y = np.array((depth, bs.pitch_rad))
    if st.stale:
        ctrl = controller.start(y, np.array(st.u_n))
        watches = sv.restarted(watches)
    innovation = m.depth_m - predicted[0] if not (glitched or st.stale) else math.nan
    flight, watches, said = _supervise(ctx, st, bs, flight, watches, innovation, depth)
    events += said
    check, watches, idle, said = _thruster_check(ctx, st.check, flight, bs, watches)
    events += said
    flown = _fly(ctx, st, flight, ctrl, y, t_s, watches.failed, idle)
    events += flown.events
    flight = flown.flight
    if flight.armed and flight.mode is Mode.SURFACE:
        ascent, said = asc.progress(flight.ascent, t_s, depth, fs)
        flight = replace(flight, ascent=ascent)
        events += said
    command = actuate(ctx, flight, flown.u_n, flown.plane)
    # No plan: the identification's step (whose change is logged as applied), or no set-point.
    stepped = flown.reference is not None and flown.result is None
    row = log_row(
        ctx,
        bs,
        flight,
        m.depth_m,
        flown.reference,
        command,
        flown.result,
        _status(flight, stepped),
        st.u_n if stepped else None,
        controller.surge(ctrl),  # û(k), the speed this sample's model was scheduled on
    )
    done = LoopState(
        flight=flight,
        surface=surface,
        ctrl=flown.ctrl,
        u_n=command.thrust_n,
        stale=False,
        saturation=flown.saturation,
        pressure_repeats=m.pressure_repeats,
        attitude_repeats=m.attitude_repeats,
        t_ms=bs.t_ms,
        depth_m=m.depth_m,
        pitch_rad=bs.pitch_rad,
        pitch_rate_rad_s=bs.pitch_rate_rad_s,
        heave_m_s=controller.heave_rate(flown.ctrl),
        surge_m_s=controller.surge(ctrl),
        samples=st.samples + 1,
        manoeuvre=flown.manoeuvre,
        watches=watches,
        rpm_cmd=command.rpm,
        check=check,
        propeller_setpoint=command.propeller_setpoint,
        sternplane_deg=command.sternplane_deg,
    )
    return done, Effects(command, tuple(events), row)


def prearm(ctx: Context, st: LoopState, latched: bool = True) -> tuple[str, ...]:
    """What the pre-arm checks find now (:mod:`autopilot.core.vehicle.predive`)."""
    fs = ctx.resolved.failsafe
    return predive.problems(fs, st.flight, st.watches, st.depth_m, st.check, latched)


def start_check(ctx: Context, st: LoopState) -> tuple[LoopState, Decision]:
    """MAV_CMD_DO_MOTOR_TEST: the pre-dive thruster check, from the next sample."""
    if st.check is not None and st.check.result is None:
        return st, Decision(False, "thruster check already running", temporary=True)
    refusal = not_ready(st) or predive.refusal_to_check(
        st.flight, st.depth_m, ctx.resolved.failsafe
    )
    if refusal is not None:
        return st, Decision(False, refusal, temporary=True)
    return replace(st, check=predive.ThrusterCheck()), Decision(True, "thruster check started")


def not_ready(st: LoopState) -> str | None:
    """Why the vehicle cannot be armed yet, or None."""
    if st.surface.hpa is None:
        return "surface pressure not calibrated yet"
    if st.ctrl is None:
        return "no depth data from the board"
    return None
