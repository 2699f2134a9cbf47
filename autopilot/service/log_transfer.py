"""Logs over the link: the MAVLink log protocol's sans-IO server
(:mod:`autopilot.mavlink.log_server`) over the log directory, and all its disk work off the loop.

A ground station lists, downloads and erases the service's run logs (``run-*.csv``) and tlogs
(``flight-*.tlog``); nothing else in the directory is listed or touched. The directory is listed
(:func:`scan`), read (:func:`read_range`) and erased (:func:`remove`) in worker threads, so a
slow card never holds up a control sample, and the requests are taken one at a time in order.
A listing is reused for :data:`LISTING_FRESH_S`, so a flood of LOG_REQUEST_LISTs costs one scan
a second. The files being written now (:meth:`FlightLogs.writing`) are listed as they are when
listed and never erased.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import time
from collections import OrderedDict
from collections.abc import Callable, Hashable
from pathlib import Path
from typing import ClassVar

from autopilot.mavlink.links import Link
from autopilot.mavlink.log_server import (
    LAST_ID,
    REQUESTS,
    Erase,
    Listing,
    LogFile,
    LogServer,
    Read,
)
from autopilot.mavlink.messages import BROADCAST, Outgoing
from autopilot.mavlink.peers import Message, Peer
from autopilot.service.logs import EXTENSIONS, LOG_NAME, FlightLogs
from autopilot.service.parts import Part, Reply, Task

log = logging.getLogger(__name__)

LISTING_FRESH_S = 1.0
TICK_S = 0.01
"""How often transfers are continued: :data:`~autopilot.mavlink.log_server.BURST` per tick."""
MAX_QUEUED = 64
"""Requests waiting for the disk; more are dropped (a retrying ground station asks again)."""
MAX_PEERS = 64
QUIET_S = 3.0
"""A list or download goes on only while its ground station is heard: ground stations heartbeat
at 1 Hz, so three missed in a row end it (MAVProxy asks again for the rest once it is heard).
A request from a spoofed address buys at most this long of the budget toward it."""
PER_DATAGRAM = 10
"""LOG_ENTRY/LOG_DATA frames sent together: at most 1.3 kB, one Ethernet frame, so a download
costs a tenth of the datagrams (and a tenth of the system calls and of the receiver's buffer)."""


def scan(directory: Path | None, writing: frozenset[str]) -> Listing:
    """The run logs and tlogs in ``directory``, oldest first (by the stamp in their names, then
    the run log before the tlog of the same start); ``writing`` names those being written."""
    if directory is None:
        return ()
    found = []
    try:
        entries = list(os.scandir(directory))
    except FileNotFoundError:
        return ()
    for entry in entries:
        match = LOG_NAME.fullmatch(entry.name)
        if match is None or EXTENSIONS[match["kind"]] != entry.name.rsplit(".", 1)[1]:
            continue
        try:
            if not entry.is_file(follow_symlinks=False):
                continue
            stat = entry.stat(follow_symlinks=False)
        except FileNotFoundError:
            continue  # removed meanwhile
        order = (match["stamp"], int(match["n"] or 1), match["kind"] != "run")
        file = LogFile(entry.name, stat.st_size, int(stat.st_mtime), entry.name in writing)
        found.append((order, file))
    found.sort(key=lambda pair: pair[0])
    return tuple(file for _, file in found[-LAST_ID:])


def read_range(path: Path, offset: int, length: int) -> bytes:
    with open(path, "rb") as stream:
        stream.seek(offset)
        return stream.read(length)


def remove(
    directory: Path, names: tuple[str, ...]
) -> tuple[tuple[str, ...], tuple[tuple[str, str], ...]]:
    """Delete ``names``: (removed, (name, reason) of those that could not be)."""
    removed, failed = [], []
    for name in names:
        try:
            (directory / name).unlink(missing_ok=True)
            removed.append(name)
        except OSError as exc:
            failed.append((name, exc.strerror or str(exc)))
    return tuple(removed), tuple(failed)


class LogTransfer(Part):
    """See the module docstring. Its answers go out from its task, batched, not as replies."""

    handles: ClassVar[frozenset[str]] = frozenset(REQUESTS)

    def __init__(self, logs: FlightLogs, broadcast: Callable[[Message], None]) -> None:
        self._logs = logs
        self._broadcast = broadcast
        self._server = LogServer()
        self._peers: OrderedDict[Hashable, tuple[Link, Peer]] = OrderedDict()
        self._requests: asyncio.Queue[tuple[Hashable, Message]] = asyncio.Queue(MAX_QUEUED)
        self._wake = asyncio.Event()
        self._listing: tuple[float, Listing] | None = None

    @property
    def busy(self) -> bool:
        """Lists or downloads are under way."""
        return self._server.busy

    def handle(self, link: Link, peer: Peer, msg: Message) -> list[Reply]:
        if msg.get_type() not in REQUESTS:
            return []
        key = (link.name, peer.address)
        self._peers[key] = (link, peer)
        self._peers.move_to_end(key)
        while len(self._peers) > MAX_PEERS:
            self._peers.popitem(last=False)
        with contextlib.suppress(asyncio.QueueFull):
            self._requests.put_nowait((key, msg))
        return []

    def tasks(self) -> list[Task]:
        return [self._run()]

    async def _run(self) -> None:
        async with asyncio.TaskGroup() as group:
            group.create_task(self._take_requests(), name="log-requests")
            group.create_task(self._send(), name="log-transfers")

    async def _take_requests(self) -> None:
        server = self._server
        while True:
            key, msg = await self._requests.get()
            listing = None
            if server.needs_listing(msg, key):
                try:
                    listing = await self._list()
                except OSError as exc:
                    self._out(server.tell(f"logs unreadable: {exc.strerror or exc}", key))
                    continue
            self._out(server.handle(msg, key, listing))
            erase = server.take_erase()
            if erase is not None:
                await self._erase(erase)
            self._wake.set()

    async def _list(self) -> Listing:
        now = time.monotonic()
        if self._listing is not None and now - self._listing[0] < LISTING_FRESH_S:
            return self._listing[1]
        writing = frozenset(p.name for p in self._logs.writing())
        listing = await asyncio.to_thread(scan, self._logs.log_dir, writing)
        self._listing = (now, listing)
        return listing

    async def _erase(self, erase: Erase) -> None:
        self._listing = None
        directory = self._logs.log_dir
        removed: tuple[str, ...] = ()
        failed: tuple[tuple[str, str], ...] = ()
        if directory is not None and erase.names:
            removed, failed = await asyncio.to_thread(remove, directory, erase.names)
        log.info("logs erased over MAVLink: %s; kept %s", ", ".join(removed) or "none", erase.kept)
        self._out(self._server.erased(erase, removed, failed))

    async def _send(self) -> None:
        server = self._server
        while True:
            if not server.busy:
                await self._wake.wait()
                self._wake.clear()
            self._out(server.poll(time.monotonic(), self._alive))
            for read in server.take_reads():
                self._out(server.supply(read, *await self._read(read)))
            await asyncio.sleep(TICK_S)

    async def _read(self, read: Read) -> tuple[bytes | None, str | None]:
        directory = self._logs.log_dir
        if directory is None:
            return None, "no log directory"
        try:
            return await asyncio.to_thread(
                read_range, directory / read.name, read.offset, read.length
            ), None
        except OSError as exc:
            return None, f"read failed ({exc.strerror or exc})"

    def _alive(self, key: Hashable) -> bool:
        """Still heard: an accepted frame from the peer within :data:`QUIET_S`."""
        known = self._peers.get(key)
        if known is None:
            return False
        link, peer = known
        return link.peers.get(peer.address) is peer and link.now() - peer.last_accepted < QUIET_S

    def _out(self, outgoing: list[Outgoing]) -> None:
        by_peer: dict[Hashable, list[Message]] = {}
        for msg, key in outgoing:
            if key is BROADCAST:
                self._broadcast(msg)
            elif key in self._peers:
                by_peer.setdefault(key, []).append(msg)
        for key, msgs in by_peer.items():
            link, peer = self._peers[key]
            for start in range(0, len(msgs), PER_DATAGRAM):
                link.send_together(tuple(msgs[start : start + PER_DATAGRAM]), peer)
