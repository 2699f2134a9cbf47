"""Listen to a board and command it as the autopilot would, then fall silent: the recording.

Phases, after the first sample arrives: *idle* (each sample answered with 0 rpm), *commanded*
(each sample answered with the test speed on both thrusters), *reverse* (the same speed the
other way), *silent* (no commands; the ESC timeout must stop the thrusters). The drop-weight's
control is never raised. HEARTBEAT goes out every second throughout, so a board
that listens on UDP knows where the autopilot is, and so that only commands stop.
"""

from __future__ import annotations

import asyncio
import time
from dataclasses import dataclass

from autopilot.aio import serve_until
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.health import battery_report
from autopilot.mavlink.links import Link
from autopilot.mavlink.peers import Message, Peer
from autopilot_tools.boardcheck.rules import Recording

BOARD_DATA = (
    "SCALED_PRESSURE2",
    "ATTITUDE",
    "ESC_STATUS",
    "SCALED_PRESSURE",
    "BATTERY_STATUS",
    "SYS_STATUS",
)
FIRST_SAMPLE_TIMEOUT_S = 5.0
HEARTBEAT_S = 1.0


@dataclass(frozen=True)
class Plan:
    idle_s: float
    commanded_s: float
    reverse_s: float
    silent_s: float
    test_rpm: float
    max_rpm: float
    system_id: int
    component_id: int


class Session:
    """One check: a link, the recording, and what to answer."""

    def __init__(self, url: str, plan: Plan) -> None:
        self.plan = plan
        self.rec = Recording(test_rpm=plan.test_rpm)
        self.link = Link("board", url, plan.system_id, plan.component_id, self._on_message)
        self.board: tuple[int, int] | None = None
        self.board_peer: Peer | None = None
        self.answer_rpm: float | None = None
        """What each sample is answered with now; None: silent."""
        self._first_sample = asyncio.Event()

    def _on_message(self, link: Link, peer: Peer, msg: Message) -> None:
        now = time.monotonic()
        kind = msg.get_type()
        source = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind in BOARD_DATA:
            self.board = self.board or source
            if source != self.board:
                self.rec.other_sources += 1
                return
        rec = self.rec
        if kind == "HEARTBEAT" and source != (self.plan.system_id, self.plan.component_id):
            rec.heartbeats.append(now)
        elif kind == "ATTITUDE":
            rec.attitude.append(
                (now, int(msg.time_boot_ms), float(msg.pitch), float(msg.pitchspeed))
            )
        elif kind == "ESC_STATUS":
            rec.esc.append((now, int(msg.time_usec), float(msg.rpm[0]), float(msg.rpm[1])))
        elif kind == "SCALED_PRESSURE":
            rec.hull.append(
                (now, int(msg.time_boot_ms), float(msg.press_abs), int(msg.temperature))
            )
        elif kind == "BATTERY_STATUS":
            rec.battery.append((now, *battery_report(msg)))
        elif kind == "SYS_STATUS":
            rec.sys_status.append(
                (
                    now,
                    int(msg.onboard_control_sensors_present),
                    int(msg.onboard_control_sensors_present_extended),
                    int(msg.onboard_control_sensors_enabled_extended),
                    int(msg.onboard_control_sensors_health_extended),
                )
            )
        elif kind == "SCALED_PRESSURE2":
            t_ms = int(msg.time_boot_ms)
            rec.pressure.append((now, t_ms, float(msg.press_abs), int(msg.temperature)))
            self.board_peer = peer
            self._first_sample.set()
            if self.answer_rpm is not None:
                self._answer(t_ms, self.answer_rpm, now)

    def _answer(self, t_ms: int, rpm: float, received_s: float) -> None:
        controls = [rpm / self.plan.max_rpm] * 2 + [0.0] * 6
        board = self.board or (0, 0)
        msg = mavlink2.MAVLink_set_actuator_control_target_message(
            t_ms * 1000, 0, board[0], board[1], controls
        )
        self.link.send(msg, self.board_peer)
        sent = time.monotonic()
        if rpm > 0.0 and self.rec.step_s is None:
            self.rec.step_s = sent
        if rpm < 0.0 and self.rec.reverse_s is None:
            self.rec.reverse_s = sent
        self.rec.commands.append((sent, rpm, rpm))
        self.rec.answer_delays_s.append(sent - received_s)

    async def _heartbeats(self) -> None:
        while True:
            self.link.send(
                mavlink2.MAVLink_heartbeat_message(
                    mavlink2.MAV_TYPE_SUBMARINE,
                    mavlink2.MAV_AUTOPILOT_GENERIC,
                    0,
                    0,
                    mavlink2.MAV_STATE_STANDBY,
                    3,
                ),
                self.board_peer,
            )
            await asyncio.sleep(HEARTBEAT_S)

    async def _phases(self, done: asyncio.Event) -> None:
        rec, plan = self.rec, self.plan
        try:
            await asyncio.wait_for(self._first_sample.wait(), FIRST_SAMPLE_TIMEOUT_S)
        except TimeoutError:
            done.set()  # the rules report a board that sent nothing
            return
        self.answer_rpm = 0.0
        await asyncio.sleep(plan.idle_s)
        self.answer_rpm = plan.test_rpm
        await asyncio.sleep(plan.commanded_s)
        if plan.test_rpm:
            self.answer_rpm = -plan.test_rpm
            await asyncio.sleep(plan.reverse_s)
        self.answer_rpm = None
        rec.stopped_commanding_s = rec.commands[-1][0] if rec.commands else time.monotonic()
        await asyncio.sleep(plan.silent_s)
        done.set()

    async def run(self) -> Recording:
        """The whole check; the recording is complete, or stops where the board did."""
        await self.link.open()
        self.rec.started_s = time.monotonic()
        done = asyncio.Event()
        try:
            await serve_until(done, self._heartbeats(), self._phases(done))
        finally:
            self.rec.ended_s = time.monotonic()
            await self.link.aclose()
        return self.rec
