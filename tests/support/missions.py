"""Shared test support."""

from __future__ import annotations

import math
from collections.abc import Hashable, Iterable
from dataclasses import replace
from pathlib import Path
from typing import Any

from autopilot.errors import MissionError
from autopilot.mavlink import messages
from autopilot.mavlink import mission_items as m
from autopilot.mavlink.dialect import delphin as common
from autopilot.mavlink.messages import BROADCAST
from autopilot.mavlink.mission_items import MissionItem, mission_id
from autopilot.mavlink.mission_server import (
    MAV_RESULT_DENIED,
    MISSION_MODE_IN_MISSION,
    Answer,
    CurrentStatus,
    MissionServer,
    Replaced,
    VehicleFacts,
)
from autopilot.service.stores import MissionStore

SYSID, COMPID = 1, 1
MISSION, FENCE, RALLY, ALL = 0, 1, 2, 255


class Vehicle:
    """The server with what the service's mission part does around it, decoding what it gets
    with its own codec: the vehicle's facts handed in, the answer's events applied.

    It plays the part's role in storing too: a mission the server hands over
    (``server.storing``) is written to the state directory, at once unless ``hold_writes``.
    """

    def __init__(self, state_dir: Path) -> None:
        self.state_dir = state_dir
        self.store = MissionStore(state_dir)
        self.hold_writes = False
        self.refusal: str | None = None
        self.replaced: list[tuple[MissionItem, ...]] = []
        self.status = CurrentStatus(0, m.MISSION_STATE_NOT_STARTED)
        self.accept_set_current = True
        self.set_current_calls: list[int] = []
        self.server = MissionServer(SYSID, COMPID, self.store.load(MAX_DEPTH_M))
        self.rx = common.MAVLink(None)
        self.tx = common.MAVLink(None, srcSystem=SYSID, srcComponent=COMPID)
        self.stations: dict[Hashable, Gcs] = {}
        self.now_s = 0.0

    def _set_current(self, seq: int) -> bool:
        self.set_current_calls.append(seq)
        if self.accept_set_current:
            self.status = CurrentStatus(seq, m.MISSION_STATE_ACTIVE, MISSION_MODE_IN_MISSION)
        return self.accept_set_current

    def facts(self) -> VehicleFacts:
        return VehicleFacts(MAX_DEPTH_M, self.refusal, self.status)

    def perform(self, answer: Answer, sent: list[Any] | None = None) -> bool:
        """Deliver the answer's messages (or collect them in ``sent``) and apply its events;
        False when a move was refused."""
        out = list(answer.outgoing)
        moved = True
        for event in answer.events:
            if isinstance(event, Replaced):
                self.replaced.append(event.items)
            else:
                moved = self._set_current(event.seq)
                if not moved:
                    out += self.server.refused_move(event.seq)
                    continue
            out.append((self.server.mission_current(self.status), BROADCAST))
        if sent is None:
            self.deliver(out)
        else:
            sent += out
        return moved

    def set_current_command(self, param1: float, param2: float) -> tuple[int, list[Any]]:
        """What the part answers to MAV_CMD_DO_SET_MISSION_CURRENT: the result, what it sent."""
        sent: list[Any] = []
        result, answer = self.server.set_current_command(param1, param2, self.status.seq)
        moved = self.perform(answer, sent)
        return (result if moved else MAV_RESULT_DENIED), sent

    def receive(self, frame: bytes, peer: Hashable) -> None:
        (msg,) = self.rx.parse_buffer(frame)
        self.perform(self.server.handle(msg, peer, self.now_s, self.facts()))
        if not self.hold_writes:
            self.write()

    def write(self) -> None:
        """What the daemon does with ``server.storing``: write it, then tell the server."""
        storing = self.server.storing
        if storing is None:
            return
        error = None
        try:
            self.store.replace(storing.items, MAX_DEPTH_M)
        except (OSError, MissionError) as exc:
            error = str(exc)
        self.perform(self.server.stored(self.now_s, error))

    def poll(self, now_s: float) -> None:
        self.now_s = now_s
        self.deliver(self.server.poll(now_s))

    def deliver(self, out: Iterable[tuple[Any, Hashable]]) -> None:
        for msg, peer in out:
            frame = msg.pack(self.tx)
            for station in self.stations.values() if peer is BROADCAST else [self.stations[peer]]:
                station.inbox.extend(station.rx.parse_buffer(frame))

    def unchanged(self, items: tuple[MissionItem, ...]) -> bool:
        """The stored mission is ``items`` here and on disk, and nobody was told otherwise."""
        on_disk = MissionStore(self.state_dir).load(MAX_DEPTH_M)
        return (
            self.server.items == items
            and self.server.mission_id == mission_id(items)
            and on_disk == items
        )


