"""The vehicle side of MAVLink FTP (FILE_TRANSFER_PROTOCOL), sans I/O: a read-only tree holding
ArduPilot's packed parameter file.

No sockets, clocks or asyncio: the service passes each decoded FILE_TRANSFER_PROTOCOL message
with the peer it came from (an opaque hashable) and the time, and sends what comes back, a list
of (message, peer) pairs. The tree is

=========================  ==================================================================
``/``                      one directory, ``@PARAM``
``@PARAM/param.pck``       the parameters in force, packed as ArduPilot serves them
                           (:mod:`autopilot.mavlink.param_pck`); ``?withdefaults=1`` adds
                           the config's defaults where they differ
=========================  ==================================================================

so a ground station that fetches the parameters over FTP before PARAM_REQUEST_LIST (MAVProxy
does, as from ArduPilot) is answered at once. The file is built from the parameter server's values
when it is opened (``param_file`` is asked, nothing is kept between sessions), so every read of
one session sees one set.

The protocol (mavlink.io "File Transfer Protocol"; ArduPilot's ``GCS_FTP.cpp`` where the spec is
silent): every reply carries the request's session and opcode, and its sequence number plus one;
a request repeated with the same bytes (its reply was lost) gets the same replies again. Sessions
are the client's own ids, as ArduPilot keeps them (MAVProxy picks its own; a client that takes
the id the ACK carries, as the spec has it, gets the one it sent), per peer and sender ids.
Answers:

====================================  ==========================================================
None                                  ACK
TerminateSession                      ACK; NAK InvalidSession if the session is not open
ResetSessions                         ACK, every session of the sender closed
ListDirectory                         ACK with entries from ``offset``; NAK EOF past the end,
                                      FileNotFound for a path that is not a directory here
OpenFileRO                            ACK with the file's size; NAK FileNotFound, Fail (the
                                      session is open already), NoSessionsAvailable,
                                      FailErrno EINVAL (an option other than withdefaults)
ReadFile, BurstReadFile               ACK(s) with data; NAK InvalidSession, EOF, InvalidDataSize
CalcFileCRC32                         ACK with the CRC-32 ArduPilot reports; NAK FileNotFound
CreateFile, WriteFile, RemoveFile,    NAK FileProtected: the tree is read-only (parameters
CreateDirectory, RemoveDirectory,     change with PARAM_SET)
OpenFileWO, TruncateFile, Rename
any other opcode                      NAK UnknownCommand
ACK, NAK sent to us                   not answered: they are replies, and answering them would
                                      let two servers bounce NAKs forever
====================================  ==========================================================

A payload ``size`` beyond the 239 data bytes is NAK InvalidDataSize whatever the opcode.

Bounds (docs/security.md): at most :data:`MAX_SESSIONS` open sessions, an idle one reclaimed
after :data:`SESSION_IDLE_S` and closed after :data:`SESSION_EXPIRY_S`; a burst is at most
:data:`MAX_BURST` packets; every reply comes out of one budget of :data:`REPLIES_PER_S` (burst
:data:`REPLY_BURST`), and a request that finds it empty is dropped as if lost on the link (the
client's retry brings it back), as ArduPilot drops requests its queue has no room for.
"""

from __future__ import annotations

import errno
import struct
import zlib
from collections import OrderedDict
from collections.abc import Callable, Hashable
from dataclasses import dataclass, replace
from typing import Any

from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.ratelimit import SendBudget

Message = Any
Outgoing = tuple[Message, Hashable]
ParamFile = Callable[[bool], bytes]
"""The packed parameter file, with the config's defaults or without."""

HEADER = struct.Struct("<HBBBBBxI")
"""seq_number, session, opcode, size, req_opcode, burst_complete, padding, offset."""
PAYLOAD_LEN = 251
DATA_LEN = PAYLOAD_LEN - HEADER.size
"""239 bytes of data after the 12-byte header."""

