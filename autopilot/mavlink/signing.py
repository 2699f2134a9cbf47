"""MAVLink 2 message signing on ground-station links: verify, sign, keep the timestamps.

The facts from the signing spec this follows: a signed frame has incompat flag 0x01 and 13 more
bytes, link id (1), timestamp (6, little-endian, 10 µs units since 2015-01-01 GMT) and the first
6 bytes of SHA-256(key + frame up to and including the timestamp). A stream is the tuple
(link id, system id, component id). A signed packet is discarded if its signature is wrong,
if its timestamp is not newer than the last one of its stream, or, for a stream not seen
before, if it is more than one minute behind the local timestamp. That minute is the rule for
a *new* stream only (the spec's timestamp rules; the C library checks it only where it adds a
stream): a stream once accepted goes on for as long as its timestamps increase, however far
behind the local timestamp they are, so a key holder that does not adopt the vehicle's
timestamps is never locked out for lagging. The local timestamp is replaced by a *correctly
signed* packet's when that is greater, and "must never be updated with the timestamp from an
incorrectly signed packet". It is stored at least once a minute, and on start the local
timestamp is the larger of the clock and the stored one.

Why not pymavlink's ``check_signature`` (2.4.50): it records the stream's timestamp *before* it
compares the signature. Anyone, without the key, can send one frame with a garbage signature
and a timestamp near 2^48 for the ground station's (link, system, component): pymavlink
rejects it, but every genuine frame of that stream is "old" from then on, and the ground
station is locked out (for good, once that timestamp is persisted). It also adds a stream
entry per forged tuple, 2^24 of them possible. So frames are checked here, on the raw bytes
pymavlink framed and CRC-checked, before any handler sees them; the link's decoders hold no
key. Only this module's table advances, only on a good signature.

Sans I/O: time comes in as an argument; the key file and the stored timestamps are the
service's (:mod:`autopilot.service.stores`).
"""

from __future__ import annotations

import enum
import hashlib
import hmac
import struct
from dataclasses import dataclass, field

from autopilot.mavlink.dialect import delphin as mavlink2

KEY_BYTES = 32
EPOCH_2015_S = 1420070400
"""The signing epoch, 2015-01-01 00:00 GMT, in Unix seconds (the spec's offset)."""
UNITS_PER_S = 100_000
"""Timestamp units: 10 µs."""
NEW_STREAM_WINDOW = 60 * UNITS_PER_S
"""A new stream may start at most one minute behind the local timestamp."""
TIMESTAMP_MAX = 2**48 - 1
SIGNATURE_BLOCK = 13
MAX_STREAMS = 64
"""Streams remembered; only correctly signed frames make one, so only key holders fill it. A
full table makes room by forgetting the stream heard from longest ago (see ``floor``); no
stream is forgotten for anything else."""
UNSIGNED_ALLOWED = frozenset({mavlink2.MAVLINK_MSG_ID_RADIO_STATUS})
"""What a signed link accepts without a signature: a telemetry radio's own RADIO_STATUS, which
the radio cannot sign (the spec's example) and the daemon only ever ignores. Nothing that
commands, changes the mission or the parameters, asks for a reply, or feeds a failsafe."""


class Verdict(enum.Enum):
    ACCEPTED = "accepted"
    UNSIGNED_ALLOWED = "unsigned, allowed"
    UNSIGNED = "unsigned"
    BAD_SIGNATURE = "bad signature"
    REPLAYED = "timestamp not newer than its stream's"
    STALE = "new stream more than a minute behind, or not after a forgotten one"

    @property
    def passes(self) -> bool:
        return self in (Verdict.ACCEPTED, Verdict.UNSIGNED_ALLOWED)


Stream = tuple[int, int, int]
"""(link id, system id, component id)."""


def clock_timestamp(wall_s: float) -> int:
    """The signing timestamp of a Unix time."""
    return max(0, min(TIMESTAMP_MAX, int((wall_s - EPOCH_2015_S) * UNITS_PER_S)))


def is_signed(frame: bytes | bytearray) -> bool:
    return len(frame) > 2 and frame[0] == mavlink2.PROTOCOL_MARKER_V2 and bool(frame[2] & 0x01)


