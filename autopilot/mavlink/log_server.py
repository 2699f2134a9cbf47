"""The vehicle side of the MAVLink log protocol, sans I/O, over the service's run logs and tlogs.

No sockets, clocks, asyncio or files: the service passes each decoded LOG_REQUEST_LIST,
LOG_REQUEST_DATA, LOG_REQUEST_END or LOG_ERASE with the peer it came from (an opaque hashable)
and sends what comes back, a list of (message, peer) pairs, the peer
:data:`~autopilot.mavlink.messages.BROADCAST` meaning every ground station. What needs the
disk the service does and hands in:

* the log directory's **listing** (:class:`LogFile`, oldest first), with every message for which
  :meth:`LogServer.needs_listing` says so. Log ids are the listing's positions, 1-based as the
  spec has them; a peer's ids stay those of the listing it was last sent, so that a download
  means the file the operator saw listed whatever was written or erased since;
* the **bytes** of a file range, when :meth:`LogServer.take_reads` asks for them, handed back with
  :meth:`LogServer.supply` (at most :data:`READ_CHUNK` at a time, read off the event loop);
* the **erase**: :meth:`LogServer.take_erase` names every listed file but the ones being written
  now, which are kept; once they are deleted, :meth:`LogServer.erased` says what was and was not
  in a STATUSTEXT to every ground station. LOG_ERASE has no acknowledgement of its own.

LOG_ENTRY and LOG_DATA go out from :meth:`LogServer.poll`, which the service calls regularly:

* LOG_REQUEST_LIST (start, end): LOG_ENTRY for ids max(start, 1) to min(end, number of logs),
  with num_logs and last_log_num the number of logs, time_utc the file's modification time and
  size its size when listed; an empty directory is one LOG_ENTRY with id 0 and num_logs 0
  (what ArduPilot sends and MAVProxy prints as "No logs"); a range with no log in it is a
  STATUSTEXT to the asker.
* LOG_REQUEST_DATA (id, ofs, count): LOG_DATA of up to 90 bytes from ofs on, up to ofs + count
  and the size listed. A packet of fewer than 90 bytes ends the log, one of 0 bytes where the
  log ends on a packet boundary or ofs is past it (ArduPilot's ``AP_Logger``; MAVProxy's
  ``log download`` finishes on it). A request for the log a peer is downloading queues its
  range (MAVProxy asks for the gaps it has, up to 20 at once); for another log it replaces the
  transfer. An id not in the peer's listing is a STATUSTEXT and ends its transfer.
* LOG_REQUEST_END: the peer's transfer and listing stop; nothing is sent.

Bounds (docs/security.md): LOG_ENTRY and LOG_DATA to all peers together come out of one budget
of :data:`MESSAGES_PER_S`; at most :data:`MAX_TRANSFERS` peers download at once and each queues
at most :data:`MAX_RANGES` ranges; a transfer or list goes on only while ``alive(peer)`` says
the peer is still heard (the service: an accepted frame within 3 s), so a request from a
spoofed address costs at most that long of the budget; at most :data:`MAX_LISTINGS` peers'
listings are remembered.
"""

from __future__ import annotations

import itertools
from collections import OrderedDict, deque
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from typing import Any

from autopilot.core.vehicle.events import Severity
from autopilot.errors import AutopilotError
from autopilot.mavlink import messages
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.messages import BROADCAST
from autopilot.mavlink.ratelimit import SendBudget

Message = Any
Outgoing = tuple[Message, Hashable]

DATA_LEN = 90
"""LOG_DATA.data: bytes per packet (common.xml)."""
MESSAGES_PER_S = 2000.0
"""LOG_ENTRY and LOG_DATA to every peer together: 180 kB/s of log, about 220 kB/s on the wire
(assumed: a tether or a surface Wi-Fi link, not a telemetry radio)."""
BURST = 40.0
"""At most this many go in one turn of the service's loop (about 1 ms of it)."""
READ_CHUNK = 64 * 1024
"""Bytes asked of the disk at a time: 728 packets, about 0.36 s of a transfer at full rate."""
MAX_TRANSFERS = 4
MAX_RANGES = 32
"""Ranges one peer's transfer queues; more requests for the same log wait for its next ask."""
MAX_LISTINGS = 16
LAST_ID = 0xFFFF
"""LOG_ENTRY.id is a uint16: the most logs a listing numbers."""

REQUESTS = frozenset({"LOG_REQUEST_LIST", "LOG_REQUEST_DATA", "LOG_REQUEST_END", "LOG_ERASE"})


@dataclass(frozen=True)
class LogFile:
    """A log in the directory, as it was listed."""

    name: str
    size: int
    time_utc: int
    """Modification time, seconds since 1970 (UTC)."""
    writing: bool
    """Being written now: listed and downloadable (up to its listed size), never erased."""


