"""What every mission file reader refuses, and the error it raises: a file too big or nested too
deep, too many items, no mission at all; and what the writers share: the placeholder home, the
current flag, the names of frames and commands, the first field two missions differ in."""

from __future__ import annotations

import math
from dataclasses import fields, replace
from pathlib import Path

from autopilot.errors import ConfigError, MissionError
from autopilot.mavlink.dialect import delphin as mavlink
from autopilot.mavlink.mission_items import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAX_ITEMS,
    MissionItem,
    is_home,
)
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
    rest = without_home(items)[1]
    if not rest:
        what = "only a home position" if items else "no items"
        raise MissionFileError(
            file,
            f"{what}: no mission to upload (to clear the stored one: autopilot-mission clear)",
        )
    if all(item.command == MAV_CMD_DO_CHANGE_SPEED for item in rest):
        raise MissionFileError(file, "only speed changes: no set-point to fly at that speed")
    return items


def without_home(
    items: tuple[MissionItem, ...],
) -> tuple[MissionItem | None, tuple[MissionItem, ...]]:
    """(home item or None, the other items renumbered from 0)."""
    if items and is_home(items[0]):
        return items[0], tuple(replace(item, seq=i) for i, item in enumerate(items[1:]))
    return None, items


def is_placeholder_home(item: MissionItem) -> bool:
    """Item 0 in MAV_FRAME_GLOBAL at 0, 0, 0 with no params: the home line MAVProxy writes when
    it knows no home. A .waypoints file always begins with a home line (QGC and Mission Planner
    take line 0 as home whatever it is), while YAML and .plan, which carry no home item, imply
    this one; so the writers add it (.waypoints) or leave it out (YAML, .plan)."""
    return (
        is_home(item)
        and item.command == MAV_CMD_NAV_WAYPOINT
        and item.x == item.y == 0
        and item.z == 0.0
        and item.param1 == item.param2 == item.param3 == item.param4 == 0.0
        and item.autocontinue == 1
    )


def canonical_current(items: tuple[MissionItem, ...]) -> bool:
    """Whether item 0 alone is marked current, as YAML and QGC's .plan upload mark it."""
    return all(item.current == (1 if item.seq == 0 else 0) for item in items)


def current_problem(items: tuple[MissionItem, ...], format_name: str) -> str:
    """Why flags that are not :func:`canonical_current` cannot be written as ``format_name``."""
    odd = next(item for item in items if item.current != (1 if item.seq == 0 else 0))
    marked = "marked" if odd.current else "not marked"
    return (
        f"item {odd.seq} is {marked} current, but {format_name} marks item 0 alone, as "
        "QGroundControl uploads it; write .waypoints"
    )


def without_placeholder_home(items: tuple[MissionItem, ...]) -> tuple[MissionItem, ...]:
    """``items`` without a leading placeholder home, renumbered from 0; the first item becomes
    current if the home was (the current flags stay canonical)."""
    if not items or not is_placeholder_home(items[0]) or len(items) == 1:
        return items
    canonical = canonical_current(items)
    rest = tuple(replace(item, seq=i) for i, item in enumerate(items[1:]))
    return tuple(replace(x, current=1 if x.seq == 0 else 0) for x in rest) if canonical else rest


def with_placeholder_home(items: tuple[MissionItem, ...]) -> tuple[MissionItem, ...]:
    """``items`` behind a placeholder home when they have no home item, renumbered from 1."""
    if not items or is_home(items[0]):
        return items
    canonical = canonical_current(items)
    home = MissionItem(
        0,
        MAV_FRAME_GLOBAL,
        MAV_CMD_NAV_WAYPOINT,
        1 if canonical else 0,
        1,
        0.0,
        0.0,
        0.0,
        0.0,
        0,
        0,
        0.0,
    )
    rest = tuple(replace(item, seq=i + 1) for i, item in enumerate(items))
    return (home, *(replace(x, current=0) for x in rest)) if canonical else (home, *rest)


def frame_name(frame: int) -> str:
    """``3 (GLOBAL_RELATIVE_ALT)``."""
    entry = mavlink.enums["MAV_FRAME"].get(frame)
    return f"{frame} ({entry.name.removeprefix('MAV_FRAME_')})" if entry is not None else str(frame)


def command_name(command: int) -> str:
    """``16 (NAV_WAYPOINT)``."""
    entry = mavlink.enums["MAV_CMD"].get(command)
    return (
        f"{command} ({entry.name.removeprefix('MAV_CMD_')})" if entry is not None else str(command)
    )


def first_difference(a: tuple[MissionItem, ...], b: tuple[MissionItem, ...]) -> str | None:
    """Where ``b`` first differs from ``a`` (NaN equals NaN), in words, or None."""
    if len(a) != len(b):
        return f"{len(a)} items would read back as {len(b)}"
    for x, y in zip(a, b, strict=True):
        for f in fields(MissionItem):
            u, v = getattr(x, f.name), getattr(y, f.name)
            if u != v and not (_nan(u) and _nan(v)):
                return f"item {x.seq}: {f.name} {u} would read back as {v}"
    return None


def _nan(value: object) -> bool:
    return isinstance(value, float) and math.isnan(value)
