"""QGC WPL 110 mission files, as MAVProxy and Mission Planner save and send them: a header line,
then one item per line, home included as item 0."""

from __future__ import annotations

import math
import re
from pathlib import Path

from autopilot.errors import MissionError
from autopilot.mavlink.mission_items import MAV_CMD_NAV_WAYPOINT, MAX_ITEMS, MissionItem, float32
from autopilot_tools.ground.missionfile.checks import (
    MissionFileError,
    a_mission,
    read_mission_text,
    with_placeholder_home,
    without_home,
)
from autopilot_tools.ground.missionfile.numbertext import (
    DEG_E7,
    INT32_MAX,
    INT32_MIN,
    coordinate_text,
    float_text,
    has_location,
)

WPL_HEADER = "QGC WPL 110"
WPL_PREFIX = "QGC WPL"
_WPL_COLUMNS = (
    "seq",
    "current",
    "frame",
    "command",
    "param1",
    "param2",
    "param3",
    "param4",
    "x",
    "y",
    "z",
    "autocontinue",
)
_INTEGER = re.compile(r"[+-]?\d{1,10}")
_NUMBER = re.compile(r"[+-]?(\d+\.?\d*([eE][+-]?\d+)?|\.\d+([eE][+-]?\d+)?|nan|inf)", re.I)
_UINT_LIMITS = {"seq": 65535, "current": 255, "frame": 255, "command": 65535, "autocontinue": 255}


def parse_waypoints(text: str, file: str = "<text>") -> tuple[MissionItem, ...]:
    """Items from QGC WPL 110 text, as MAVProxy's ``wp load`` would send them."""
    lines = text.splitlines()
    if not lines or lines[0].strip() != WPL_HEADER:
        if lines and looks_like_wpl_item(lines[0]):
            reason = f"the header line {WPL_HEADER!r} is missing: line 1 is already an item"
            raise MissionFileError(file, reason, line=1)
        found = lines[0].strip()[:40] if lines else "an empty file"
        raise MissionFileError(file, f"expected the header {WPL_HEADER!r}, found {found!r}", line=1)
    items: list[MissionItem] = []
    for number, line in enumerate(lines[1:], start=2):
        if not line.strip() or line.startswith("#"):
            continue  # MAVProxy skips blank lines and keeps '#' lines as comments
        if len(items) == MAX_ITEMS:
            raise MissionFileError(file, f"more than {MAX_ITEMS} items", line=number)
        items.append(_wpl_item(line.split(), len(items), file, number))
    return tuple(items)


def looks_like_wpl_item(line: str) -> bool:
    """A line of twelve numbers: a waypoint line, as in a WPL file that lost its header."""
    values = line.split()
    return len(values) == len(_WPL_COLUMNS) and all(_NUMBER.fullmatch(v) for v in values)


def _wpl_item(values: list[str], index: int, file: str, line: int) -> MissionItem:
    if len(values) != len(_WPL_COLUMNS):
        raise MissionFileError(
            file,
            f"expected {len(_WPL_COLUMNS)} tab-separated values "
            f"({' '.join(_WPL_COLUMNS)}), found {len(values)}",
            line=line,
        )
    raw = dict(zip(_WPL_COLUMNS, values, strict=True))
    ints: dict[str, int] = {}
    for name, limit in _UINT_LIMITS.items():
        if not _INTEGER.fullmatch(raw[name]) or not 0 <= int(raw[name]) <= limit:
            raise MissionFileError(
                file,
                f"{name} must be an integer 0..{limit}, found {raw[name][:20]!r}",
                line=line,
            )
        ints[name] = int(raw[name])
    if ints["seq"] != index:
        raise MissionFileError(
            file, f"seq is {ints['seq']} but this is item {index} (items count from 0)", line=line
        )
    floats: dict[str, float] = {}
    for name in ("param1", "param2", "param3", "param4", "x", "y", "z"):
        try:
            floats[name] = float(raw[name])
        except ValueError:
            raise MissionFileError(
                file, f"{name} must be a number, found {raw[name][:20]!r}", line=line
            ) from None
    command = ints["command"]
    if index == 0 and command == 0:
        command = MAV_CMD_NAV_WAYPOINT  # Mission Planner's home line; MAVProxy does the same
    scale = DEG_E7 if has_location(command) else 1
    coordinates = {}
    for name in ("x", "y"):
        value = floats[name] * scale
        if not math.isfinite(value) or not INT32_MIN <= int(value) <= INT32_MAX:
            raise MissionFileError(
                file, f"{name} {raw[name][:20]} cannot be sent as an int32 (degE7)", line=line
            )
        coordinates[name] = int(value)
    return MissionItem(
        seq=index,
        frame=ints["frame"],
        command=command,
        current=ints["current"],
        autocontinue=ints["autocontinue"],
        param1=float32(floats["param1"]),
        param2=float32(floats["param2"]),
        param3=float32(floats["param3"]),
        param4=float32(floats["param4"]),
        x=coordinates["x"],
        y=coordinates["y"],
        z=float32(floats["z"]),
    )


def dump_waypoints(items: tuple[MissionItem, ...]) -> str:
    """QGC WPL 110 text for the items, one tab-separated line each, in the order given, behind
    a placeholder home line when they have no home item (QGC and Mission Planner take line 0 as
    the home position, whatever it holds: :func:`~.checks.is_placeholder_home`)."""
    if not without_home(items)[1]:
        raise MissionError("no mission items to write (the reader would refuse the file)")
    for index, item in enumerate(items):
        if item.seq != index:
            raise MissionError(f"item {index} has seq {item.seq}; items must count from 0")
    lines = [WPL_HEADER]
    for item in with_placeholder_home(items):
        location = has_location(item.command)
        x = coordinate_text(item.x) if location else str(item.x)
        y = coordinate_text(item.y) if location else str(item.y)
        fields = (
            str(item.seq),
            str(item.current),
            str(item.frame),
            str(item.command),
            float_text(item.param1),
            float_text(item.param2),
            float_text(item.param3),
            float_text(item.param4),
            x,
            y,
            float_text(item.z),
            str(item.autocontinue),
        )
        lines.append("\t".join(fields))
    return "\n".join(lines) + "\n"


def load_waypoints(path: str | Path) -> tuple[MissionItem, ...]:
    return a_mission(parse_waypoints(read_mission_text(path), str(path)), str(path))


def write_waypoints(path: str | Path, items: tuple[MissionItem, ...]) -> None:
    Path(path).write_text(dump_waypoints(items), encoding="utf-8")
