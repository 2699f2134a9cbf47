"""Hypothesis strategies for hostile MAVLink: real messages with wild fields, mutated frames, noise.

Structured: any message of the common dialect (and ours) with a correct length and CRC and a
random payload — so every bit pattern of every field, NaN and ±inf included — with float
specials, targets, command ids and indices patched in more often than chance would, the
header's sequence number, system and component ids random, as MAVLink 1 or 2, sometimes
truncated the way MAVLink 2 allows. The types a handler acts on are drawn half of the time.

Raw: such frames mutated the ways a wire or an attacker breaks them (bit flips, truncation,
junk appended, a wrong CRC, a wrong length byte, the other protocol's magic, signed-flag and
signature garbage, several frames glued together), and plain random bytes.
"""

from __future__ import annotations

import functools
import math
import re
import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from hypothesis import strategies as st

from autopilot.mavlink.dialect import delphin as mavlink2

Message = Any

GCS_TYPES = (
    "HEARTBEAT",
    "SET_MODE",
    "COMMAND_LONG",
    "COMMAND_INT",
    "PARAM_REQUEST_LIST",
    "PARAM_REQUEST_READ",
    "PARAM_SET",
    "MISSION_REQUEST_LIST",
    "MISSION_REQUEST",
    "MISSION_REQUEST_INT",
    "MISSION_COUNT",
    "MISSION_ITEM",
    "MISSION_ITEM_INT",
    "MISSION_ACK",
    "MISSION_CLEAR_ALL",
    "MISSION_SET_CURRENT",
    "MISSION_WRITE_PARTIAL_LIST",
    "MISSION_REQUEST_PARTIAL_LIST",
    "FILE_TRANSFER_PROTOCOL",
    "LOG_REQUEST_LIST",
    "LOG_REQUEST_DATA",
    "LOG_REQUEST_END",
    "LOG_ERASE",
    "SETUP_SIGNING",
)
"""What a ground-station link handles (and one it must never act on)."""
BOARD_TYPES = ("ATTITUDE", "SCALED_PRESSURE2", "ESC_STATUS", "SIM_STATE", "HEARTBEAT")
"""What the vehicle link reads from the board."""
COMMANDS = (400, 176, 300, 186, 224, 512, 520, 246, 0, 65535)
"""Arm, set mode, mission start, change altitude, set mission current, request message,
capabilities, reboot (unsupported), and the ends of the range."""

_CLASSES = {cls.msgname: cls for cls in mavlink2.mavlink_map.values()}
FLOAT32_MAX = 3.4028234663852886e38
_SPECIAL_FLOATS = (
    math.nan,
    math.inf,
    -math.inf,
    0.0,
    -0.0,
    1.0,
    -1.0,
    FLOAT32_MAX,
    -FLOAT32_MAX,
    1e-45,
    2.0**31,
    21196.0,
)
_TOKEN = re.compile(r"(\d*)([a-zA-Z?])")


@dataclass(frozen=True)
class Layout:
    """Where each field of one message type sits in its payload (pymavlink's wire order)."""

    msg_id: int
    crc_extra: int
    size: int
    offsets: dict[str, tuple[int, str]]
    """name → (offset, struct code) of scalar fields and the first element of arrays."""


def layout(cls: Any) -> Layout:
    fmt = cls.unpacker.format
    tokens = _TOKEN.findall(fmt[1:] if fmt[0] in "<>=!@" else fmt)
    offsets: dict[str, tuple[int, str]] = {}
    position = 0
    for name, (count, code) in zip(cls.ordered_fieldnames, tokens, strict=True):
        offsets[name] = (position, code)
        position += struct.calcsize("<" + count + code)
    return Layout(cls.id, cls.crc_extra, position, offsets)


LAYOUTS = {name: layout(cls) for name, cls in _CLASSES.items()}


def frame_bytes(
    lay: Layout, payload: bytes, system: int, component: int, seq: int, mavlink1: bool
) -> bytes:
    """A frame with a correct CRC around ``payload`` (MAVLink 2 trims trailing zeros)."""
    if mavlink1 and lay.msg_id < 256:
        payload = payload.ljust(lay.size, b"\0")[: lay.size]
        header = struct.pack("<BBBBBB", 0xFE, len(payload), seq, system, component, lay.msg_id)
    else:
        payload = payload.rstrip(b"\0") or b"\0"
        header = struct.pack(
            "<BBBBBBBHB",
            0xFD,
            len(payload),
            0,
            0,
            seq,
            system,
            component,
            lay.msg_id & 0xFFFF,
            lay.msg_id >> 16,
        )
    crc = mavlink2.x25crc(header[1:] + payload)
    crc.accumulate(bytes([lay.crc_extra]))
    return header + payload + struct.pack("<H", crc.crc)


def _patch(payload: bytearray, lay: Layout, name: str, value: Any) -> None:
    if name not in lay.offsets:
        return
    offset, code = lay.offsets[name]
    struct.pack_into("<" + code, payload, offset, value)


_BYTE = st.integers(0, 255)
_SMALL = st.integers(-1, 3)
_ZERO_OR_ONE = st.sampled_from((0, 1))
_COMMAND = st.sampled_from(COMMANDS)
_SPECIAL = st.sampled_from(_SPECIAL_FLOATS)
_NAMES = st.sampled_from(tuple(sorted(_CLASSES)))
_INDEX_FIELDS = ("seq", "count", "start_index", "end_index", "param_index")


