"""The service's parts in-process: each answers with what to send.

No process and no socket: the composed daemon is built (its links are not opened), and its
operator, supervision and board parts are driven directly, as the event loop would.
"""

from __future__ import annotations

import asyncio
import math
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from autopilot.config import VehicleConfig
from autopilot.core.vehicle import assembly
from autopilot.core.vehicle.board import BoardSample
from autopilot.core.vehicle.failsafe import Fault
from autopilot.core.vehicle.modes import Mode
from autopilot.core.vehicle.params import ParamTable
from autopilot.core.vehicle.sensing import pressure_from_depth
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.service.daemon import Autopilot
from autopilot.service.supervision import STALL_REPORT_S, WATCH_PERIOD_S
from autopilot.service.vehicle import SAMPLES_FLOWING_S

SURFACE_HPA = 1013.25


class RecordingLink:
    """What a part answers, in order; enough of a Link for the parts that answer."""

    name = "test"

    def __init__(self, service: Autopilot) -> None:
        self.service = service
        self.sent: list[Any] = []

    def ask(self, msg: Any) -> None:
        """The operator part's answer to ``msg``, as the ground link would deliver it."""
        for reply in self.service.operator.handle(self, Peer(), msg):  # type: ignore[arg-type]
            assert reply.to is None or reply.to[0] is self
            self.sent.append(reply.msg)

    def of(self, kind: str) -> list[Any]:
        return [m for m in self.sent if m.get_type() == kind]


class Peer:
    address = ("127.0.0.1", 1)
    system_id = 255
    component_id = 190


def _command(command: int, *params: float) -> Any:
    values = [*params, *[0.0] * (7 - len(params))]
    return mavlink2.MAVLink_command_long_message(1, 1, command, 0, *values)


@pytest.fixture
def service(config: VehicleConfig, tmp_path: Path) -> Autopilot:
    known = replace(config, service=replace(config.service, surface_pressure_hpa=SURFACE_HPA))
    return Autopilot(known, gcs_urls=(), log_dir=None, state_dir=tmp_path / "state")


def _sample(service: Autopilot, k: int, depth_m: float = 0.0) -> None:
    config = service.config
    press = pressure_from_depth(depth_m, SURFACE_HPA, config.vehicle.rho_kg_m3, 9.80665)
    noise = 1e-4 * math.sin(k)
    healthy = {"battery_v": 25.0, "battery_a": 2.0, "leak": False, "health_ms": k * 100}
    service.vehicle.sample(BoardSample(k * 100, press + noise, k * 100, noise, noise, **healthy))


def test_commands_are_acknowledged_with_the_result_the_core_decides(service: Autopilot) -> None:
    link = RecordingLink(service)
    arm = _command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    link.ask(arm)
    assert link.of("COMMAND_ACK")[-1].result == mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
    _sample(service, 0)
    link.ask(arm)
    assert link.of("COMMAND_ACK")[-1].result == mavlink2.MAV_RESULT_ACCEPTED
    assert service.vehicle.flight.armed


@pytest.mark.parametrize("first", [1e10, -1.0, math.nan, 0.5])
def test_mission_start_at_something_that_is_not_an_item_is_denied(
    service: Autopilot, first: float
) -> None:
    """param1 1e10 must not start the mission at item 0."""
    link = RecordingLink(service)
    link.ask(_command(mavlink2.MAV_CMD_MISSION_START, first))
    assert link.of("COMMAND_ACK")[-1].result == mavlink2.MAV_RESULT_DENIED
    assert service.vehicle.flight.mode is Mode.STANDBY


