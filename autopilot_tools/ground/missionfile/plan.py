"""QGroundControl .plan mission files: ``mission.items`` of SimpleItem, home as
``mission.plannedHomePosition``, read as QGC sends them to a non-ArduPilot vehicle."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

from autopilot.errors import MissionError
from autopilot.mavlink.mission_items import (
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_FRAME_MISSION,
    MAX_ITEMS,
    MissionItem,
    as_transmitted,
    float32,
    is_home,
)
from autopilot_tools.ground.missionfile.checks import (
    MAX_NESTING,
    MissionFileError,
    a_mission,
    canonical_current,
    current_problem,
    first_difference,
    frame_name,
    read_mission_text,
    too_many,
    without_placeholder_home,
)
from autopilot_tools.ground.missionfile.numbertext import (
    DEG_E7,
    INT32_MAX,
    INT32_MIN,
    coordinate_text,
    float_text,
)

MAV_FRAME_GLOBAL_INT = 5
MAV_FRAME_GLOBAL_TERRAIN_ALT = 10
MAV_FRAME_GLOBAL_TERRAIN_ALT_INT = 11

PLAN_ALTITUDE_MODE_FRAMES = {
    1: MAV_FRAME_GLOBAL_RELATIVE_ALT,
    2: MAV_FRAME_GLOBAL,
    4: MAV_FRAME_GLOBAL_TERRAIN_ALT,
}
"""QGC's AltitudeMode → the frame it sends: Relative, Absolute (AMSL), Terrain frame."""
PLAN_FRAME_ALTITUDE_MODES = {frame: mode for mode, frame in PLAN_ALTITUDE_MODE_FRAMES.items()}
PLAN_FRAMES_WITHOUT_INT = {
    MAV_FRAME_GLOBAL_INT: MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: MAV_FRAME_GLOBAL_TERRAIN_ALT,
}
"""QGC edits only the non-_INT global frames and converts the _INT ones on download."""
PLAN_FIRMWARE_TYPE = 0  # MAV_AUTOPILOT_GENERIC, what the vehicle reports
PLAN_VEHICLE_TYPE = 12  # MAV_TYPE_SUBMARINE
PLAN_CRUISE_SPEED_M_S = 15.0  # QGC's defaults; unused by this vehicle
PLAN_HOVER_SPEED_M_S = 5.0


