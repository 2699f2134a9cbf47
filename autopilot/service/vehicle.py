"""The one owner of the vehicle's state in the service, and of the settings in force.

:class:`Vehicle` holds the :class:`~autopilot.core.vehicle.sample.LoopState` and the
:class:`~autopilot.core.vehicle.sample.Context` (the controller and the parameters in force:
whoever needs a setting asks the vehicle). Every change is a pure function of the core: the
board link hands it board samples and gets the actuator command back
(:meth:`Vehicle.sample`), the operator part requests, the supervision part wall-clock
findings, the parameter part a new context, which is installed at a sample boundary
(:meth:`Vehicle.offer`). Rows go to the run log at once; what the core announces is queued for
the announcer (:mod:`autopilot.service.announce`), off the control path; the systemd watchdog
is pinged from the control path only.
"""

from __future__ import annotations

import asyncio
import time
from dataclasses import replace

from autopilot.core.control.thrusters import ActuatorCommand
from autopilot.core.vehicle import flight as fl
from autopilot.core.vehicle import predive, watch
from autopilot.core.vehicle import sample as cs
from autopilot.core.vehicle.board import BoardSample
from autopilot.core.vehicle.events import Event
from autopilot.core.vehicle.failsafe import Fault
from autopilot.core.vehicle.flight import Flight, Outcome
from autopilot.core.vehicle.mission import Setpoint
from autopilot.core.vehicle.modes import Decision
from autopilot.core.vehicle.params import Resolved
from autopilot.service.logs import FlightLogs
from autopilot.service.sdnotify import Notifier, WatchdogPolicy

SAMPLES_FLOWING_S = 0.5
"""Board samples this recent mean a new context waits for the next sample boundary."""