def signature_of(key: bytes, frame: bytes | bytearray) -> bytes:
    """The 6 signature bytes of a signed frame (everything before them is hashed)."""
    return hashlib.sha256(key + bytes(frame[:-6])).digest()[:6]


def strip_signature(frame: bytes | bytearray) -> bytes:
    """The frame as if sent unsigned (for telemetry logs, as the spec asks); others unchanged."""
    if not is_signed(frame) or len(frame) < 12 + SIGNATURE_BLOCK:
        return bytes(frame)
    msg_id = frame[7] | frame[8] << 8 | frame[9] << 16
    cls = mavlink2.mavlink_map.get(msg_id)
    if cls is None:
        return bytes(frame)
    body = bytearray(frame[: -(SIGNATURE_BLOCK + 2)])
    body[2] &= 0xFE
    crc = mavlink2.x25crc(bytes(body[1:]))
    crc.accumulate(bytes([cls.crc_extra]))
    return bytes(body) + struct.pack("<H", crc.crc)


@dataclass
class SigningState:
    """The key, the local timestamp and every stream's last timestamp: one per vehicle."""

    key: bytes = field(repr=False)
    timestamp: int = 0
    streams: dict[Stream, int] = field(default_factory=dict)
    """Each stream's last accepted timestamp, in the order they were last heard (oldest first)."""
    floor: int = 0
    """The last timestamp of every stream forgotten so far, at most: a new stream must start
    after it. So forgetting a stream never lets its captured frames count as new again."""
    changed: bool = False
    """Something worth persisting happened since the last save."""

    def verify(self, frame: bytes | bytearray, msg_id: int) -> Verdict:
        """Judge one CRC-checked frame; only an ACCEPTED one advances any timestamp."""
        if not is_signed(frame):
            return Verdict.UNSIGNED_ALLOWED if msg_id in UNSIGNED_ALLOWED else Verdict.UNSIGNED
        if len(frame) < 12 + SIGNATURE_BLOCK or not hmac.compare_digest(
            bytes(frame[-6:]), signature_of(self.key, frame)
        ):
            return Verdict.BAD_SIGNATURE
        link_id = frame[-SIGNATURE_BLOCK]
        stamp = int.from_bytes(frame[-12:-6], "little")
        stream = (link_id, frame[5], frame[6])
        last = self.streams.get(stream)
        if last is None:
            if stamp + NEW_STREAM_WINDOW < self.timestamp or stamp <= self.floor:
                return Verdict.STALE
            if len(self.streams) >= MAX_STREAMS:
                self._forget(next(iter(self.streams)))  # the one heard from longest ago
        elif stamp <= last:
            return Verdict.REPLAYED
        else:
            del self.streams[stream]  # heard now: to the end of the order
        self.streams[stream] = stamp
        self.timestamp = max(self.timestamp, stamp)
        self.changed = True
        return Verdict.ACCEPTED

    def _forget(self, stream: Stream) -> None:
        self.floor = max(self.floor, self.streams.pop(stream))
        self.changed = True

    def screen(self, datagram: bytes | bytearray) -> Verdict | None:
        """A cheap look at the first frame of a raw datagram, before any parsing: UNSIGNED or
        BAD_SIGNATURE when it cannot be a key holder's, None when its signature is right.

        One hash; for datagrams from addresses that have not earned anything yet, so junk from
        strangers costs that rather than a parse (a replayed frame passes and is refused later).
        """
        if not is_signed(datagram) or len(datagram) < 10:
            return Verdict.UNSIGNED
        end = 12 + datagram[1] + SIGNATURE_BLOCK
        if len(datagram) < end or not hmac.compare_digest(
            bytes(datagram[end - 6 : end]), signature_of(self.key, datagram[:end])
        ):
            return Verdict.BAD_SIGNATURE
        return None

    def next_timestamp(self, wall_s: float) -> int:
        """The timestamp for the next frame sent: after every one before it, and not behind
        the clock (so a ground station that adopts it stays near real time)."""
        self.timestamp = min(TIMESTAMP_MAX, max(self.timestamp + 1, clock_timestamp(wall_s)))
        self.changed = True
        return self.timestamp
