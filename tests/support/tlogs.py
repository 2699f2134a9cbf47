"""Shared test support."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path


def tlog_records(path: Path) -> Iterator[tuple[float, bytes]]:
    """(time in s, frame) of every record of a tlog."""
    data = path.read_bytes()
    offset = 0
    while offset < len(data):
        stamp = int.from_bytes(data[offset : offset + 8], "big") / 1e6
        frame = data[offset + 8 :]
        length = 12 + frame[1] if frame[0] == 0xFD else 8 + frame[1]
        yield stamp, frame[:length]
        offset += 8 + length
