"""Operator requests from ground stations: COMMAND_LONG, COMMAND_INT and SET_MODE, each answered.

Every command gets a COMMAND_ACK: ACCEPTED; TEMPORARILY_REJECTED when it may succeed later (not
calibrated yet, no mission yet); DENIED with a STATUSTEXT saying why; UNSUPPORTED for a command this
vehicle does not implement. MAV_CMD_RUN_PREARM_CHECKS is answered with one "PreArm: ..."
STATUSTEXT per reason arming would be refused now (or "PreArm: checks passed"), then ACCEPTED, as
ArduPilot answers it. MAV_CMD_DO_CHANGE_SPEED (as MAVProxy's ``setspeed`` sends it, and as
ArduSub accepts it) sets the speed through the water while armed in AUTO or DEPTH_HOLD
(:func:`autopilot.core.vehicle.flight.change_speed`). Parameters arrive as floats, possibly NaN
or infinite from a hostile or broken sender: they are checked before use. The decisions are the
pure transitions of :mod:`autopilot.core.vehicle.flight`, applied by
:class:`~autopilot.service.vehicle.Vehicle`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import ClassVar

from autopilot.core.vehicle.events import Severity
from autopilot.core.vehicle.modes import Decision
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.links import Link
from autopilot.mavlink.mission_items import float32
from autopilot.mavlink.peers import Message, Peer
from autopilot.service.ground import GroundStations
from autopilot.service.missions import Missions
from autopilot.service.parts import Part, Reply
from autopilot.service.vehicle import Vehicle

FORCE_ARM_MAGIC = 21196
MAX_INDEX = 2**16 - 1
"""Mission items are numbered by a uint16."""


def whole(value: float) -> int | None:
    """A float parameter that must hold an integer; None when it does not."""
    if not math.isfinite(value) or value != math.floor(value) or abs(value) > 2**31:
        return None
    return int(value)


class Operator(Part):
    """Answers the operator's commands; see the module docstring."""

    handles: ClassVar[frozenset[str]] = frozenset({"COMMAND_LONG", "COMMAND_INT", "SET_MODE"})

    def __init__(
        self,
        vehicle: Vehicle,
        missions: Missions,
        ground: GroundStations,
        requested: Callable[[int, float], list[Message]],
    ) -> None:
        """``requested(msg_id, param2)`` builds what MAV_CMD_REQUEST_MESSAGE may ask for."""
        self.vehicle = vehicle
        self.missions = missions
        self.ground = ground
        self._requested = requested

    def handle(self, link: Link, peer: Peer, msg: Message) -> list[Reply]:
        if msg.get_type() == "SET_MODE":
            return self._set_mode(link, peer, msg)
        command = int(msg.command)
        if msg.get_type() == "COMMAND_INT":  # x, y (int32) and z stand where param5..7 would
            params = [float(msg.param1), float(msg.param2), float(msg.param3)]
            params += [float(msg.param4), float(msg.x), float(msg.y), float(msg.z)]
        else:
            params = [float(getattr(msg, f"param{i}")) for i in range(1, 8)]
        if command == mavlink2.MAV_CMD_DO_SET_MISSION_CURRENT:
            result, replies = self.missions.set_current_command(*params[:2])
            return [self._ack(link, peer, command, result), *replies]
        if command == mavlink2.MAV_CMD_RUN_PREARM_CHECKS:
            return self._prearm_checks(link, peer, command)
        if command in (
            mavlink2.MAV_CMD_REQUEST_MESSAGE,
            mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
        ):
            return self._request_message(link, peer, command, params[0], params[1])
        decision = self._decide(command, params)
        if decision is None:
            return self.answer(
                link, peer, command, Decision(False, "unsupported"), unsupported=True
            )
        return self.answer(link, peer, command, decision)

    def _decide(self, command: int, params: list[float]) -> Decision | None:
        v = self.vehicle
        if command == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
            if params[0] not in (0.0, 1.0):
                return Decision(False, "arm: param1 must be 0 or 1")
            return v.arm(params[0] == 1.0, force=params[1] == FORCE_ARM_MAGIC)
        if command == mavlink2.MAV_CMD_DO_SET_MODE:
            base, custom = whole(params[0]), whole(params[1])
            if (
                base is None
                or custom is None
                or not base & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            ):
                return Decision(False, "DO_SET_MODE needs a custom mode")
            return v.set_mode(custom)
        if command == mavlink2.MAV_CMD_MISSION_START:
            first = whole(params[0])
            if first is None or not 0 <= first <= MAX_INDEX:
                return Decision(False, f"mission start: first item {params[0]:g} is not an item")
            return v.mission_start(first)
        if command == mavlink2.MAV_CMD_DO_CHANGE_ALTITUDE:
            return v.change_depth(-params[0])
        if command == mavlink2.MAV_CMD_DO_CHANGE_SPEED:  # param3 (throttle) is not used
            # The limit as float32, as the item's check has it (mission_items.float32).
            return v.change_speed(params[0], params[1], float32(self.missions.max_speed_m_s))
        if command == mavlink2.MAV_CMD_DO_MOTOR_TEST:
            return v.thruster_check()
        return None

    def _prearm_checks(self, link: Link, peer: Peer, command: int) -> list[Reply]:
        """The "PreArm:" texts, then the ACK, so that an asker has them all once it is acked."""
        texts = [f"PreArm: {problem}" for problem in self.vehicle.prearm()]
        severity = Severity.CRITICAL if texts else Severity.INFO
        said = [
            r
            for t in texts or ["PreArm: checks passed"]
            for r in self.ground.statustext(severity, t)
        ]
        return [*said, self._ack(link, peer, command, mavlink2.MAV_RESULT_ACCEPTED)]

    def _set_mode(self, link: Link, peer: Peer, msg: Message) -> list[Reply]:
        """The deprecated SET_MODE message, still sent by some ground stations."""
        if msg.target_system not in (0, self.ground.system_id):
            return []
        decision = self.vehicle.set_mode(int(msg.custom_mode))
        return self.answer(link, peer, mavlink2.MAV_CMD_DO_SET_MODE, decision)

    def _request_message(
        self, link: Link, peer: Peer, command: int, param1: float, param2: float
    ) -> list[Reply]:
        wanted: int | None = mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION
        if command == mavlink2.MAV_CMD_REQUEST_MESSAGE:
            wanted = whole(param1)
        replies = self._requested(wanted, param2) if wanted is not None else []
        if not replies:
            return self.answer(
                link, peer, command, Decision(False, f"cannot send {wanted}"), unsupported=True
            )
        ack = self.answer(link, peer, command, Decision(True, ""))
        return [*ack, *(Reply(reply, (link, peer)) for reply in replies)]

    def answer(
        self, link: Link, peer: Peer, command: int, decision: Decision, unsupported: bool = False
    ) -> list[Reply]:
        """COMMAND_ACK with the result of ``decision``; a refusal's reason as a STATUSTEXT."""
        if decision.accepted:
            result = mavlink2.MAV_RESULT_ACCEPTED
        elif unsupported:
            result = mavlink2.MAV_RESULT_UNSUPPORTED
        elif decision.temporary:
            result = mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
        else:
            result = mavlink2.MAV_RESULT_DENIED
        ack = self._ack(link, peer, command, result)
        if not decision.accepted and decision.reason and not unsupported:
            return [ack, *self.ground.statustext(Severity.WARNING, decision.reason)]
        return [ack]

    @staticmethod
    def _ack(link: Link, peer: Peer, command: int, result: int) -> Reply:
        ack = mavlink2.MAVLink_command_ack_message(
            command, result, 0, 0, peer.system_id or 0, peer.component_id or 0
        )
        return Reply(ack, (link, peer))
