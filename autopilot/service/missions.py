"""The mission protocol in the service: the sans-IO server, its peers, and the store's writes.

:class:`~autopilot.mavlink.mission_server.MissionServer` decides every answer from the message,
the time and what the vehicle says now; this part hands it those, sends what it answers to the
right ground station, applies its events to the vehicle (a stored mission replaces the plan, a
set current moves the sequencer) and writes an accepted mission to the state directory in a
worker thread (:class:`~.stores.DiskWriter`), so a slow disk never holds up the control samples;
the server acknowledges the upload once the write is done.

The deepest set-point allowed is the strictest FS_MAX_DEPTH in force or about to be
(:meth:`~autopilot.service.params.LiveParams.strictest_max_depth_m`); the parameter part in turn
asks this one for the deepest set-point in play, so neither can slip under the other.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections import OrderedDict
from collections.abc import Hashable
from typing import ClassVar, Protocol

from autopilot.errors import MissionError
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.links import Link
from autopilot.mavlink.messages import BROADCAST
from autopilot.mavlink.mission_items import MissionItem, setpoints
from autopilot.mavlink.mission_server import (
    Answer,
    CurrentStatus,
    MissionServer,
    MoveTo,
    Replaced,
    VehicleFacts,
)
from autopilot.mavlink.peers import Message, Peer
from autopilot.service.ground import GroundStations
from autopilot.service.parts import Part, Reply, Task
from autopilot.service.stores import DiskWriter, MissionStore
from autopilot.service.vehicle import Vehicle

log = logging.getLogger(__name__)

POLL_S = 0.05
"""Mission protocol timers (250 ms re-requests) need a finer tick than the 1 Hz streams."""
MAX_PEERS = 64
"""Conversation partners remembered for replies; the least recently heard goes first."""


class MaxDepth(Protocol):
    """What the mission part asks of the parameter part."""

    def strictest_max_depth_m(self) -> float: ...


class Missions(Part):
    """See the module docstring."""

    handles: ClassVar[frozenset[str]] = frozenset(MissionServer.HANDLED)

    def __init__(
        self,
        vehicle: Vehicle,
        ids: tuple[int, int],
        store: MissionStore,
        items: tuple[MissionItem, ...],
        writer: DiskWriter,
        ground: GroundStations,
        params: MaxDepth,
        max_speed_m_s: float,
    ) -> None:
        """``items`` is the stored mission (already the vehicle's plan); ``ids`` the vehicle's
        (system, component); ``max_speed_m_s`` the fastest a speed change may ask
        (``vehicle.max_speed_m_s``; 0: hover-only)."""
        self.max_speed_m_s = max_speed_m_s
        self.vehicle = vehicle
        self.ground = ground
        self.store = store
        self.writer = writer
        self.params = params
        self._peers: OrderedDict[Hashable, tuple[Link, Peer]] = OrderedDict()
        self._wake = asyncio.Event()
        self._server = MissionServer(ids[0], ids[1], items)

    def handle(self, link: Link, peer: Peer, msg: Message) -> list[Reply]:
        key = (link.name, peer.address)
        self._peers[key] = (link, peer)
        self._peers.move_to_end(key)
        while len(self._peers) > MAX_PEERS:
            self._peers.popitem(last=False)
        replies, _ = self._perform(self._server.handle(msg, key, time.monotonic(), self._facts()))
        if self._server.storing is not None:
            self._wake.set()
        return replies

    def _facts(self) -> VehicleFacts:
        return VehicleFacts(
            self.params.strictest_max_depth_m(),
            self.vehicle.upload_refusal(),
            self._status(),
            self.max_speed_m_s,
        )

    def _perform(self, answer: Answer) -> tuple[list[Reply], bool]:
        """The answer's events applied to the vehicle, and its messages as replies; False when
        the vehicle refused a move of its sequencer."""
        replies = self._replies(answer)
        moved = True
        for event in answer.events:
            if isinstance(event, Replaced):
                self.vehicle.replace_mission(setpoints(event.items), len(event.items))
                replies.append(Reply(self.mission_current()))
            elif isinstance(event, MoveTo):
                moved = self.vehicle.set_current(event.seq).accepted
                if moved:
                    replies.append(Reply(self.mission_current()))
                else:
                    replies += self._replies(Answer(self._server.refused_move(event.seq)))
        return replies, moved

    def _replies(self, answer: Answer) -> list[Reply]:
        replies = []
        for msg, key in answer.outgoing:
            if key is BROADCAST:
                replies.append(Reply(msg))
            elif key in self._peers:
                replies.append(Reply(msg, self._peers[key]))
        return replies

    def set_current_command(self, seq: float, reset: float) -> tuple[int, list[Reply]]:
        """MAV_CMD_DO_SET_MISSION_CURRENT: the MAV_RESULT and what to send."""
        result, answer = self._server.set_current_command(seq, reset, self._status().seq)
        replies, moved = self._perform(answer)
        return (result if moved else mavlink2.MAV_RESULT_DENIED), replies

    def deepest_in_play_m(self) -> float:
        """The deepest set-point stored, being stored or being uploaded (see MissionServer)."""
        return self._server.deepest_in_play_m()

    def mission_current(self) -> Message:
        return self._server.mission_current(self._status())

    def _status(self) -> CurrentStatus:
        seq, state = self.vehicle.mission_state()
        return CurrentStatus(seq, int(getattr(mavlink2, f"MISSION_STATE_{state.name}")))

    def tasks(self) -> list[Task]:
        return [self._run()]

    async def _run(self) -> None:
        """The protocol's timers, and each accepted mission written, then acknowledged."""
        while True:
            with contextlib.suppress(TimeoutError):  # asyncio.timeout: see sitl/board.py
                async with asyncio.timeout(POLL_S):
                    await self._wake.wait()
            self._wake.clear()
            server = self._server
            self.ground.send(self._replies(Answer(server.poll(time.monotonic()))))
            storing = server.storing
            if storing is None:
                continue
            error: str | None = None
            try:
                max_depth_m = self.params.strictest_max_depth_m()
                await self.writer.write(self.store.replace, storing.items, max_depth_m)
            except (OSError, MissionError) as exc:
                error = str(exc)
            self.ground.send(self._perform(server.stored(time.monotonic(), error))[0])