MAX_SESSIONS = 5
"""Open sessions, all peers together: ArduPilot's number (MAVProxy runs up to five at once)."""
SESSION_IDLE_S = 3.0
"""A session this long without a request may be reclaimed for a new one (ArduPilot's
FTP_SESSION_TIMEOUT)."""
SESSION_EXPIRY_S = 20.0
"""A session this long without a request is closed (ArduPilot's FTP_SESSION_KILL_TIMEOUT)."""
MAX_BURST = 16
"""Packets one BurstReadFile gets (3.8 kB): the client asks again for the rest."""
REPLIES_PER_S = 50.0
"""Every FTP reply to every peer together: 13 kB/s at most. A parameter fetch is 5-6 replies."""
REPLY_BURST = 20.0
MAX_REMEMBERED = 32
"""Last replies kept for repeated requests, one per (peer, sender, session)."""

PARAM_DIR = "@PARAM"
PARAM_FILE = "param.pck"
WITH_DEFAULTS = "withdefaults"

_READ_ONLY = frozenset(
    {
        mavlink2.MAV_FTP_OPCODE_CREATEFILE,
        mavlink2.MAV_FTP_OPCODE_WRITEFILE,
        mavlink2.MAV_FTP_OPCODE_REMOVEFILE,
        mavlink2.MAV_FTP_OPCODE_CREATEDIRECTORY,
        mavlink2.MAV_FTP_OPCODE_REMOVEDIRECTORY,
        mavlink2.MAV_FTP_OPCODE_OPENFILEWO,
        mavlink2.MAV_FTP_OPCODE_TRUNCATEFILE,
        mavlink2.MAV_FTP_OPCODE_RENAME,
    }
)
_REPLIES = frozenset({mavlink2.MAV_FTP_OPCODE_ACK, mavlink2.MAV_FTP_OPCODE_NAK})


@dataclass(frozen=True)
class Request:
    """One FTP payload, decoded."""

    seq: int
    session: int
    opcode: int
    size: int
    req_opcode: int
    burst_complete: int
    offset: int
    data: bytes

    @classmethod
    def decode(cls, payload: bytes) -> Request:
        raw = payload.ljust(PAYLOAD_LEN, b"\0")
        seq, session, opcode, size, req_opcode, burst, offset = HEADER.unpack_from(raw)
        return cls(seq, session, opcode, size, req_opcode, burst, offset, raw[HEADER.size :])

    def encode(self) -> list[int]:
        head = HEADER.pack(
            self.seq,
            self.session,
            self.opcode,
            self.size,
            self.req_opcode,
            self.burst_complete,
            self.offset,
        )
        return list((head + self.data).ljust(PAYLOAD_LEN, b"\0")[:PAYLOAD_LEN])


@dataclass
class _Session:
    content: bytes
    last_s: float


@dataclass(frozen=True)
class _Remembered:
    """The last request of a (peer, sender, session) and what it was answered."""

    request: bytes
    replies: list[Request]
    at_s: float


Sender = tuple[Hashable, int, int]
"""(peer, sender's system id, sender's component id)."""


def crc32(data: bytes) -> int:
    """The CRC-32 ArduPilot's CalcFileCRC32 reports: the reflected table from a zero seed, no
    final inversion (zlib's seeded with all ones and inverted back)."""
    return zlib.crc32(data, 0xFFFFFFFF) ^ 0xFFFFFFFF


