"""The one owner of the vehicle's state in the service: every change is a pure core function.

:class:`Vehicle` holds the :class:`~autopilot.core.vehicle.sample.LoopState` and the
:class:`~autopilot.core.vehicle.sample.Context` (the controller and parameters in force). The other
parts of the service never touch the state: the board part hands it board samples, the operator part
requests, the supervision part wall-clock findings, the parameter part a new controller at a sample
boundary; each call runs the matching function of :mod:`autopilot.core.vehicle.sample` or
:mod:`autopilot.core.vehicle.flight` and performs what comes back through the :class:`Outbox`
(thrust to the board, events to ground stations, rows to the log).
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Protocol

from autopilot.core.vehicle import flight as fl
from autopilot.core.vehicle import sample as cs
from autopilot.core.vehicle import watch
from autopilot.core.vehicle.board_sample import BoardSample
from autopilot.core.vehicle.events import Event
from autopilot.core.vehicle.failsafe import Fault
from autopilot.core.vehicle.flight import Flight, Outcome
from autopilot.core.vehicle.mission import Setpoint
from autopilot.core.vehicle.modes import Decision
from autopilot.core.vehicle.params import Resolved
from autopilot.runlog import Sample


class Outbox(Protocol):
    """Where the vehicle's effects go (the daemon wires it to the links and the logs)."""

    def thrust(self, t_ms: int, thrust_n: tuple[float, float]) -> None: ...

    def event(self, event: Event) -> None: ...

    def row(self, sample: Sample) -> None: ...


class Vehicle:
    """See the module docstring."""

    def __init__(self, context: cs.Context, state: cs.LoopState, outbox: Outbox) -> None:
        self._context = context
        self._state = state
        self._outbox = outbox

    @property
    def state(self) -> cs.LoopState:
        return self._state

    @property
    def context(self) -> cs.Context:
        return self._context

    @property
    def flight(self) -> Flight:
        return self._state.flight

    @property
    def max_depth_m(self) -> float:
        return self._context.resolved.failsafe.max_depth_m

    # ---- the control path -------------------------------------------------------------
    def sample(self, board: BoardSample) -> None:
        """One control sample; ``step_us`` in the log row is the wall time of the whole sample."""
        started = time.perf_counter()
        self._state, effects = cs.control_sample(self._context, self._state, board)
        if effects.row is not None:
            row = replace(effects.row, step_us=(time.perf_counter() - started) * 1e6)
            self._perform(effects, row)
        else:
            self._perform(effects, None)

    def board_silent(self, silent_s: float, missing: str) -> None:
        self._state, effects = watch.board_silent(self._context, self._state, silent_s, missing)
        self._perform(effects, None)

    def ground_station(self, quiet_s: float | None) -> None:
        self._state, events = watch.ground_station(self._context, self._state, quiet_s)
        self._announce(events)

    def stalled(self, stalled_s: float) -> None:
        self._state, events = watch.loop_stalled(self._context, self._state, stalled_s)
        self._announce(events)

    def install(self, controller: cs.SampleController, resolved: Resolved, label: str) -> None:
        """A new controller and parameters from the next sample on (the estimate carries over)."""
        self._context = replace(
            self._context, controller=controller, resolved=resolved, label=label
        )
        if self._state.ctrl is not None:
            self._state = replace(self._state, ctrl=controller.handover(self._state.ctrl))

    def _perform(self, effects: cs.Effects, row: Sample | None) -> None:
        if effects.thrust_n is not None:
            self._outbox.thrust(self._state.t_ms or 0, effects.thrust_n)
        self._announce(effects.events)
        if row is not None:
            self._outbox.row(row)

    def _announce(self, events: tuple[Event, ...]) -> None:
        for event in events:
            self._outbox.event(event)

    # ---- operator requests ------------------------------------------------------------
    def _request(self, outcome: Outcome) -> Decision:
        self._state = replace(self._state, flight=outcome.flight)
        self._announce(outcome.events)
        return outcome.decision

    def _depth_now(self) -> float:
        return fl.holdable(self._state.depth_m, self.max_depth_m)

    def arm(self, on: bool, force: bool = False) -> Decision:
        return self._request(
            fl.arm(self.flight, on, force=force, not_ready=cs.not_ready(self._state))
        )

    def set_mode(self, custom_mode: int) -> Decision:
        return self._request(fl.set_mode(self.flight, custom_mode, self._depth_now()))

    def mission_start(self, first: int) -> Decision:
        return self._request(fl.mission_start(self.flight, first))

    def change_depth(self, depth_m: float) -> Decision:
        return self._request(fl.change_depth(self.flight, depth_m, self.max_depth_m))

    def set_current(self, seq: int) -> Decision:
        return self._request(fl.set_current(self.flight, seq))

    def replace_mission(self, plan: tuple[Setpoint, ...], items: int) -> Decision:
        return self._request(fl.replace_mission(self.flight, plan, items, self._depth_now()))

    # ---- what the others read ---------------------------------------------------------
    def mission_state(self) -> tuple[int, fl.MissionState]:
        return fl.mission_state(self.flight)

    @property
    def controlling(self) -> bool:
        """Board data has produced a state estimate (the controller has started)."""
        return self._state.ctrl is not None

    @property
    def sensors_healthy(self) -> bool:
        return self._state.t_ms is not None and Fault.SENSOR not in self.flight.failsafes.present
