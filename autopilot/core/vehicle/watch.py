"""The service's wall-clock checks, decided in the core: a silent board, a lost ground station,
a stalled loop, the logs stopped (pure).

The control path runs on board samples (:mod:`autopilot.core.vehicle.sample`); when they stop, or
when the question is about wall time (a ground station's heartbeat, the autopilot's own loop), the
service's supervision tick asks these instead, with the wall-clock finding as an argument. The
faults and the safe thrust are the control sample's own, so the board hears one command.
"""

from __future__ import annotations

from dataclasses import replace

from autopilot.core.vehicle.events import Event, Say, Severity
from autopilot.core.vehicle.failsafe import Fault, enabled
from autopilot.core.vehicle.sample import (
    Context,
    Effects,
    LoopState,
    apply_fault,
    safe_command,
)


def board_silent(
    ctx: Context, st: LoopState, silent_s: float, missing: str = "board data"
) -> tuple[LoopState, Effects]:
    """No control sample for ``silent_s`` (wall time) once controlling, because ``missing``
    stopped coming (the depth, or all board data): the SENSOR failsafe, and the safe thrust
    with the propeller and the sternplanes on their way to rest (one sample's move per call),
    which the caller sends in place of the samples that do not come."""
    flight, events = apply_fault(
        ctx, st.flight, Fault.SENSOR, f"no {missing} for {silent_s:.1f} s", st.depth_m
    )
    command = safe_command(ctx, flight, st, st.ctrl, st.watches.failed)
    after = replace(
        st,
        flight=flight,
        u_n=command.thrust_n,
        stale=True,
        propeller_setpoint=command.propeller_setpoint,
        sternplane_deg=command.sternplane_deg,
    )
    return after, Effects(command, events)


def ground_station(
    ctx: Context, st: LoopState, quiet_s: float | None
) -> tuple[LoopState, tuple[Event, ...]]:
    """The GCS failsafe: ``quiet_s`` since the last ground-station heartbeat (None: none seen)."""
    fs = ctx.resolved.failsafe
    lost = (
        st.flight.armed
        and quiet_s is not None
        and quiet_s > fs.gcs_timeout_s
        and fs.gcs_action != "disabled"
    )
    reason = f"no ground-station heartbeat for {quiet_s:.1f} s" if lost else None
    flight, events = apply_fault(ctx, st.flight, Fault.GCS, reason, st.depth_m)
    return (st if flight is st.flight else replace(st, flight=flight)), events


def loop_stalled(
    ctx: Context, st: LoopState, stalled_s: float
) -> tuple[LoopState, tuple[Event, ...]]:
    """The autopilot itself stopped for ``stalled_s`` (its event loop was blocked or starved).

    Armed, and longer than FS_SENS_TOUT, the board went unanswered that long (its ESCs may have
    timed out): the STALL failsafe latches and surfaces. Otherwise it is reported: a stall
    while disarmed controlled nothing. The stall is over when this is called, so the fault is
    not present any more and can be cleared.
    """
    said = f"autopilot stalled {stalled_s:.2f} s"
    if not st.flight.armed or stalled_s <= ctx.resolved.failsafe.sensor_timeout_s:
        return st, (Say(Severity.WARNING, said),)
    flight, events = apply_fault(ctx, st.flight, Fault.STALL, said, st.depth_m)
    failsafes, _ = flight.failsafes.observe(Fault.STALL, None)
    return replace(st, flight=replace(flight, failsafes=failsafes)), events


def logging(
    ctx: Context, st: LoopState, problem: str | None
) -> tuple[LoopState, tuple[Event, ...]]:
    """The run log or the tlog stopped (``problem``, or None: both writing): the LOGGING
    failsafe, so the vehicle never dives on unlogged (FS_LOG_ENABLE). Disabled, a stopped log is
    no fault any more: one latched before can be cleared, and the operator dives unlogged."""
    if not enabled(Fault.LOGGING, ctx.resolved.failsafe):
        failsafes, _ = st.flight.failsafes.observe(Fault.LOGGING, None)
        if failsafes is st.flight.failsafes:
            return st, ()
        return replace(st, flight=replace(st.flight, failsafes=failsafes)), ()
    reason = f"logging stopped: {problem}" if problem is not None else None
    flight, events = apply_fault(ctx, st.flight, Fault.LOGGING, reason, st.depth_m)
    return (st if flight is st.flight else replace(st, flight=flight)), events