class FtpServer:
    """See the module docstring."""

    def __init__(self, param_file: ParamFile) -> None:
        self._param_file = param_file
        self._sessions: dict[tuple[Sender, int], _Session] = {}
        self._remembered: OrderedDict[tuple[Sender, int], _Remembered] = OrderedDict()
        self._budget = SendBudget(REPLIES_PER_S, REPLY_BURST)

    @property
    def open_sessions(self) -> int:
        return len(self._sessions)

    def handle(self, msg: Message, peer: Hashable, now_s: float) -> list[Outgoing]:
        """Answer one FILE_TRANSFER_PROTOCOL message (anything else: no answer)."""
        if msg.get_type() != "FILE_TRANSFER_PROTOCOL":
            return []
        raw = bytes(msg.payload).ljust(PAYLOAD_LEN, b"\0")
        request = Request.decode(raw)
        if request.opcode in _REPLIES:
            return []
        self._expire(now_s)
        allowed = self._budget.available(now_s)
        if allowed < 1:
            return []  # lost on the link, as far as the client can tell: it asks again
        sender: Sender = (peer, msg.get_srcSystem(), msg.get_srcComponent())
        key = (sender, request.session)
        remembered = self._remembered.get(key)
        if remembered is not None and remembered.request == raw:
            replies = remembered.replies  # our reply was lost: the same again
        else:
            replies = self._answer(request, sender, now_s)
            self._remembered[key] = _Remembered(raw, replies, now_s)
            while len(self._remembered) > MAX_REMEMBERED:
                self._remembered.popitem(last=False)
        self._remembered.move_to_end(key)
        if len(replies) > allowed:  # the rest of the burst when the client asks for it
            replies = [*replies[: allowed - 1], replace(replies[allowed - 1], burst_complete=1)]
        self._budget.take(len(replies))
        return [(self._message(sender, reply), peer) for reply in replies]

    # ---- answers -------------------------------------------------------------------------
    def _answer(self, request: Request, sender: Sender, now_s: float) -> list[Request]:
        op = request.opcode
        if request.size > DATA_LEN:
            return [_nak(request, mavlink2.MAV_FTP_ERR_INVALIDDATASIZE)]
        if op == mavlink2.MAV_FTP_OPCODE_NONE:
            return [_ack(request)]
        if op == mavlink2.MAV_FTP_OPCODE_TERMINATESESSION:
            if self._sessions.pop((sender, request.session), None) is None:
                return [_nak(request, mavlink2.MAV_FTP_ERR_INVALIDSESSION)]
            return [_ack(request)]
        if op == mavlink2.MAV_FTP_OPCODE_RESETSESSION:
            for key in [k for k in self._sessions if k[0] == sender]:
                del self._sessions[key]
            return [_ack(request)]
        if op == mavlink2.MAV_FTP_OPCODE_LISTDIRECTORY:
            return [self._list(request)]
        if op == mavlink2.MAV_FTP_OPCODE_OPENFILERO:
            return [self._open(request, sender, now_s)]
        if op in (mavlink2.MAV_FTP_OPCODE_READFILE, mavlink2.MAV_FTP_OPCODE_BURSTREADFILE):
            return self._read(request, sender, now_s)
        if op == mavlink2.MAV_FTP_OPCODE_CALCFILECRC:
            defaults = self._file(request)
            if isinstance(defaults, Request):
                return [defaults]
            return [_ack(request, struct.pack("<I", crc32(self._param_file(defaults))))]
        if op in _READ_ONLY:
            return [_nak(request, mavlink2.MAV_FTP_ERR_FILEPROTECTED)]
        return [_nak(request, mavlink2.MAV_FTP_ERR_UNKNOWNCOMMAND)]

    def _list(self, request: Request) -> Request:
        path = _path(request)
        if isinstance(path, int):
            return _nak(request, path)
        directory = path.strip("/")
        if directory in ("", "."):
            entries = [f"D{PARAM_DIR}"]
        elif directory == PARAM_DIR:
            entries = [f"F{PARAM_FILE}\t{len(self._param_file(False))}"]
        else:
            return _nak(request, mavlink2.MAV_FTP_ERR_FILENOTFOUND)
        if request.offset >= len(entries):
            return _nak(request, mavlink2.MAV_FTP_ERR_EOF, offset=request.offset)
        data = b"".join(e.encode("ascii") + b"\0" for e in entries[request.offset :])
        return _ack(request, data, offset=request.offset)

    def _file(self, request: Request) -> bool | Request:
        """Whether the file a request names is wanted with defaults, or the NAK: checked before
        anything is built."""
        path = _path(request)
        if isinstance(path, int):
            return _nak(request, path)
        name, _, options = path.lstrip("/").partition("?")
        if name != f"{PARAM_DIR}/{PARAM_FILE}":
            return _nak(request, mavlink2.MAV_FTP_ERR_FILENOTFOUND)
        defaults = False
        for option in filter(None, options.split("&")):
            key, _, value = option.partition("=")
            if key != WITH_DEFAULTS or value not in ("0", "1"):
                return _nak(request, mavlink2.MAV_FTP_ERR_FAILERRNO, errno.EINVAL)
            defaults = value == "1"
        return defaults

    def _open(self, request: Request, sender: Sender, now_s: float) -> Request:
        key = (sender, request.session)
        if key in self._sessions:
            return _nak(request, mavlink2.MAV_FTP_ERR_FAIL)  # one file per session
        defaults = self._file(request)
        if isinstance(defaults, Request):
            return defaults
        if len(self._sessions) >= MAX_SESSIONS:
            idle = min(self._sessions, key=lambda k: self._sessions[k].last_s)
            if now_s - self._sessions[idle].last_s < SESSION_IDLE_S:
                return _nak(request, mavlink2.MAV_FTP_ERR_NOSESSIONSAVAILABLE)
            del self._sessions[idle]
        content = self._param_file(defaults)
        self._sessions[key] = _Session(content, now_s)
        return _ack(request, struct.pack("<I", len(content)))

    def _read(self, request: Request, sender: Sender, now_s: float) -> list[Request]:
        session = self._sessions.get((sender, request.session))
        if session is None:
            return [_nak(request, mavlink2.MAV_FTP_ERR_INVALIDSESSION)]
        session.last_s = now_s
        burst = request.opcode == mavlink2.MAV_FTP_OPCODE_BURSTREADFILE
        chunk = request.size or (DATA_LEN if burst else 0)  # a burst of size 0: the most
        if chunk == 0:
            return [_nak(request, mavlink2.MAV_FTP_ERR_INVALIDDATASIZE)]
        content, offset = session.content, request.offset
        if offset >= len(content):
            return [_nak(request, mavlink2.MAV_FTP_ERR_EOF, offset=offset)]
        if not burst:
            return [_ack(request, content[offset : offset + chunk], offset=offset)]
        replies: list[Request] = []
        while offset < len(content) and len(replies) < MAX_BURST:
            data = content[offset : offset + chunk]
            last = len(data) < chunk or len(replies) == MAX_BURST - 1
            replies.append(_ack(request, data, offset, len(replies), last))
            offset += len(data)
        if not replies[-1].burst_complete:  # the file ends on a chunk boundary
            replies.append(_nak(request, mavlink2.MAV_FTP_ERR_EOF, offset=offset, n=len(replies)))
        return replies

    def _expire(self, now_s: float) -> None:
        """Sessions, and replies remembered, older than :data:`SESSION_EXPIRY_S` are forgotten:
        a request repeated later is a new one (a restarted client reusing a session id)."""
        for key in [k for k, s in self._sessions.items() if now_s - s.last_s > SESSION_EXPIRY_S]:
            del self._sessions[key]
        for key in [k for k, r in self._remembered.items() if now_s - r.at_s > SESSION_EXPIRY_S]:
            del self._remembered[key]

    @staticmethod
    def _message(sender: Sender, reply: Request) -> Message:
        return mavlink2.MAVLink_file_transfer_protocol_message(
            0, sender[1], sender[2], reply.encode()
        )


def _path(request: Request) -> str | int:
    """The path a request names, or the NAK error when it names none."""
    raw = request.data[: request.size]
    if request.size == 0 or b"\0" in raw.rstrip(b"\0"):
        return int(mavlink2.MAV_FTP_ERR_INVALIDDATASIZE)
    try:
        return raw.rstrip(b"\0").decode("ascii")
    except UnicodeDecodeError:
        return int(mavlink2.MAV_FTP_ERR_FILENOTFOUND)


def _ack(
    request: Request, data: bytes = b"", offset: int = 0, n: int = 0, burst_complete: bool = False
) -> Request:
    return Request(
        (request.seq + 1 + n) & 0xFFFF,
        request.session,
        mavlink2.MAV_FTP_OPCODE_ACK,
        len(data),
        request.opcode,
        int(burst_complete),
        offset,
        data,
    )


def _nak(
    request: Request, error: int, detail: int | None = None, offset: int = 0, n: int = 0
) -> Request:
    data = bytes((error,)) if detail is None else bytes((error, detail))
    return Request(
        (request.seq + 1 + n) & 0xFFFF,
        request.session,
        mavlink2.MAV_FTP_OPCODE_NAK,
        len(data),
        request.opcode,
        0,
        offset,
        data,
    )
