"""The mission protocol in the service: the sans-IO server, its peers, and the store's writes.

:class:`~autopilot.mavlink.mission_server.MissionServer` decides every answer; this part feeds
it messages and the time, sends what it returns to the right ground station, and writes an
accepted mission to the state directory in a worker thread (:class:`~.stores.DiskWriter`), so
a slow disk never holds up the control samples; the server acknowledges the upload once the
write is done. The mission then replaces the vehicle's plan (:meth:`Vehicle.replace_mission`).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections import OrderedDict
from collections.abc import Callable, Hashable

from autopilot.core.vehicle.flight import upload_refusal
from autopilot.core.vehicle.mission import MissionItem, setpoints
from autopilot.errors import MissionError
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.links import Link
from autopilot.mavlink.mission_server import MissionServer
from autopilot.mavlink.mission_state import BROADCAST, CurrentStatus, Outgoing
from autopilot.mavlink.peers import Message, Peer
from autopilot.service.stores import DiskWriter, MissionStore
from autopilot.service.vehicle import Vehicle

log = logging.getLogger(__name__)

POLL_S = 0.05
"""Mission protocol timers (250 ms re-requests) need a finer tick than the 1 Hz streams."""
MAX_PEERS = 64
"""Conversation partners remembered for replies; the least recently heard goes first."""


class Missions:
    """See the module docstring."""

    def __init__(
        self,
        vehicle: Vehicle,
        ids: tuple[int, int],
        store: MissionStore,
        items: tuple[MissionItem, ...],
        writer: DiskWriter,
        broadcast: Callable[[Message], None],
        max_depth_m: Callable[[], float],
    ) -> None:
        """``items`` is the stored mission (already the vehicle's plan); ``ids`` the vehicle's
        (system, component); ``max_depth_m()`` the deepest set-point allowed now."""
        self.vehicle = vehicle
        self.store = store
        self.writer = writer
        self._broadcast = broadcast
        self._max_depth_m = max_depth_m
        self._peers: OrderedDict[Hashable, tuple[Link, Peer]] = OrderedDict()
        self._wake = asyncio.Event()
        self._server = MissionServer(
            ids[0],
            ids[1],
            items,
            max_depth_m,
            upload_allowed=lambda: upload_refusal(vehicle.flight),
            on_mission_replaced=self._replaced,
            set_current=lambda seq: vehicle.set_current(seq).accepted,
            current_status=self._status,
        )

    def handle(self, link: Link, peer: Peer, msg: Message) -> None:
        key = (link.name, peer.address)
        self._peers[key] = (link, peer)
        self._peers.move_to_end(key)
        while len(self._peers) > MAX_PEERS:
            self._peers.popitem(last=False)
        self.send(self._server.handle(msg, key, time.monotonic()))
        if self._server.storing is not None:
            self._wake.set()

    def send(self, outgoing: list[Outgoing]) -> None:
        for msg, key in outgoing:
            if key is BROADCAST:
                self._broadcast(msg)
            elif key in self._peers:
                link, peer = self._peers[key]
                link.send(msg, peer)

    def set_current_command(self, seq: float, reset: float) -> int:
        """MAV_CMD_DO_SET_MISSION_CURRENT: the MAV_RESULT (messages go out here)."""
        result, outgoing = self._server.set_current_command(seq, reset)
        self.send(outgoing)
        return result

    def deepest_in_play_m(self) -> float:
        """The deepest set-point stored, being stored or being uploaded (see MissionServer)."""
        return self._server.deepest_in_play_m()

    def mission_current(self) -> Message:
        return self._server.mission_current()

    def _status(self) -> CurrentStatus:
        seq, state = self.vehicle.mission_state()
        return CurrentStatus(seq, int(getattr(mavlink2, f"MISSION_STATE_{state.name}")))

    def _replaced(self, items: tuple[MissionItem, ...]) -> None:
        self.vehicle.replace_mission(setpoints(items), len(items))

    async def run(self) -> None:
        """The protocol's timers, and each accepted mission written, then acknowledged."""
        while True:
            with contextlib.suppress(TimeoutError):  # asyncio.timeout: see sitl/board.py
                async with asyncio.timeout(POLL_S):
                    await self._wake.wait()
            self._wake.clear()
            server = self._server
            self.send(server.poll(time.monotonic()))
            storing = server.storing
            if storing is None:
                continue
            error: str | None = None
            try:
                await self.writer.write(self.store.replace, storing.items, self._max_depth_m())
            except (OSError, MissionError) as exc:
                error = str(exc)
            self.send(server.stored(time.monotonic(), error))
