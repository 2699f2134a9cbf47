"""What every mission file reader refuses, and the error it raises: a file too big or nested too
deep, too many items, no mission at all."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from autopilot.errors import ConfigError, MissionError
from autopilot.mavlink.mission_items import MAX_ITEMS, MissionItem, is_home
from autopilot.typedyaml.reading import read_text

MAX_FILE_BYTES = 4 << 20
"""4 MiB: a .plan of MAX_ITEMS items as QGC indents it is about 0.6 MiB."""
MAX_NESTING = 32
"""A .plan nests 5 deep, a YAML mission 3."""


class MissionFileError(MissionError):
    """A mission file is unreadable or malformed: names the file, the line or field, and why."""

    def __init__(
        self, file: str, reason: str, *, line: int | None = None, field: str | None = None
    ) -> None:
        self.file = file
        self.reason = reason
        self.line = line
        self.field = field
        where = file if line is None else f"{file}:{line}"
        super().__init__(f"{where}: {field}: {reason}" if field else f"{where}: {reason}")


def read_mission_text(path: str | Path) -> str:
    try:
        return read_text(path, MAX_FILE_BYTES)  # Mission Planner may write a BOM: it is dropped
    except ConfigError as exc:
        raise MissionFileError(str(path), exc.reason) from None


def too_many(count: int) -> str:
    return f"{count} items; the vehicle stores at most {MAX_ITEMS}"


def a_mission(items: tuple[MissionItem, ...], file: str) -> tuple[MissionItem, ...]:
    """The items of a mission file, if there is a mission in it (not nothing, not home alone)."""
    if not without_home(items)[1]:
        what = "only a home position" if items else "no items"
        raise MissionFileError(
            file,
            f"{what}: no mission to upload (to clear the stored one: autopilot-mission clear)",
        )
    return items


def without_home(
    items: tuple[MissionItem, ...],
) -> tuple[MissionItem | None, tuple[MissionItem, ...]]:
    """(home item or None, the other items renumbered from 0)."""
    if items and is_home(items[0]):
        return items[0], tuple(replace(item, seq=i) for i, item in enumerate(items[1:]))
    return None, items