class Vehicle:
    """See the module docstring."""

    def __init__(
        self,
        context: cs.Context,
        state: cs.LoopState,
        logs: FlightLogs,
        notifier: Notifier,
        watchdog: WatchdogPolicy,
    ) -> None:
        self._context = context
        self._state = state
        self._logs = logs
        self._notifier = notifier
        self._watchdog = watchdog
        self._pending: tuple[cs.Context, asyncio.Future[None]] | None = None
        self.events: asyncio.Queue[Event] = asyncio.Queue()
        """What the core announced, in order, for the announcer."""
        self.last_sample_wall = -float("inf")
        """Wall time (monotonic) of the last control sample."""

    @property
    def state(self) -> cs.LoopState:
        return self._state

    @property
    def context(self) -> cs.Context:
        return self._context

    @property
    def resolved(self) -> Resolved:
        """The parameters in force."""
        return self._context.resolved

    @property
    def flight(self) -> Flight:
        return self._state.flight

    @property
    def max_depth_m(self) -> float:
        return self._context.resolved.failsafe.max_depth_m

    # ---- the control path -------------------------------------------------------------
    def sample(self, board: BoardSample) -> ActuatorCommand | None:
        """One control sample: the command for the board; ``step_us`` in the log row is the wall
        time of the whole sample."""
        started = time.perf_counter()
        if self._pending is not None:
            self._install()  # a parameter change takes effect at this sample boundary
        self._state, effects = cs.control_sample(self._context, self._state, board)
        if effects.row is not None:
            self._logs.write(replace(effects.row, step_us=(time.perf_counter() - started) * 1e6))
        self._announce(effects.events)
        self.last_sample_wall = time.monotonic()
        if self.controlling:
            self.controlled()
        return effects.command

    def controlled(self) -> None:
        """WATCHDOG=1 when due: only from the control path, once its checks have run."""
        if self._watchdog.should_ping(time.monotonic(), healthy=True):
            self._notifier.watchdog()

    def board_silent(self, silent_s: float, missing: str) -> ActuatorCommand | None:
        """No sample for ``silent_s``: the SENSOR failsafe and the safe command, to be sent in
        place of the samples that do not come."""
        self._state, effects = watch.board_silent(self._context, self._state, silent_s, missing)
        self._announce(effects.events)
        self.controlled()
        return effects.command

    def note(self, events: tuple[Event, ...]) -> None:
        """What the board link found (its rate, its clock's discontinuities), to announce."""
        self._announce(events)

    def ground_station(self, quiet_s: float | None) -> None:
        self._state, events = watch.ground_station(self._context, self._state, quiet_s)
        self._announce(events)

    def stalled(self, stalled_s: float) -> None:
        self._state, events = watch.loop_stalled(self._context, self._state, stalled_s)
        self._announce(events)

    def offer(self, context: cs.Context) -> asyncio.Future[None]:
        """A new context (controller and parameters), in force from the next sample boundary,
        or at once when no samples are flowing; the future is done once it is in force."""
        done: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        if self._pending is not None:
            self._pending[1].cancel()
        self._pending = (context, done)
        recent = time.monotonic() - self.last_sample_wall < SAMPLES_FLOWING_S
        if not (self.controlling and recent):
            self._install()
        return done

    def idle(self) -> None:
        """A context offered while samples were flowing goes in now if they have stopped (the
        supervision tick): a parameter change is never left waiting on a silent board."""
        recent = time.monotonic() - self.last_sample_wall < SAMPLES_FLOWING_S
        if self._pending is not None and not recent:
            self._install()

    def _install(self) -> None:
        if self._pending is None:
            return
        context, done = self._pending
        self._pending = None
        self._context = context
        if self._state.ctrl is not None:
            self._state = replace(self._state, ctrl=context.controller.handover(self._state.ctrl))
        if self._logs.log_dir is not None:  # FS_LOG_ENABLE may have changed: judged now
            self.logging(self._logs.problem)
        if not done.done():
            done.set_result(None)

    def _announce(self, events: tuple[Event, ...]) -> None:
        for event in events:
            self.events.put_nowait(event)

    # ---- operator requests ------------------------------------------------------------
    def _request(self, outcome: Outcome) -> Decision:
        self._state = replace(self._state, flight=outcome.flight)
        self._announce(outcome.events)
        return outcome.decision

    def _depth_now(self) -> float:
        return fl.holdable(self._state.depth_m, self.max_depth_m)

    def arm(self, on: bool, force: bool = False) -> Decision:
        prearm = cs.prearm(self._context, self._state, latched=False) if on else ()
        return self._request(
            fl.arm(self.flight, on, force=force, not_ready=cs.not_ready(self._state), prearm=prearm)
        )

    def prearm(self) -> tuple[str, ...]:
        """What the pre-arm checks find now, the latched failsafes and what the vehicle waits
        for included (MAV_CMD_RUN_PREARM_CHECKS)."""
        waiting = cs.not_ready(self._state)
        return (*((waiting,) if waiting else ()), *cs.prearm(self._context, self._state))

    def thruster_check(self) -> Decision:
        """MAV_CMD_DO_MOTOR_TEST: the pre-dive thruster check."""
        self._state, decision = cs.start_check(self._context, self._state)
        return decision

    def logging(self, problem: str | None) -> None:
        """The run log and tlog writers: ``problem`` says why they stopped, or None."""
        self._state, events = watch.logging(self._context, self._state, problem)
        self._announce(events)

    def set_mode(self, custom_mode: int) -> Decision:
        return self._request(fl.set_mode(self.flight, custom_mode, self._depth_now()))

    def mission_start(self, first: int) -> Decision:
        flight = self.flight
        index = next((i for i, sp in enumerate(flight.plan) if sp.seq >= first), len(flight.plan))
        too_long = predive.mission_too_long(flight, index, self.resolved.failsafe)
        return self._request(fl.mission_start(flight, first, too_long))

    def change_depth(self, depth_m: float) -> Decision:
        return self._request(fl.change_depth(self.flight, depth_m, self.max_depth_m))

    def change_speed(self, speed_type: float, speed_m_s: float, max_speed_m_s: float) -> Decision:
        return self._request(fl.change_speed(self.flight, speed_type, speed_m_s, max_speed_m_s))

    def set_current(self, seq: int) -> Decision:
        return self._request(fl.set_current(self.flight, seq))

    def replace_mission(self, plan: tuple[Setpoint, ...], items: int) -> Decision:
        margin_m = self._context.resolved.failsafe.depth_margin_m
        return self._request(
            fl.replace_mission(
                self.flight, plan, items, self._depth_now(), self.max_depth_m, margin_m
            )
        )

    # ---- what the others read ---------------------------------------------------------
    def mission_state(self) -> tuple[int, fl.MissionState]:
        return fl.mission_state(self.flight)

    def upload_refusal(self) -> str | None:
        """Why the stored mission may not change now, or None."""
        return fl.upload_refusal(self.flight)

    @property
    def controlling(self) -> bool:
        """Board data has produced a state estimate (the controller has started)."""
        return self._state.ctrl is not None

    @property
    def sensors_healthy(self) -> bool:
        return self._state.t_ms is not None and Fault.SENSOR not in self.flight.failsafes.present
