"""UDP for a link: its socket, the configured ground station's lane, and the reading of a
socket's queue within a loop turn's budget.

A ``udpout`` link gives its target — the configured ground station — a socket of its own on the
same port (a *lane*: SO_REUSEPORT, connected to the target), so the kernel queues the
operator's datagrams apart from everyone else's and no flood from elsewhere can push its
heartbeats out. The shared socket is read until it is empty or :data:`DRAIN_S` has passed each
time it is ready.
"""

from __future__ import annotations

import asyncio
import logging
import socket
import time
from typing import Any

from autopilot.mavlink.frames import V1, V2, frames_in, reset_parser
from autopilot.mavlink.peers import Receiver

log = logging.getLogger(__name__)

DRAIN_ROUND = 64
"""Datagrams read from a UDP socket before handling them (and ranking them: see below)."""
DRAIN_S = 0.001
"""How long one readiness callback goes on reading the shared socket. Longer costs the control
loop (a socket read to its end under a flood leaves board samples unanswered: docs/security.md,
"Floods"); what is not read is left to the kernel, whose drops cost the loop nothing."""
LANE_DRAIN_S = 0.005
"""The configured ground station's own socket is read to the end (it holds only its traffic)."""
MAX_CROWD_FRAMES_PER_TURN = 64
"""Frames parsed per UDP readiness callback from peers other than the udpout target (pymavlink
decodes a frame in 15-70 µs, so a few milliseconds); their datagrams beyond are dropped."""
MAX_DATAGRAM_BYTES = 2048
"""A datagram carries whole frames of at most 280 bytes; a bigger one is not MAVLink traffic,
and parsing 64 KiB of noise would hold the event loop for tens of milliseconds."""


async def udp_socket(local: tuple[str, int], reuse_port: bool = False) -> socket.socket:
    """A non-blocking UDP socket bound to ``local`` (asyncio's own resolution of the host);
    ``reuse_port`` lets a lane (see :func:`open_lane`) share its port."""
    loop = asyncio.get_running_loop()
    infos = await loop.getaddrinfo(*local, type=socket.SOCK_DGRAM)
    if not infos:
        raise OSError(f"cannot resolve {local[0]}")
    family, kind, proto, _, address = infos[0]
    sock = socket.socket(family, kind, proto)
    try:
        sock.setblocking(False)
        if reuse_port and hasattr(socket, "SO_REUSEPORT"):
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
        sock.bind(address)
    except OSError:
        sock.close()
        raise
    return sock


async def open_lane(
    name: str, link: Receiver, sock: socket.socket, target: tuple[str, int]
) -> asyncio.DatagramTransport | None:
    """A second socket on the same port, connected to the udpout target: the kernel puts
    the target's datagrams in its queue, not in the one everyone else shares, so no flood
    from elsewhere can push the configured ground station's heartbeats out. None when there
    can be none (the ``name`` link logs why)."""
    loop = asyncio.get_running_loop()
    try:
        infos = await loop.getaddrinfo(*target, family=sock.family, type=socket.SOCK_DGRAM)
        lane = socket.socket(sock.family, socket.SOCK_DGRAM)
    except OSError as exc:
        log.warning("%s link: no lane for %s (%s)", name, target, exc)
        return None
    try:
        lane.setblocking(False)
        lane.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
        lane.bind(sock.getsockname())
        lane.connect(infos[0][4])
        transport, _ = await loop.create_datagram_endpoint(
            lambda: DatagramProtocol(link, lane, pinned=target), sock=lane
        )
    except (OSError, AttributeError) as exc:  # no SO_REUSEPORT here: one queue for all
        lane.close()
        log.warning("%s link: no lane for %s (%s)", name, target, exc)
        return None
    return transport


class DatagramProtocol(asyncio.DatagramProtocol):
    """asyncio's selector loop reads one datagram per readiness callback; this goes on reading
    the socket's queue in the same callback, in rounds of :data:`DRAIN_ROUND`, until it is
    empty or the callback's time is up (:data:`DRAIN_S`, :data:`LANE_DRAIN_S` for a lane). In a
    round the udpout target's datagrams are handled first and always; then those of peers that
    earned broadcasts; then the rest, within :data:`MAX_CROWD_FRAMES_PER_TURN` per callback."""

    def __init__(self, link: Receiver, sock: socket.socket, pinned: Any = None) -> None:
        self.link = link
        self.sock = sock
        self.pinned = pinned
        """A lane's peer: everything on this socket is from it."""

    def datagram_received(self, data: bytes, addr: Any) -> None:
        link = self.link
        deadline = time.perf_counter() + (LANE_DRAIN_S if self.pinned is not None else DRAIN_S)
        batch = [(data, self.pinned if self.pinned is not None else addr)]
        budget = MAX_CROWD_FRAMES_PER_TURN
        while True:
            empty = False
            while len(batch) < DRAIN_ROUND:
                try:
                    got, source = self.sock.recvfrom(MAX_DATAGRAM_BYTES + 1)
                except (BlockingIOError, InterruptedError):
                    empty = True
                    break
                except OSError:  # an ICMP error reported on the socket: keep reading
                    link.stats.tx_errors += 1
                    continue
                batch.append((got, self.pinned if self.pinned is not None else source))
            budget = self._round(batch, budget)
            if empty or time.perf_counter() > deadline:
                return  # what is left waits in the kernel's queue for the next loop turn
            batch = []

    def _round(self, batch: list[tuple[bytes, Any]], budget: int) -> int:
        """Handle what was read: the pinned peers' first, then the earned, then the rest."""
        peers = self.link.peers
        ranked: tuple[list[tuple[bytes, Any]], ...] = ([], [], [])
        for item in batch:
            known = peers.get(item[1])
            rank = 2 if known is None else 0 if known.pinned else 1 if known.earned else 2
            ranked[rank].append(item)
        now = self.link.now()
        for item in ranked[0]:
            self._one(*item, now, None)
        for item in (*ranked[1], *ranked[2]):
            budget = self._one(*item, now, budget)
        return budget

    def _one(self, data: bytes, addr: Any, now: float, budget: int | None) -> int:
        """Handle one datagram; returns what is left of the turn's frame budget. The checks
        go cheapest first: most of a flood is dropped before its frames are even counted."""
        link = self.link
        left = budget or 0
        if not data or data[0] not in (V1, V2):  # a MAVLink sender's datagram starts so
            link.stats.rx_errors += 1
            return left
        if len(data) > MAX_DATAGRAM_BYTES:
            link.stats.rx_dropped += 1
            return left
        if link.is_echo(data):
            link.stats.rx_echoes += 1  # costs nothing of the turn's budget
            return left
        peer = link.peers.get(addr)
        if not link.could_pay(peer, len(data), now):
            link.stats.rx_dropped += 1
            return left
        frames = frames_in(data)
        if budget is not None:
            if frames > budget:
                link.stats.rx_dropped += 1
                return left
            left = budget - frames
        if peer is None:
            peer = link.peer_for(addr)
        # A datagram holds whole frames. Parsing each from a clean state means a truncated
        # frame (or a forged length byte) cannot swallow the start of the peer's next datagram,
        # which on the board link would lose a sensor sample.
        reset_parser(peer.decoder)
        link.feed(peer, data, max(1, frames), now)
        return left

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable when the other end is not up yet: harmless, keep going.
        self.link.stats.tx_errors += 1