Listing = tuple[LogFile, ...]
"""Oldest first: log id n is ``listing[n - 1]``."""


@dataclass(frozen=True)
class Read:
    """Bytes the server needs: ``length`` of file ``name`` from ``offset``."""

    peer: Hashable
    name: str
    offset: int
    length: int
    ticket: int


@dataclass(frozen=True)
class Erase:
    """The files to delete for an erase, and those kept because they are being written."""

    names: tuple[str, ...]
    kept: tuple[str, ...]


@dataclass
class _Transfer:
    log_id: int
    file: LogFile
    ranges: deque[tuple[int, int]]
    """(next offset, end) of each range asked for, in order."""
    buffer: bytes = b""
    buffer_at: int = 0
    reading: int | None = None
    """The ticket of the read on its way, if any."""


@dataclass
class _ListJob:
    listing: Listing
    next_id: int
    last_id: int


@dataclass
class _Pending:
    lists: dict[Hashable, _ListJob] = field(default_factory=dict)
    transfers: dict[Hashable, _Transfer] = field(default_factory=dict)


class LogServer:
    """See the module docstring."""

    def __init__(self) -> None:
        self._listings: OrderedDict[Hashable, Listing] = OrderedDict()
        self._pending = _Pending()
        self._reads: list[Read] = []
        self._tickets = itertools.count(1)
        self._erase: Erase | None = None
        self._budget = SendBudget(MESSAGES_PER_S, BURST)
        self._statustext_id = 0

    @property
    def busy(self) -> bool:
        """Listings or transfers are under way: :meth:`poll` has work."""
        return bool(self._pending.lists or self._pending.transfers)

    def needs_listing(self, msg: Message, peer: Hashable) -> bool:
        """Whether ``msg`` must be handed in with a fresh listing of the directory."""
        kind = msg.get_type()
        if kind in ("LOG_REQUEST_LIST", "LOG_ERASE"):
            return True
        return kind == "LOG_REQUEST_DATA" and peer not in self._listings

    # ---- requests ------------------------------------------------------------------------
    def handle(
        self, msg: Message, peer: Hashable, listing: Listing | None = None
    ) -> list[Outgoing]:
        """Take one request; what it asks for goes out from :meth:`poll`."""
        kind = msg.get_type()
        if kind not in REQUESTS:
            return []
        if listing is None and self.needs_listing(msg, peer):
            raise AutopilotError(f"{kind} needs the log directory's listing")
        if kind == "LOG_REQUEST_END":
            self._pending.lists.pop(peer, None)
            self._pending.transfers.pop(peer, None)
            return []
        if kind == "LOG_ERASE":
            return self._request_erase(peer, listing or ())
        if listing is not None:
            self._listings[peer] = listing
            self._listings.move_to_end(peer)
            while len(self._listings) > MAX_LISTINGS:
                self._listings.popitem(last=False)
        known = self._listings[peer]
        if kind == "LOG_REQUEST_LIST":
            return self._request_list(peer, known, int(msg.start), int(msg.end))
        return self._request_data(peer, known, int(msg.id), int(msg.ofs), int(msg.count))

    def _request_list(
        self, peer: Hashable, listing: Listing, start: int, end: int
    ) -> list[Outgoing]:
        if not listing:
            self._pending.lists.pop(peer, None)
            return [(mavlink2.MAVLink_log_entry_message(0, 0, 0, 0, 0), peer)]
        first, last = max(start, 1), min(end, len(listing))
        if first > last:
            self._pending.lists.pop(peer, None)
            return self.tell(f"no logs {start}..{end} (logs 1..{len(listing)})", peer)
        self._pending.lists[peer] = _ListJob(listing, first, last)
        return []

    def _request_data(
        self, peer: Hashable, listing: Listing, log_id: int, offset: int, count: int
    ) -> list[Outgoing]:
        transfers = self._pending.transfers
        if not 1 <= log_id <= len(listing):
            transfers.pop(peer, None)
            known = f"logs 1..{len(listing)}" if listing else "no logs listed"
            return self.tell(f"no log {log_id} ({known})", peer)
        file = listing[log_id - 1]
        transfer = transfers.get(peer)
        if transfer is not None and transfer.log_id == log_id and transfer.file == file:
            if len(transfer.ranges) < MAX_RANGES:
                transfer.ranges.append((offset, offset + count))
            return []
        if transfer is None and len(transfers) >= MAX_TRANSFERS:
            return self.tell(f"log {log_id} not sent: {MAX_TRANSFERS} downloads under way", peer)
        transfers[peer] = _Transfer(log_id, file, deque([(offset, offset + count)]))
        return []

    def _request_erase(self, peer: Hashable, listing: Listing) -> list[Outgoing]:
        if self._erase is not None:
            return self.tell("logs: an erase is under way", peer)
        names = tuple(f.name for f in listing if not f.writing)
        kept = tuple(f.name for f in listing if f.writing)
        self._erase = Erase(names, kept)
        self._listings.clear()  # every id changes: a download must be listed again
        return []

    def take_erase(self) -> Erase | None:
        """The erase to do now, if one was asked for; then call :meth:`erased`."""
        erase, self._erase = self._erase, None
        return erase

    def erased(
        self, erase: Erase, removed: tuple[str, ...], failed: tuple[tuple[str, str], ...]
    ) -> list[Outgoing]:
        """The erase is done: ``removed`` names, ``failed`` (name, reason) pairs; the report."""
        text = f"logs erased: {len(removed)}"
        if erase.kept:
            text += f"; kept {len(erase.kept)} being written: {', '.join(erase.kept)}"
        out = self.tell(text, BROADCAST, Severity.INFO)
        for name, reason in failed:
            out += self.tell(f"log {name} not erased: {reason}", BROADCAST)
        return out

    # ---- what goes out -------------------------------------------------------------------
    def poll(self, now_s: float, alive: Callable[[Hashable], bool]) -> list[Outgoing]:
        """LOG_ENTRY and LOG_DATA due now, within the budget, a message per peer in turn."""
        pending = self._pending
        for peer in [p for p in pending.lists if not alive(p)]:
            del pending.lists[peer]
        for peer in [p for p in pending.transfers if not alive(p)]:
            del pending.transfers[peer]
        allowed = self._budget.available(now_s)
        out: list[Outgoing] = []
        while len(out) < allowed:
            turn = len(out)
            for peer in list(pending.lists):
                if len(out) < allowed:
                    out.append((self._next_entry(peer), peer))
            for peer in list(pending.transfers):
                if len(out) < allowed and (msg := self._next_data(peer)) is not None:
                    out.append((msg, peer))
            if len(out) == turn:
                break
        self._budget.take(len(out))
        return out

    def _next_entry(self, peer: Hashable) -> Message:
        job = self._pending.lists[peer]
        file, count = job.listing[job.next_id - 1], len(job.listing)
        msg = mavlink2.MAVLink_log_entry_message(
            job.next_id, count, count, file.time_utc, file.size
        )
        job.next_id += 1
        if job.next_id > job.last_id:
            del self._pending.lists[peer]
        return msg

    def _next_data(self, peer: Hashable) -> Message | None:
        transfer = self._pending.transfers[peer]
        offset, end = transfer.ranges[0]
        n = max(0, min(DATA_LEN, end - offset, transfer.file.size - offset))
        start = offset - transfer.buffer_at
        if n and not (start >= 0 and start + n <= len(transfer.buffer)):
            if transfer.reading is None:
                ticket = next(self._tickets)
                transfer.reading = ticket
                length = min(READ_CHUNK, transfer.file.size - offset, end - offset)
                self._reads.append(Read(peer, transfer.file.name, offset, length, ticket))
            return None
        data = transfer.buffer[start : start + n] if n else b""
        if n < DATA_LEN or offset + n >= end:
            transfer.ranges.popleft()
            if not transfer.ranges:
                del self._pending.transfers[peer]
        else:
            transfer.ranges[0] = (offset + n, end)
        return mavlink2.MAVLink_log_data_message(
            transfer.log_id, offset, n, list(data.ljust(DATA_LEN, b"\0"))
        )

    def take_reads(self) -> list[Read]:
        """The file ranges to read now, each to be handed back with :meth:`supply`."""
        reads, self._reads = self._reads, []
        return reads

    def supply(self, read: Read, data: bytes | None, error: str | None = None) -> list[Outgoing]:
        """The bytes of ``read`` (``data``), or why there are none (``error``)."""
        transfer = self._pending.transfers.get(read.peer)
        if transfer is None or transfer.reading != read.ticket:
            return []  # that transfer ended or was replaced meanwhile
        transfer.reading = None
        if error is None and data is not None and len(data) < read.length:
            got = read.offset + len(data)
            error = f"shorter than listed ({got} of {transfer.file.size} bytes)"
        if error is not None or data is None:
            del self._pending.transfers[read.peer]
            return self.tell(f"log {transfer.log_id} {read.name}: {error}", read.peer)
        transfer.buffer, transfer.buffer_at = data, read.offset
        return []

    def tell(
        self, text: str, peer: Hashable, severity: Severity = Severity.WARNING
    ) -> list[Outgoing]:
        """A STATUSTEXT to ``peer`` (MAVLink 2 chunks when longer than one carries)."""
        self._statustext_id = self._statustext_id % 255 + 1
        chunks = messages.statustext_chunks(severity, text, self._statustext_id)
        return [(chunk, peer) for chunk in chunks]
