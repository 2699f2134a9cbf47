"""ArduPilot's packed parameter file, ``@PARAM/param.pck``, as ground stations fetch it over FTP.

The layout is ArduPilot's (``libraries/AP_Filesystem/AP_Filesystem_Param.cpp``), which ground
stations parse (MAVProxy's ``param ftp``, ``MAVProxy/modules/lib/param_ftp.py``), all
little-endian:

* a header of three uint16: the magic (:data:`MAGIC`, or :data:`MAGIC_WITH_DEFAULTS` when the
  file carries defaults), the number of parameters in the file and the total;
* per parameter, in the order of the parameter protocol's indices: a byte of type (low nibble:
  :data:`TYPE_INT32` or :data:`TYPE_FLOAT`) and flags (high nibble, bit 0: a default follows the
  value), a byte of name lengths (low nibble: bytes shared with the previous name, 0..15; high
  nibble: the remaining length − 1, 0..15), the remaining name bytes, the value, and the default
  when flagged (only where it differs from the value).

ArduPilot may insert zero bytes before an entry so that a value never straddles the reads of a
transfer that regenerates the file as it goes; this file is built whole when it is opened, so it
has none. Values are what PARAM_VALUE carries: a float parameter as float32, an integer one as
int32 (it travels in PARAM_VALUE as that integer in the float field).
"""

from __future__ import annotations

import struct
from collections.abc import Iterable
from dataclasses import dataclass

MAGIC = 0x671B
MAGIC_WITH_DEFAULTS = 0x671C
TYPE_INT32 = 3
TYPE_FLOAT = 4
FLAG_DEFAULT = 0x1
NAME_MAX = 16
"""MAVLink's parameter names are at most 16 bytes; the format's nibbles hold no more."""
COMMON_MAX = 15

_FORMATS = {TYPE_INT32: "<i", TYPE_FLOAT: "<f"}


@dataclass(frozen=True)
class PackedParam:
    """One parameter as the file carries it."""

    name: str
    integer: bool
    value: float
    default: float


def _encode(integer: bool, value: float) -> tuple[int, bytes]:
    kind = TYPE_INT32 if integer else TYPE_FLOAT
    return kind, struct.pack(_FORMATS[kind], round(value) if integer else value)


def pack(params: Iterable[PackedParam], with_defaults: bool) -> bytes:
    """The file for ``params``, in order; defaults only if ``with_defaults``."""
    entries = []
    previous = b""
    for p in params:
        name = p.name.encode("ascii")
        if not 0 < len(name) <= NAME_MAX:
            raise ValueError(f"parameter name {p.name!r}: 1 to {NAME_MAX} ASCII bytes")
        shared = next(
            (i for i, (a, b) in enumerate(zip(name, previous, strict=False)) if a != b),
            min(len(name), len(previous)),
        )
        common = min(shared, len(name) - 1, COMMON_MAX)
        rest = name[common:]
        kind, value = _encode(p.integer, p.value)
        _, default = _encode(p.integer, p.default)
        flags = FLAG_DEFAULT if with_defaults and default != value else 0
        entries.append(
            bytes((kind | flags << 4, common | (len(rest) - 1) << 4))
            + rest
            + value
            + (default if flags else b"")
        )
        previous = name
    magic = MAGIC_WITH_DEFAULTS if with_defaults else MAGIC
    return struct.pack("<HHH", magic, len(entries), len(entries)) + b"".join(entries)