def test_a_requested_message_is_acknowledged_then_sent(service: Autopilot) -> None:
    link = RecordingLink(service)
    request = _command(
        mavlink2.MAV_CMD_REQUEST_MESSAGE, float(mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    )
    link.ask(request)
    assert [m.get_type() for m in link.sent] == ["COMMAND_ACK", "AUTOPILOT_VERSION"]
    unknown = _command(mavlink2.MAV_CMD_REQUEST_MESSAGE, 99999.0)
    link.ask(unknown)
    assert link.of("COMMAND_ACK")[-1].result == mavlink2.MAV_RESULT_UNSUPPORTED


def test_the_supervision_tick_tells_a_stall_from_a_silent_board(service: Autopilot) -> None:
    _sample(service, 0)
    assert service.vehicle.arm(True).accepted
    assert service.vehicle.set_mode(int(Mode.DEPTH_HOLD)).accepted
    now = service.vehicle.last_sample_wall = 100.0
    stalled_s = WATCH_PERIOD_S + STALL_REPORT_S + 0.6
    service.supervision.check(now + stalled_s, stalled_s)
    flight = service.vehicle.flight
    assert flight.failsafes.is_latched(Fault.STALL) and flight.mode is Mode.SURFACE
    assert not flight.failsafes.is_latched(Fault.SENSOR), "a stalled tick does not judge the board"
    service.supervision.check(now + stalled_s + WATCH_PERIOD_S, WATCH_PERIOD_S)
    assert service.vehicle.flight.failsafes.is_latched(Fault.SENSOR), "then the board is silent"


def test_a_parameter_change_waits_for_no_silent_board(service: Autopilot) -> None:
    """Offered while samples flow, a new context is put in at the next sample; when the board
    falls silent instead, the supervision tick puts it in, so the PARAM_VALUE that waits for it
    is never withheld."""
    table = ParamTable(service.config)
    values, reason = table.propose(table.defaults(), "MPC_RW", 2.0)
    assert reason is None
    resolved, _ = table.build(values)
    assert resolved is not None

    async def offer_then_fall_silent() -> None:
        _sample(service, 0)
        assert service.vehicle.arm(True).accepted
        context = assembly.assemble(service.config, resolved, SURFACE_HPA)
        installed = service.vehicle.offer(context)
        assert not installed.done(), "samples are flowing: it waits for the next"
        service.supervision.check(time.monotonic(), WATCH_PERIOD_S)
        assert not installed.done()
        silent_since = service.vehicle.last_sample_wall
        while time.monotonic() - silent_since < SAMPLES_FLOWING_S:
            await asyncio.sleep(WATCH_PERIOD_S)
        service.supervision.check(time.monotonic(), WATCH_PERIOD_S)
        assert installed.done()
        assert service.vehicle.resolved.tuning.r_w == 2.0

    asyncio.run(offer_then_fall_silent())


def test_ground_stations_can_ask_for_the_vehicles_own_mode_names(service: Autopilot) -> None:
    """AVAILABLE_MODES (MAV_CMD_REQUEST_MESSAGE, param2 0: all) names each mode as the vehicle
    does, beside the standard mode it is; CURRENT_MODE says which is in force."""
    link = RecordingLink(service)
    link.ask(_command(mavlink2.MAV_CMD_REQUEST_MESSAGE, 435.0, 0.0))
    modes = link.of("AVAILABLE_MODES")
    named = [(m.mode_index, m.custom_mode, m.mode_name) for m in modes]
    assert named == [(1, 0, "STANDBY"), (2, 2, "DEPTH_HOLD"), (3, 3, "AUTO"), (4, 9, "SURFACE")]
    assert modes[1].standard_mode == mavlink2.MAV_STANDARD_MODE_ALTITUDE_HOLD
    link.ask(_command(mavlink2.MAV_CMD_REQUEST_MESSAGE, 435.0, 3.0))
    assert [m.mode_name for m in link.of("AVAILABLE_MODES")[4:]] == ["AUTO"]
    link.ask(_command(mavlink2.MAV_CMD_REQUEST_MESSAGE, 436.0))
    (current,) = link.of("CURRENT_MODE")
    assert (current.custom_mode, current.standard_mode) == (
        0,
        mavlink2.MAV_STANDARD_MODE_NON_STANDARD,
    )


def test_prearm_checks_say_every_reason_arming_would_be_refused(
    config: VehicleConfig, tmp_path: Path
) -> None:
    """MAV_CMD_RUN_PREARM_CHECKS: one "PreArm:" STATUSTEXT per reason, latched failsafes with
    theirs, or that the checks passed; then the ACK, accepted either way."""
    reports_off = replace(config.failsafe, battery_low_v=0.0, leak_action="disabled")
    known = replace(
        config,
        service=replace(config.service, surface_pressure_hpa=SURFACE_HPA),
        failsafe=reports_off,  # the samples below carry no battery or leak reports
    )
    service = Autopilot(known, gcs_urls=(), log_dir=None, state_dir=tmp_path / "state")
    link = RecordingLink(service)

    def run() -> list[tuple[int, str]]:
        link.sent.clear()
        link.ask(_command(mavlink2.MAV_CMD_RUN_PREARM_CHECKS))
        assert link.sent[-1].get_type() == "COMMAND_ACK", "the texts come before the ACK"
        assert link.sent[-1].result == mavlink2.MAV_RESULT_ACCEPTED
        texts: list[tuple[int, str]] = []
        for m in link.of("STATUSTEXT"):  # MAVLink 2 chunks of one text share an id (not 0)
            if m.id and texts and m.chunk_seq:
                texts[-1] = (texts[-1][0], texts[-1][1] + m.text)
            else:
                texts.append((m.severity, m.text))
        return texts

    critical, info = mavlink2.MAV_SEVERITY_CRITICAL, mavlink2.MAV_SEVERITY_INFO
    said = run()
    assert said[0] == (critical, "PreArm: no depth data from the board")
    assert all(severity == critical and text.startswith("PreArm: ") for severity, text in said)
    _sample(service, 0)
    assert run() == [(info, "PreArm: checks passed")]
    assert service.vehicle.arm(True).accepted
    service.vehicle.ground_station(10.0)
    service.vehicle.arm(False)
    assert run() == [
        (critical, "PreArm: failsafe latched: gcs (no ground-station heartbeat for 10.0 s)")
    ]