@functools.cache
def _bytes_of(size: int) -> st.SearchStrategy[bytes]:
    return st.binary(min_size=size, max_size=size)


@functools.cache
def _floats_of(name: str) -> st.SearchStrategy[str] | None:
    floats = [f for f, (_, code) in LAYOUTS[name].offsets.items() if code == "f"]
    return st.sampled_from(floats) if floats else None


@functools.cache
def _one_of(names: tuple[str, ...]) -> st.SearchStrategy[str]:
    return st.sampled_from(names)


def _payload(draw: st.DrawFn, name: str) -> bytearray:
    """Random field values for message ``name``, biased toward what a handler acts on."""
    lay = LAYOUTS[name]
    payload = bytearray(draw(_bytes_of(lay.size)))
    bias = draw(_BYTE)  # one draw picks which fields get a value a handler cares about
    if bias & 0x01:
        _patch(payload, lay, "target_system", draw(_ZERO_OR_ONE))
        _patch(payload, lay, "target_component", draw(_ZERO_OR_ONE))
    if bias & 0x02:
        _patch(payload, lay, "command", draw(_COMMAND))
    if bias & 0x04:
        for field in _INDEX_FIELDS:
            if field in lay.offsets:
                value = draw(_SMALL)
                _patch(
                    payload, lay, field, value if lay.offsets[field][1].islower() else max(0, value)
                )
    floats = _floats_of(name)
    if floats is not None:
        for _ in range(bias >> 6):
            _patch(payload, lay, draw(floats), draw(_SPECIAL))
    if bias & 0x38 == 0x38:  # MAVLink 2 zero-fills what a short payload leaves out
        cut = draw(st.integers(0, lay.size))
        payload[cut:] = bytes(lay.size - cut)
    return payload


Header = Callable[[str, st.DrawFn], tuple[int, int]]
"""Picks (system, component) for a message type: how a test keeps some senders out."""


def any_source(_name: str, draw: st.DrawFn) -> tuple[int, int]:
    return draw(_BYTE), draw(_BYTE)


@st.composite
def frames(
    draw: st.DrawFn,
    preferred: tuple[str, ...],
    header: Header = any_source,
    fix: Callable[[str, bytearray, st.DrawFn], None] | None = None,
) -> bytes:
    """One well-formed frame of a random type; ``fix`` may edit the payload before framing."""
    name = draw(_one_of(preferred) if draw(st.booleans()) else _NAMES)
    lay = LAYOUTS[name]
    payload = _payload(draw, name)
    if fix is not None:
        fix(name, payload, draw)
    system, component = header(name, draw)
    return frame_bytes(lay, bytes(payload), system, component, draw(_BYTE), draw(st.booleans()))


def patch(name: str, payload: bytearray, field: str, value: Any) -> None:
    """Set one field of a payload drawn by :func:`payloads` (no-op when the type lacks it)."""
    _patch(payload, LAYOUTS[name], field, value)


def field(name: str, payload: bytes, field_name: str) -> Any:
    lay = LAYOUTS[name]
    offset, code = lay.offsets[field_name]
    return struct.unpack_from("<" + code, payload, offset)[0]


def _flip(data: bytes, positions: list[int]) -> bytes:
    out = bytearray(data)
    if not out:
        return data
    for position in positions:
        out[position % len(out)] ^= 1 << (position % 8)
    return bytes(out)


@st.composite
def mutated(draw: st.DrawFn, base: st.SearchStrategy[bytes]) -> bytes:
    """A well-formed frame broken in one or more of the ways wires and attackers break them."""
    frame = draw(base)
    for _ in range(draw(st.integers(1, 3))):
        how = draw(st.integers(0, 8))
        if how == 0:
            frame = _flip(frame, draw(st.lists(st.integers(0, 8 * len(frame)), min_size=1)))
        elif how == 1:
            frame = frame[: draw(st.integers(0, max(0, len(frame) - 1)))]
        elif how == 2:
            frame += draw(st.binary(min_size=1, max_size=64))
        elif how == 3 and len(frame) >= 3:  # wrong CRC (the last two bytes of an unsigned frame)
            frame = frame[:-2] + draw(st.binary(min_size=2, max_size=2))
        elif how == 4 and len(frame) >= 2:  # wrong length byte
            frame = frame[:1] + bytes([draw(st.integers(0, 255))]) + frame[2:]
        elif how == 5 and frame:  # the other protocol's magic
            frame = bytes([0xFE if frame[0] == 0xFD else 0xFD]) + frame[1:]
        elif how == 6 and len(frame) >= 3 and frame[0] == 0xFD:  # signed flag and garbage
            flags = draw(st.integers(0, 255)) | 0x01
            frame = frame[:2] + bytes([flags]) + frame[3:] + draw(st.binary(max_size=13))
        elif how == 7:  # glued to another frame
            frame += draw(base)
        else:  # junk in front
            frame = draw(st.binary(min_size=1, max_size=16)) + frame
    return frame


def noise() -> st.SearchStrategy[bytes]:
    """Random bytes, sometimes full of start markers, now and then the size of a jumbo datagram."""
    return st.one_of(
        st.binary(max_size=600),
        st.lists(st.sampled_from((0xFD, 0xFE, 0x00, 0xFF)), max_size=300).map(bytes),
        st.integers(1500, 60000).map(lambda n: bytes([0xFD, 0x09]) * (n // 2)),
    )