class Gcs:
    """A ground station on its own link, with its own MAVLink 2 codec."""

    def __init__(self, vehicle: Vehicle, peer: str, sysid: int = 255, compid: int = 190) -> None:
        self.vehicle = vehicle
        self.peer = peer
        self.tx = common.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.rx = common.MAVLink(None)
        self.inbox: list[Any] = []
        vehicle.stations[peer] = self

    def send(self, msg: Any) -> list[Any]:
        """Send one message; returns what arrived in this station's inbox as a result."""
        self.inbox.clear()
        self.vehicle.receive(msg.pack(self.tx), self.peer)
        return list(self.inbox)

    # what a ground station sends, addressed as MAVProxy does (component 0 = all)
    def count(self, n: int, plan: int = MISSION, compid: int = 0) -> list[Any]:
        return self.send(common.MAVLink_mission_count_message(SYSID, compid, n, plan))

    def item(self, item: MissionItem, plan: int = MISSION) -> list[Any]:
        return self.send(messages.mission_item_int(SYSID, 0, replace(item, mission_type=plan)))

    def float_item(self, item: MissionItem, x: float, y: float) -> list[Any]:
        return self.send(
            common.MAVLink_mission_item_message(
                SYSID,
                0,
                item.seq,
                item.frame,
                item.command,
                item.current,
                item.autocontinue,
                item.param1,
                item.param2,
                item.param3,
                item.param4,
                x,
                y,
                item.z,
                MISSION,
            )
        )

    def request_list(self, plan: int = MISSION) -> list[Any]:
        return self.send(common.MAVLink_mission_request_list_message(SYSID, 0, plan))

    def request_int(self, seq: int, plan: int = MISSION) -> list[Any]:
        return self.send(common.MAVLink_mission_request_int_message(SYSID, 0, seq, plan))

    def request(self, seq: int) -> list[Any]:
        return self.send(common.MAVLink_mission_request_message(SYSID, 0, seq, MISSION))

    def ack(self, result: int = m.MAV_MISSION_ACCEPTED, plan: int = MISSION) -> list[Any]:
        return self.send(common.MAVLink_mission_ack_message(SYSID, 0, result, plan))

    def clear(self, plan: int = MISSION) -> list[Any]:
        return self.send(common.MAVLink_mission_clear_all_message(SYSID, 0, plan))

    def upload(self, items: tuple[MissionItem, ...]) -> Any:
        """The whole upload, answering each request; returns the vehicle's final MISSION_ACK."""
        answer = self.count(len(items))
        while True:
            replies = kinds(answer)
            if "MISSION_ACK" in replies:
                return only(answer, "MISSION_ACK")
            request = only(answer, "MISSION_REQUEST_INT")
            answer = self.item(items[request.seq])

    def download(self) -> tuple[tuple[MissionItem, ...], int]:
        count = only(self.request_list(), "MISSION_COUNT")
        items = []
        for seq in range(count.count):
            (reply,) = self.request_int(seq)
            item, result = messages.item_from_message(reply)
            assert result == m.MAV_MISSION_ACCEPTED and item is not None
            items.append(replace(item, mission_type=MISSION))
        assert self.ack() == []
        return tuple(items), messages.plan_id(count)


MAX_DEPTH_M = 4.0


def kinds(msgs: list[Any]) -> list[str]:
    return [x.get_type() for x in msgs]


def only(msgs: list[Any], kind: str) -> Any:
    found = [x for x in msgs if x.get_type() == kind]
    assert len(found) == 1, f"expected one {kind} in {kinds(msgs)}"
    return found[0]


def same_items(a: tuple[MissionItem, ...], b: tuple[MissionItem, ...]) -> bool:
    """Equality that treats NaN as equal to NaN (dataclass == does not)."""

    def key(x: MissionItem) -> tuple[object, ...]:
        return tuple(
            "nan" if isinstance(v, float) and math.isnan(v) else v for v in vars(x).values()
        )

    return [key(x) for x in a] == [key(x) for x in b]