class _Json:
    """Typed access to parsed JSON; every failure names the field path."""

    def __init__(self, file: str) -> None:
        self.file = file

    def fail(self, path: str, reason: str) -> MissionFileError:
        return MissionFileError(self.file, reason, field=path)

    def get(self, obj: dict[str, Any], key: str, path: str) -> Any:
        if key not in obj:
            raise self.fail(f"{path}.{key}" if path else key, "missing required field")
        return obj[key]

    def object(self, value: Any, path: str) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(path, f"expected an object, found {_json_kind(value)}")
        return value

    def list(self, value: Any, path: str) -> list[Any]:
        if not isinstance(value, list):
            raise self.fail(path, f"expected a list, found {_json_kind(value)}")
        return value

    def integer(self, value: Any, path: str, low: int, high: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise self.fail(path, f"expected an integer {low}..{high}, found {_json_kind(value)}")
        return value

    def number(self, value: Any, path: str, *, null_is_nan: bool = False) -> float:
        if value is None and null_is_nan:
            return math.nan  # QGC writes NaN (e.g. "yaw: keep heading") as null
        if isinstance(value, bool) or not isinstance(value, int | float):
            expected = "a number or null" if null_is_nan else "a number"
            raise self.fail(path, f"expected {expected}, found {_json_kind(value)}")
        try:
            number = float(value)
        except OverflowError:  # an integer beyond the largest float
            number = math.inf
        if math.isinf(number):  # JSON has no infinity; json.loads makes one of 1e999
            raise self.fail(path, f"{_json_kind(value)} is beyond the largest number")
        return number


def _json_kind(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 10**40:
        return f"int of {len(str(abs(value)))} digits"
    return f"{type(value).__name__} {json.dumps(value)[:40]}"


_JSON_STRING = re.compile(r'"(?:[^"\\]|\\.)*"')
_JSON_BRACKET = re.compile(r"[\[\]{}]")


def _json_nesting(text: str) -> tuple[int, int]:
    """(deepest nesting of objects and lists, its line), outside strings; before json.loads,
    whose decoder recurses once per level."""
    depth = deepest = deepest_at = 0
    outside = _JSON_STRING.sub(lambda m: "\n" * m.group().count("\n"), text)
    for match in _JSON_BRACKET.finditer(outside):
        depth += 1 if match.group() in "[{" else -1
        if depth > deepest:
            deepest, deepest_at = depth, match.start()
            if deepest > MAX_NESTING:
                break
    return deepest, outside.count("\n", 0, deepest_at) + 1


def _no_duplicate_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    result: dict[str, Any] = {}
    for key, value in pairs:
        if key in result:
            raise ValueError(f"duplicate key {key!r}")
        result[key] = value
    return result


def _no_constants(name: str) -> None:
    raise ValueError(f"{name} is not JSON (QGC writes NaN as null)")


def parse_plan(text: str, file: str = "<text>") -> tuple[MissionItem, ...]:
    """Items from a QGroundControl .plan, as QGC sends them to this (non-ArduPilot) vehicle."""
    depth, line = _json_nesting(text)
    if depth > MAX_NESTING:
        raise MissionFileError(file, f"nested more than {MAX_NESTING} levels deep", line=line)
    try:
        data = json.loads(text, object_pairs_hook=_no_duplicate_keys, parse_constant=_no_constants)
    except json.JSONDecodeError as exc:
        raise MissionFileError(file, f"not valid JSON: {exc.msg}", line=exc.lineno) from None
    except ValueError as exc:
        raise MissionFileError(file, f"not valid JSON: {exc}") from None
    j = _Json(file)
    top = j.object(data, "<top level>")
    if j.get(top, "fileType", "") != "Plan":
        raise j.fail("fileType", f'expected "Plan", found {_json_kind(top["fileType"])}')
    j.integer(j.get(top, "version", ""), "version", 1, 1)
    _check_empty_plan_part(j, top, "geoFence", ("polygons", "circles", "polygon"))
    _check_empty_plan_part(j, top, "rallyPoints", ("points",))
    mission = j.object(j.get(top, "mission", ""), "mission")
    j.integer(j.get(mission, "version", "mission"), "mission.version", 2, 2)
    home = j.list(j.get(mission, "plannedHomePosition", "mission"), "mission.plannedHomePosition")
    if len(home) != 3:
        raise j.fail("mission.plannedHomePosition", "expected [latitude, longitude, altitude]")
    for index, value in enumerate(home):
        j.number(value, f"mission.plannedHomePosition[{index}]")
    entries = j.list(j.get(mission, "items", "mission"), "mission.items")
    if len(entries) > MAX_ITEMS:
        raise j.fail("mission.items", too_many(len(entries)))
    return tuple(
        _plan_item(j, j.object(entry, f"mission.items[{seq}]"), seq, f"mission.items[{seq}]")
        for seq, entry in enumerate(entries)
    )


def _check_empty_plan_part(j: _Json, top: dict[str, Any], key: str, lists: tuple[str, ...]) -> None:
    if key not in top:
        return
    part = j.object(top[key], key)
    for name in lists:
        if part.get(name):
            raise j.fail(f"{key}.{name}", f"this vehicle has no {key}; the file defines one")


def _plan_item(j: _Json, entry: dict[str, Any], seq: int, path: str) -> MissionItem:
    kind = j.get(entry, "type", path)
    if kind != "SimpleItem":
        what = entry.get("complexItemType", kind)
        raise j.fail(f"{path}.type", f"only SimpleItem is supported, found {_json_kind(what)}")
    command = j.integer(j.get(entry, "command", path), f"{path}.command", 0, 65535)
    frame = j.integer(j.get(entry, "frame", path), f"{path}.frame", 0, 255)
    auto = j.get(entry, "autoContinue", path)
    if not isinstance(auto, bool):
        raise j.fail(f"{path}.autoContinue", f"expected true or false, found {_json_kind(auto)}")
    raw = j.list(j.get(entry, "params", path), f"{path}.params")
    if len(raw) != 7:
        raise j.fail(f"{path}.params", f"expected 7 values (param1..param7), found {len(raw)}")
    params = [j.number(v, f"{path}.params[{i}]", null_is_nan=True) for i, v in enumerate(raw)]
    if "AltitudeMode" in entry:
        mode = j.integer(entry["AltitudeMode"], f"{path}.AltitudeMode", 0, 255)
        if mode not in PLAN_ALTITUDE_MODE_FRAMES:
            raise j.fail(
                f"{path}.AltitudeMode",
                f"{mode} is not supported (1 relative, 2 AMSL or 4 terrain frame; QGC computes "
                "the others from terrain data)",
            )
        if frame != PLAN_ALTITUDE_MODE_FRAMES[mode]:
            raise j.fail(
                f"{path}.frame",
                f"{frame} disagrees with AltitudeMode {mode}, for which QGC sends frame "
                f"{PLAN_ALTITUDE_MODE_FRAMES[mode]}",
            )
        if "Altitude" in entry:
            altitude = j.number(entry["Altitude"], f"{path}.Altitude")
            if altitude != params[6]:
                raise j.fail(f"{path}.Altitude", f"{altitude} disagrees with params[6] {params[6]}")
    if seq == 0 and frame == MAV_FRAME_GLOBAL:
        raise j.fail(
            f"{path}.frame",
            "the first item in frame 0 (AMSL) would be taken as the home position and not flown",
        )
    scale = 1 if frame == MAV_FRAME_MISSION else DEG_E7  # QGC's rule in PlanManager
    coordinates = []
    for index in (4, 5):
        value = params[index] * scale
        if not math.isfinite(value) or not INT32_MIN <= int(value) <= INT32_MAX:
            raise j.fail(f"{path}.params[{index}]", f"{raw[index]} cannot be sent as an int32")
        coordinates.append(int(value))
    return MissionItem(
        seq=seq,
        frame=frame,
        command=command,
        current=1 if seq == 0 else 0,
        autocontinue=1 if auto else 0,
        param1=float32(params[0]),
        param2=float32(params[1]),
        param3=float32(params[2]),
        param4=float32(params[3]),
        x=coordinates[0],
        y=coordinates[1],
        z=float32(params[6]),
    )


def _json_number(value: float) -> float | None:
    return None if math.isnan(value) else float(float_text(value))


def plan_problem(items: tuple[MissionItem, ...]) -> str | None:
    """The one thing about ``items`` (a placeholder home left out) that a .plan cannot carry
    through an upload by QGroundControl's rules, or None."""
    if not items:
        return "no mission items to write (the reader would refuse the file)"
    if is_home(items[0]):
        home = items[0]
        return (
            f"item 0 is a home position ({coordinate_text(home.x)}, {coordinate_text(home.y)}, "
            f"{float_text(home.z)} m): a .plan keeps the home as plannedHomePosition, which "
            "QGroundControl does not upload to this vehicle, so the file would lose it; write "
            ".waypoints (QGroundControl opens those too) or YAML"
        )
    if not canonical_current(items):
        return current_problem(items, "a .plan")
    for index, item in enumerate(items):
        if item.seq != index:
            return f"item {index} has seq {item.seq}; items must count from 0"
        if item.frame in PLAN_FRAMES_WITHOUT_INT:
            twin = PLAN_FRAMES_WITHOUT_INT[item.frame]
            return (
                f"item {item.seq}: frame {frame_name(item.frame)} cannot be written as .plan: "
                f"QGroundControl edits frame {frame_name(twin)} and uploads that; write "
                ".waypoints or YAML"
            )
        if item.seq == 0 and item.frame == MAV_FRAME_GLOBAL:
            return "the first item is in frame 0; QGroundControl would send it as home"
    return None


def dump_plan(items: tuple[MissionItem, ...]) -> str:
    """A .plan for the items, which :func:`parse_plan` reads back to exactly (a placeholder
    home left out, see :func:`~.checks.is_placeholder_home`): what QGC uploads from it is what
    the vehicle stored. Anything it cannot carry is a MissionError naming the first such thing
    (:func:`plan_problem`)."""
    sent = without_placeholder_home(tuple(as_transmitted(item) for item in items))
    problem = plan_problem(sent)
    if problem is not None:
        raise MissionError(problem)
    entries = []
    for item in sent:
        frame = item.frame
        scaled = frame != MAV_FRAME_MISSION
        x = float(coordinate_text(item.x)) if scaled else float(item.x)
        y = float(coordinate_text(item.y)) if scaled else float(item.y)
        entry: dict[str, Any] = {
            "autoContinue": bool(item.autocontinue),
            "command": item.command,
            "doJumpId": item.seq + 1,  # QGC numbers jump targets from 1 (home is 0)
            "frame": frame,
            "params": [
                _json_number(item.param1),
                _json_number(item.param2),
                _json_number(item.param3),
                _json_number(item.param4),
                x,
                y,
                _json_number(item.z),
            ],
            "type": "SimpleItem",
        }
        if frame in PLAN_FRAME_ALTITUDE_MODES:
            entry["AMSLAltAboveTerrain"] = None
            entry["Altitude"] = _json_number(item.z)
            entry["AltitudeMode"] = PLAN_FRAME_ALTITUDE_MODES[frame]
        entries.append(entry)
    planned_home = [0.0, 0.0, 0.0]
    plan = {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "delphin-autopilot",
        "mission": {
            "cruiseSpeed": PLAN_CRUISE_SPEED_M_S,
            "firmwareType": PLAN_FIRMWARE_TYPE,
            "globalPlanAltitudeMode": 1,
            "hoverSpeed": PLAN_HOVER_SPEED_M_S,
            "items": entries,
            "plannedHomePosition": planned_home,
            "vehicleType": PLAN_VEHICLE_TYPE,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }
    text = json.dumps(plan, indent=4, sort_keys=True, allow_nan=False) + "\n"
    difference = first_difference(sent, parse_plan(text))
    if difference is not None:
        raise MissionError(f"cannot be written as .plan: {difference}")
    return text


def load_plan(path: str | Path) -> tuple[MissionItem, ...]:
    return a_mission(parse_plan(read_mission_text(path), str(path)), str(path))


def write_plan(path: str | Path, items: tuple[MissionItem, ...]) -> None:
    Path(path).write_text(dump_plan(items), encoding="utf-8")
