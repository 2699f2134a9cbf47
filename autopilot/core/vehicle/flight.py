"""The vehicle's operating state and every change an operator or a fault makes to it (pure).

:class:`Flight` is frozen: armed or not, the mode (:mod:`autopilot.core.vehicle.modes`), the held
depth, the mission being flown (:mod:`autopilot.core.vehicle.mission`) and the latched failsafes
(:class:`Failsafes`). Each transition below takes a Flight and the facts it needs (the depth now,
the maximum depth) and returns the new Flight, the answer to the request
(:class:`~autopilot.core.vehicle.modes.Decision`) and the :mod:`events
<autopilot.core.vehicle.events>` to announce. The service applies them to ground-station requests;
the control sample applies :func:`fault` and :func:`advance`; the offline loop starts from
:func:`flying`.

Faults latch (stay latched after their cause has gone) until an operator clears them with a
mode change to STANDBY while disarmed; :meth:`Failsafes.clear` refuses while a cause is still
present. Presence of the faults that only exist while controlling (solver, disturbance, lost
ground station) ends when the vehicle is disarmed, so a clear right after DISARM succeeds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from enum import Enum

from autopilot.core.vehicle import ascent as asc
from autopilot.core.vehicle import mission as msn
from autopilot.core.vehicle.ascent import Ascent
from autopilot.core.vehicle.events import CurrentItemChanged, Event, ItemReached, Say, Severity
from autopilot.core.vehicle.failsafe import SEVERE, Action, Fault
from autopilot.core.vehicle.mission import Progress, Setpoint
from autopilot.core.vehicle.mission import advance as advance_progress
from autopilot.core.vehicle.mission import target as mission_target
from autopilot.core.vehicle.modes import Decision, Mode, can_arm, can_enter

WHILE_ARMED = frozenset(
    {Fault.SOLVER, Fault.DISTURBANCE, Fault.GCS, Fault.ENVELOPE, Fault.ESTIMATOR}
)
"""Faults that can only be present while the vehicle is armed and controlling."""


class MissionState(Enum):
    """Where the mission stands, as MISSION_CURRENT reports it (MAVLink's MISSION_STATE names)."""

    NO_MISSION = "no_mission"
    NOT_STARTED = "not_started"
    ACTIVE = "active"
    PAUSED = "paused"
    COMPLETE = "complete"


@dataclass(frozen=True)
class Failsafes:
    """Latched faults with the reasons they latched, and the faults present now."""

    latched: tuple[tuple[Fault, str], ...] = ()
    present: frozenset[Fault] = frozenset()

    def observe(self, fault: Fault, reason: str | None) -> tuple[Failsafes, str | None]:
        """Record whether ``fault`` is present; the reason comes back when it newly latches."""
        if reason is None:
            if fault not in self.present:
                return self, None
            return replace(self, present=self.present - {fault}), None
        present = self.present | {fault}
        if self.is_latched(fault):
            return (self if present == self.present else replace(self, present=present)), None
        return Failsafes((*self.latched, (fault, reason)), present), reason

    def is_latched(self, fault: Fault) -> bool:
        return any(f is fault for f, _ in self.latched)

    def clear(self) -> tuple[Failsafes, bool, str]:
        """Operator request to clear; refused while any latched cause is still present."""
        still = [f.value for f, _ in self.latched if f in self.present]
        if still:
            return self, False, "cannot clear: still present: " + ", ".join(still)
        cleared = ", ".join(f.value for f, _ in self.latched) or "none"
        return replace(self, latched=()), True, f"failsafes cleared: {cleared}"

    @property
    def active(self) -> str | None:
        return ", ".join(f.value for f, _ in self.latched) if self.latched else None

    @property
    def severe(self) -> bool:
        return any(f in SEVERE for f, _ in self.latched)


@dataclass(frozen=True)
class SpeedCommand:
    """A speed set by MAV_CMD_DO_CHANGE_SPEED as a command: it holds while the vehicle stays in
    ``mode`` and, in AUTO, until the mission passes its next speed change (the set-points after
    the speed change ``speed_seq`` it overrode), as ArduSub's does until the mode changes or the
    mission sets another."""

    speed_m_s: float
    mode: Mode
    speed_seq: int = -1


@dataclass(frozen=True)
class Flight:
    """What the vehicle is doing: see the module docstring."""

    armed: bool = False
    mode: Mode = Mode.STANDBY
    hold_depth_m: float = 0.0
    plan: tuple[Setpoint, ...] = ()
    """The stored mission's flown set-points (the home item left out)."""
    progress: Progress = field(default_factory=Progress)
    running: bool = False
    """AUTO is flying the plan (False once a mission is replaced, a failsafe acts, or disarmed)."""
    failsafes: Failsafes = field(default_factory=Failsafes)
    ascent: Ascent = field(default_factory=Ascent)
    """The emergency ascent, while in SURFACE (:mod:`autopilot.core.vehicle.ascent`)."""
    speed_command: SpeedCommand | None = None
    """The speed a ground station commanded in flight (None: the mission's, or hover)."""


@dataclass(frozen=True)
class Outcome:
    """The result of an operator request: the new state, the answer and what to announce."""

    flight: Flight
    decision: Decision
    events: tuple[Event, ...] = ()


def flying(plan: tuple[Setpoint, ...]) -> Flight:
    """Armed in AUTO on ``plan`` from its first set-point: where an offline run starts."""
    return Flight(armed=True, mode=Mode.AUTO, plan=plan, running=True)


def holdable(depth_m: float, max_depth_m: float) -> float:
    """A depth that DEPTH_HOLD can be told to hold: the measured one, within 0…max."""
    return min(max(depth_m, 0.0), max_depth_m) if math.isfinite(depth_m) else 0.0


def arm(
    flight: Flight,
    on: bool,
    *,
    force: bool,
    not_ready: str | None,
    prearm: tuple[str, ...] = (),
) -> Outcome:
    """MAV_CMD_COMPONENT_ARM_DISARM. ``not_ready`` says why arming must wait, or None;
    ``prearm`` what the pre-arm checks found (:mod:`autopilot.core.vehicle.predive`), which a
    forced arm passes."""
    if not on:
        failsafes = flight.failsafes
        for fault in WHILE_ARMED:
            failsafes, _ = failsafes.observe(fault, None)
        disarmed = replace(
            flight, armed=False, mode=Mode.STANDBY, running=False, failsafes=failsafes
        )
        said = (Say(Severity.NOTICE, "disarmed"),) if flight.armed else ()
        return Outcome(disarmed, Decision(True, "disarmed"), said)
    if flight.armed:
        return Outcome(flight, Decision(True, "already armed"))
    decision = can_arm(
        not_ready is None, not_ready or "", None if force else flight.failsafes.active
    )
    if not decision.accepted:
        return Outcome(flight, decision)
    if prearm and not force:
        return Outcome(flight, Decision(False, f"PreArm: {prearm[0]}"))
    words = "armed (forced past: " + "; ".join(prearm) + ")" if force and prearm else "armed"
    severity = Severity.WARNING if force and prearm else Severity.NOTICE
    return Outcome(replace(flight, armed=True), decision, (Say(severity, words),))


def set_mode(flight: Flight, custom_mode: int, depth_now_m: float) -> Outcome:
    """A mode change (DO_SET_MODE, SET_MODE); STANDBY while disarmed clears the failsafes."""
    try:
        mode = Mode(custom_mode)
    except ValueError:
        return Outcome(flight, Decision(False, f"unknown mode {custom_mode}"))
    events: tuple[Event, ...] = ()
    if mode is Mode.STANDBY and not flight.armed and flight.failsafes.active is not None:
        failsafes, cleared, words = flight.failsafes.clear()
        events = (Say(Severity.NOTICE, words),)
        if not cleared:
            return Outcome(flight, Decision(False, words), events)
        flight = replace(flight, failsafes=failsafes)
    decision = can_enter(mode, bool(flight.plan), flight.failsafes.active)
    if not decision.accepted or mode is flight.mode:
        return Outcome(flight, decision, events)
    changed = replace(flight, mode=mode)
    if mode is Mode.SURFACE:
        changed = replace(changed, ascent=asc.start(asc.GENTLE))
    if mode is Mode.DEPTH_HOLD:
        changed = replace(changed, hold_depth_m=depth_now_m)
    if mode is Mode.AUTO:
        changed = replace(changed, running=True)
    return Outcome(changed, decision, (*events, Say(Severity.INFO, f"mode {mode.shown}")))


def mission_start(flight: Flight, first: int, too_long: str | None = None) -> Outcome:
    """MAV_CMD_MISSION_START from the first flown item at or after ``first``; ``too_long``, when
    given, says why a mission cannot be flown in one dive
    (:func:`autopilot.core.vehicle.predive.mission_too_long`)."""
    if not flight.plan:
        return Outcome(
            flight, Decision(False, "mission start refused: no mission stored", temporary=True)
        )
    indices = [i for i, sp in enumerate(flight.plan) if sp.seq >= first]
    if not indices:
        return Outcome(
            flight, Decision(False, f"mission start refused: no item at or after {first}")
        )
    decision = can_enter(Mode.AUTO, True, flight.failsafes.active)
    if not decision.accepted:
        return Outcome(flight, decision)
    if too_long is not None:
        return Outcome(flight, Decision(False, too_long))
    started = replace(flight, progress=Progress(indices[0]), running=True, mode=Mode.AUTO)
    text = f"mission started at item {flight.plan[indices[0]].seq}"
    events = (Say(Severity.INFO, text), CurrentItemChanged())
    return Outcome(started, Decision(True, "mission started"), events)


def change_depth(flight: Flight, depth_m: float, max_depth_m: float) -> Outcome:
    """MAV_CMD_DO_CHANGE_ALTITUDE: the depth DEPTH_HOLD holds."""
    if not (math.isfinite(depth_m) and 0.0 <= depth_m <= max_depth_m):
        return Outcome(flight, Decision(False, f"depth {depth_m} m outside 0..{max_depth_m} m"))
    said = Say(Severity.INFO, f"hold depth {depth_m:.2f} m")
    return Outcome(replace(flight, hold_depth_m=depth_m), Decision(True, "hold depth set"), (said,))


def change_speed(
    flight: Flight, speed_type: float, speed_m_s: float, max_speed_m_s: float
) -> Outcome:
    """MAV_CMD_DO_CHANGE_SPEED as a command: the speed through the water to hold from now, in
    AUTO or DEPTH_HOLD, checked as a mission's speed change is
    (:func:`autopilot.core.vehicle.mission.check_speed`)."""
    problem = msn.check_speed(speed_type, speed_m_s, math.nan, max_speed_m_s)
    if problem is msn.Problem.HOVER_ONLY:
        return Outcome(flight, Decision(False, f"speed {speed_m_s:g} m/s: hover-only vehicle"))
    if problem is not None:
        value = speed_type if problem is msn.Problem.SPEED_TYPE else speed_m_s
        return Outcome(flight, Decision(False, f"change speed: {problem.value} {value:g}"))
    if not flight.armed or flight.mode not in (Mode.AUTO, Mode.DEPTH_HOLD):
        return Outcome(
            flight,
            Decision(False, "change speed: only armed, in AUTO or DEPTH_HOLD", temporary=True),
        )
    current = mission_target(flight.plan, flight.progress)
    chosen = msn.speed_after(speed(flight, current), speed_m_s)
    seq = current.speed_seq if current is not None and flight.mode is Mode.AUTO else -1
    said = Say(Severity.INFO, f"speed {chosen:.2f} m/s")
    changed = replace(flight, speed_command=SpeedCommand(chosen, flight.mode, seq))
    return Outcome(changed, Decision(True, "speed set"), (said,))


def speed(flight: Flight, setpoint: Setpoint | None) -> float:
    """The speed set-point flown with ``setpoint``: a commanded speed while it holds
    (:class:`SpeedCommand`), else the set-point's own (DEPTH_HOLD's: hover)."""
    command = flight.speed_command
    holds = command is not None and command.mode is flight.mode
    if command is not None and holds and flight.mode is Mode.AUTO:
        holds = setpoint is not None and setpoint.speed_seq == command.speed_seq
    if command is not None and holds:
        return command.speed_m_s
    return setpoint.speed_m_s if setpoint is not None else msn.HOVER_SPEED_M_S


def set_current(flight: Flight, seq: int) -> Outcome:
    """MAV_CMD_DO_SET_MISSION_CURRENT or MISSION_SET_CURRENT: fly from item ``seq`` next (the
    mission server broadcasts MISSION_CURRENT). A speed change's seq moves to the set-point
    after it, which flies at that speed."""
    indices = [i for i, sp in enumerate(flight.plan) if sp.seq >= seq]
    if not indices:
        return Outcome(flight, Decision(False, f"no flown mission item {seq}"))
    said = Say(Severity.INFO, f"current mission item {seq}")
    moved = replace(flight, progress=Progress(indices[0]))
    return Outcome(moved, Decision(True, "current item set"), (said,))


def replace_mission(
    flight: Flight,
    plan: tuple[Setpoint, ...],
    items: int,
    depth_now_m: float,
    max_depth_m: float = math.inf,
    margin_m: float = 0.0,
) -> Outcome:
    """A newly stored mission (of ``items`` items). AUTO gives way to DEPTH_HOLD (or STANDBY).

    A set-point whose band ends within ``margin_m`` of ``max_depth_m`` (FS_DEPTH_MARGIN of
    FS_MAX_DEPTH) is stored with a warning that says the margin left: the controller may carry
    the vehicle past a set-point by its overshoot, and the depth failsafe would end the dive."""
    changed = replace(flight, plan=plan, progress=Progress(), running=False)
    if flight.mode is Mode.AUTO:
        mode = Mode.DEPTH_HOLD if flight.armed else Mode.STANDBY
        changed = replace(changed, mode=mode, hold_depth_m=depth_now_m)
    said: tuple[Say, ...] = (Say(Severity.INFO, f"mission of {items} items stored"),)
    close = [sp for sp in plan if max_depth_m - sp.deepest_m < margin_m]
    if close:
        worst = max(close, key=lambda sp: sp.deepest_m)
        left = max_depth_m - worst.deepest_m
        said += (
            Say(
                Severity.WARNING,
                f"mission item {worst.seq} reaches {worst.deepest_m:.2f} m: {left:.2f} m left to "
                f"FS_MAX_DEPTH {max_depth_m:.2f} m, under FS_DEPTH_MARGIN {margin_m:.2f} m; an "
                "overshoot may trip the depth failsafe",
            ),
        )
    return Outcome(changed, Decision(True, "mission stored"), said)


def upload_refusal(flight: Flight) -> str | None:
    """Why a mission upload or clear must wait now, or None."""
    if (
        flight.armed
        and flight.mode is Mode.AUTO
        and flight.running
        and not flight.progress.complete
    ):
        return f"AUTO is flying the mission: switch to {Mode.DEPTH_HOLD.shown} to change it"
    return None


def mission_state(flight: Flight) -> tuple[int, MissionState]:
    """The current item's seq and the mission's state, for MISSION_CURRENT."""
    current = mission_target(flight.plan, flight.progress)
    seq = current.seq if current is not None else 0
    if not flight.plan:
        return seq, MissionState.NO_MISSION
    if flight.progress.complete:
        return seq, MissionState.COMPLETE
    if flight.running and flight.mode is Mode.AUTO:
        return seq, MissionState.ACTIVE if flight.armed else MissionState.PAUSED
    return seq, MissionState.NOT_STARTED


def fault(
    flight: Flight, which: Fault, reason: str | None, action: Action, depth_now_m: float
) -> tuple[Flight, tuple[Event, ...]]:
    """Record a fault's presence; when it newly latches, announce it and, armed, act on it."""
    failsafes, newly = flight.failsafes.observe(which, reason)
    if failsafes is flight.failsafes:
        return flight, ()
    flight = replace(flight, failsafes=failsafes)
    if newly is None:
        return flight, ()
    severity = Severity.EMERGENCY if which in SEVERE else Severity.CRITICAL
    events: tuple[Event, ...] = (Say(severity, f"FAILSAFE {which.value}: {newly}; {action.value}"),)
    if not flight.armed:
        return flight, events
    if action in (Action.SURFACE, Action.ASCENT):
        step = asc.REVERSE if action is Action.ASCENT else asc.GENTLE
        if flight.mode is Mode.SURFACE:  # already surfacing: never a step back
            step = max(step, flight.ascent.step)
            ascent = replace(flight.ascent, step=step) if step != flight.ascent.step else None
        else:
            ascent = asc.start(step)
        flight = replace(flight, mode=Mode.SURFACE, running=False)
        if ascent is not None:
            flight = replace(flight, ascent=ascent)
    elif action is Action.HOLD and flight.mode is not Mode.SURFACE:
        flight = replace(flight, mode=Mode.DEPTH_HOLD, running=False, hold_depth_m=depth_now_m)
    else:
        return flight, events
    return flight, (*events, CurrentItemChanged())


def reference(
    flight: Flight, depth_m: float, t_s: float
) -> tuple[Flight, Setpoint | None, tuple[Event, ...]]:
    """The set-point of this sample: the mission advanced to ``depth_m`` at ``t_s``, the held
    depth, or None when the controller does not fly (disarmed, STANDBY, SURFACE)."""
    if not flight.armed:
        return flight, None, ()
    if flight.mode is Mode.DEPTH_HOLD:
        held = Setpoint(-1, flight.hold_depth_m, 0.0, 0.0)
        return flight, replace(held, speed_m_s=speed(flight, None)), ()
    if flight.mode is not Mode.AUTO or not flight.running:
        return flight, None, ()
    before = flight.progress
    progress, reached = advance_progress(flight.plan, before, depth_m, t_s)
    if progress != before:
        flight = replace(flight, progress=progress)
    events: list[Event] = []
    if reached is not None:
        events.append(ItemReached(reached.seq))
        events.append(Say(Severity.INFO, f"reached item {reached.seq}: {reached.depth_m:.2f} m"))
    finished = progress.complete and not before.complete
    moved = progress.index != before.index
    current = mission_target(flight.plan, progress)
    if progress.stepping_since_s is not None and before.stepping_since_s is None and current:
        duration = current.excite.duration_s if current.excite is not None else 0.0
        said = f"item {current.seq}: settled, steps for {duration:.0f} s"
        events.append(Say(Severity.INFO, said))
    if finished:
        events.append(Say(Severity.NOTICE, "mission complete: holding depth"))
    elif moved and (nxt := mission_target(flight.plan, progress)) is not None:
        events.append(Say(Severity.INFO, f"item {nxt.seq}: {nxt.depth_m:.2f} m"))
    if finished or moved:
        events.append(CurrentItemChanged())  # the spec: sent whenever the item changes
    flown = mission_target(flight.plan, progress)
    if flown is not None and flight.speed_command is not None:
        flown = replace(flown, speed_m_s=speed(flight, flown))
    return flight, flown, tuple(events)
