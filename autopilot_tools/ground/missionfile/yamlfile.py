"""The project's YAML mission files: depth set-points and identification manoeuvres, and what
the other formats carry beside them.

Each entry of ``setpoints`` becomes a MAV_CMD_NAV_WAYPOINT in MAV_FRAME_GLOBAL_RELATIVE_ALT (3),
the frame MAVProxy and QGroundControl send, with z = −depth (see
:mod:`autopilot.mavlink.mission_items`): ``hold_s`` is param1 and ``band_m`` param2 (0: the
vehicle's default). One with ``identify``
becomes a MAV_CMD_NAV_IDENTIFY in the same frame: ``hold_s`` the time of its steps and
``band_m`` its safe band, ``sum_n`` and ``difference_n`` its steps (param3, param4).

``speed_m_s`` on an entry is the forward speed through the water from that set-point on: a
MAV_CMD_DO_CHANGE_SPEED item (:func:`~autopilot.mavlink.mission_items.change_speed`, as
QGroundControl sends it) just before the entry's item. Without it the speed stays what it was
(0, hover, before any); a vehicle whose ``vehicle.max_speed_m_s`` is lower refuses the upload.

The optional keys carry what a ``.waypoints`` or ``.plan`` file may hold and this vehicle
ignores, so that a mission converts to YAML and back unchanged: ``lat_deg``/``lon_deg`` (x, y;
default 0), ``yaw_deg`` (a waypoint's param4; null is NaN, MAVLink's "keep the heading", as QGC
writes it; default 0), ``frame: 6`` (the ``_INT`` twin of frame 3), and a top-level
``home: {lat_deg, lon_deg, alt_m}``, the home position that MAVProxy and Mission Planner put
first (item 0 in MAV_FRAME_GLOBAL). A home at 0, 0, 0 is the placeholder that every format
implies (:func:`~autopilot_tools.ground.missionfile.checks.is_placeholder_home`), so YAML leaves
it out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from autopilot.core.vehicle import excitation as ex
from autopilot.core.vehicle.mission import DEFAULT_BAND_M, MAX_HOLD_S
from autopilot.errors import ConfigError, MissionError
from autopilot.mavlink.mission_items import (
    FLOWN_FRAMES,
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_IDENTIFY,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAX_ITEMS,
    MissionItem,
    as_transmitted,
    change_speed,
    identify,
    waypoint,
)
from autopilot.typedyaml import load_yaml_dataclass, parse_yaml_dataclass
from autopilot.typedyaml.building import Invalid
from autopilot.typedyaml.reading import ParseLimits
from autopilot_tools.ground.missionfile.checks import (
    MAX_NESTING,
    MissionFileError,
    canonical_current,
    command_name,
    current_problem,
    first_difference,
    frame_name,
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

YAML_LIMITS = ParseLimits(max_bytes=1 << 20, max_depth=MAX_NESTING, max_nodes=12 * MAX_ITEMS + 100)
"""A set-point is at most 11 nodes; past these the pure-Python parser would spend seconds per
MiB."""
YAML_FRAMES = FLOWN_FRAMES
"""Frames a YAML entry may name (3, the default, and its ``_INT`` twin 6)."""


def _degrees_e7(key: str, degrees: float) -> int:
    """degE7 as MAVProxy and QGC make it (truncated toward zero), or Invalid for ``key``."""
    value = degrees * DEG_E7
    if not INT32_MIN <= int(value) <= INT32_MAX:
        raise Invalid(key, f"{degrees:g}° cannot be sent as an int32 of degE7")
    return int(value)


@dataclass(frozen=True)
class YamlHome:
    """The home position (item 0 in MAV_FRAME_GLOBAL, never flown): degrees and AMSL metres."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    def validate(self) -> None:
        _degrees_e7("lat_deg", self.lat_deg)
        _degrees_e7("lon_deg", self.lon_deg)
        if self.lat_deg == self.lon_deg == self.alt_m == 0.0:
            raise Invalid(
                "lat_deg", "a home at 0, 0, 0 is the placeholder every file implies: leave it out"
            )


@dataclass(frozen=True)
class YamlIdentify:
    """The steps of an identification manoeuvre (:mod:`autopilot.core.vehicle.excitation`), N."""

    sum_n: float = field(metadata={"ge": 0.0, "le": ex.MAX_AMPLITUDE_N})
    difference_n: float = field(metadata={"ge": 0.0, "le": ex.MAX_AMPLITUDE_N})

    def validate(self) -> None:
        if self.sum_n == 0.0 and self.difference_n == 0.0:
            raise Invalid("sum_n", "no steps at all: a hold is a plain set-point")


@dataclass(frozen=True)
class YamlSetpoint:
    depth_m: float = field(metadata={"ge": 0.0})
    hold_s: float = field(metadata={"ge": 0.0, "le": MAX_HOLD_S})
    band_m: float = field(default=DEFAULT_BAND_M, metadata={"ge": 0.0})
    """0 is the vehicle's default band (0.2 m, an identification's 0.5 m)."""
    identify: YamlIdentify | None = None
    """An identification manoeuvre: ``hold_s`` is then how long it steps, ``band_m`` its band."""
    yaw_deg: float | None = 0.0
    """A waypoint's param4, which this vehicle ignores; null is NaN."""
    lat_deg: float = 0.0
    lon_deg: float = 0.0
    frame: int = MAV_FRAME_GLOBAL_RELATIVE_ALT
    speed_m_s: float | None = field(default=None, metadata={"ge": 0.0})
    """The speed through the water from this set-point on (None: unchanged; 0: hover)."""

    def validate(self) -> None:
        if self.identify is not None and not 0.0 < self.hold_s <= ex.MAX_DURATION_S:
            raise Invalid(
                "hold_s",
                f"an identification steps for more than 0 s, at most "
                f"{ex.MAX_DURATION_S:g} s; got {self.hold_s:g}",
            )
        if self.identify is not None and self.yaw_deg != 0.0:
            raise Invalid("yaw_deg", "an identification's param4 is its difference step")
        if self.frame not in YAML_FRAMES:
            raise Invalid("frame", f"{self.frame} is not one of {', '.join(map(str, YAML_FRAMES))}")
        _degrees_e7("lat_deg", self.lat_deg)
        _degrees_e7("lon_deg", self.lon_deg)


@dataclass(frozen=True)
class YamlMission:
    setpoints: tuple[YamlSetpoint, ...]
    home: YamlHome | None = None


def _yaml_item(seq: int, sp: YamlSetpoint) -> MissionItem:
    if sp.identify is None:
        yaw = math.nan if sp.yaw_deg is None else sp.yaw_deg
        item = replace(waypoint(seq, sp.depth_m, sp.hold_s, sp.band_m), param4=yaw)
    else:
        steps = sp.identify
        item = identify(seq, sp.depth_m, sp.hold_s, sp.band_m, steps.sum_n, steps.difference_n)
    return replace(
        item,
        frame=sp.frame,
        x=_degrees_e7("lat_deg", sp.lat_deg),
        y=_degrees_e7("lon_deg", sp.lon_deg),
    )


def _home_item(home: YamlHome) -> MissionItem:
    return MissionItem(
        0,
        MAV_FRAME_GLOBAL,
        MAV_CMD_NAV_WAYPOINT,
        1,
        1,
        0.0,
        0.0,
        0.0,
        0.0,
        _degrees_e7("lat_deg", home.lat_deg),
        _degrees_e7("lon_deg", home.lon_deg),
        home.alt_m,
    )


def yaml_items(mission: YamlMission) -> tuple[MissionItem, ...]:
    """The items a ground station sends for the file: home first if there is one, then the
    set-points, each after its speed change if it has one; current = 1 on item 0 alone."""
    head = () if mission.home is None else (_home_item(mission.home),)
    points: list[MissionItem] = []
    for sp in mission.setpoints:
        if sp.speed_m_s is not None:
            points.append(change_speed(len(head) + len(points), sp.speed_m_s))
        points.append(_yaml_item(len(head) + len(points), sp))
    points = [replace(item, current=1 if item.seq == 0 else 0) for item in points]
    return tuple(as_transmitted(item) for item in (*head, *points))


def _items_of(mission: YamlMission, file: str) -> tuple[MissionItem, ...]:
    items = yaml_items(mission)
    if len(items) > MAX_ITEMS:
        raise MissionFileError(file, too_many(len(items)), field="setpoints")
    return items


def load_yaml_mission(path: str | Path) -> tuple[MissionItem, ...]:
    """Read a YAML mission; a bad file raises ConfigError naming the file, line and key."""
    mission = load_yaml_dataclass(YamlMission, path, YAML_LIMITS)
    if len(mission.setpoints) > MAX_ITEMS:
        raise ConfigError(str(path), "setpoints", too_many(len(mission.setpoints)))
    try:
        return _items_of(mission, str(path))
    except MissionFileError as exc:
        raise ConfigError(str(path), "setpoints", exc.reason) from None


def parse_yaml_mission(text: str, file: str = "<text>") -> tuple[MissionItem, ...]:
    """Items from YAML text; a bad one raises MissionFileError naming the line and key."""
    try:
        mission = parse_yaml_dataclass(YamlMission, text, file, YAML_LIMITS)
    except ConfigError as exc:
        raise MissionFileError(file, exc.reason, line=exc.line, field=exc.key or None) from None
    if len(mission.setpoints) > MAX_ITEMS:
        raise MissionFileError(file, too_many(len(mission.setpoints)), field="setpoints")
    return _items_of(mission, file)


def yaml_problem(items: tuple[MissionItem, ...]) -> str | None:
    """The one thing about ``items`` (a placeholder home left out) that YAML cannot hold, or
    None; the checks of what the reader would refuse come from the reader itself."""
    if not items:
        return "YAML cannot hold an empty mission"
    if not canonical_current(items):
        return current_problem(items, "YAML")
    for index, item in enumerate(items):
        where = f"item {item.seq}"
        if item.command == MAV_CMD_DO_CHANGE_SPEED:
            problem = _speed_problem(item, items[index + 1 : index + 2])
            if problem is not None:
                return f"{where}: {problem} cannot be written as YAML; write .waypoints or .plan"
            continue
        if item.seq == 0 and item.frame == MAV_FRAME_GLOBAL:
            params = (item.param1, item.param2, item.param3, item.param4)
            if item.command != MAV_CMD_NAV_WAYPOINT or any(params) or item.autocontinue != 1:
                return f"{where} is a home item with a command or params; YAML's home is a position"
            continue
        if item.command not in (MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_IDENTIFY):
            return (
                f"{where}: command {command_name(item.command)} cannot be written as YAML, which "
                "holds depth set-points (16), identifications (46100) and speed changes (178)"
            )
        if item.frame not in YAML_FRAMES:
            return (
                f"{where}: frame {frame_name(item.frame)} cannot be written as YAML, which holds "
                f"frames {' and '.join(frame_name(f) for f in YAML_FRAMES)}"
            )
        if item.command == MAV_CMD_NAV_WAYPOINT and item.param3 != 0.0:
            return (
                f"{where}: param3 {float_text(item.param3)} (the pass radius, which this vehicle "
                "ignores) cannot be written as YAML; write .waypoints or .plan"
            )
        if item.autocontinue != 1:
            return f"{where}: autocontinue {item.autocontinue} cannot be written as YAML"
    return None


def _speed_problem(item: MissionItem, following: tuple[MissionItem, ...]) -> str | None:
    """What a speed change has that YAML's ``speed_m_s`` cannot carry, or None: YAML writes the
    item :func:`~autopilot.mavlink.mission_items.change_speed` makes, before a set-point."""
    if not following or following[0].command not in (MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_IDENTIFY):
        return "a speed change not followed by a set-point"
    if not (math.isfinite(item.param2) and item.param2 >= 0.0):
        return f"speed {float_text(item.param2)} (no change, or default)"
    canonical = replace(change_speed(item.seq, item.param2), current=item.current)
    difference = first_difference((as_transmitted(canonical),), (item,))
    if difference is not None:
        return f"a speed change other than QGroundControl's ({difference})"
    return None


def _entry(item: MissionItem, speed: MissionItem | None = None) -> str:
    parts = [
        f"depth_m: {float_text(-item.z)}",
        f"hold_s: {float_text(item.param1)}",
        f"band_m: {float_text(item.param2)}",
    ]
    if item.command == MAV_CMD_NAV_IDENTIFY:
        steps = f"sum_n: {float_text(item.param3)}, difference_n: {float_text(item.param4)}"
        parts.append(f"identify: {{{steps}}}")
    elif math.isnan(item.param4):
        parts.append("yaw_deg: null")
    elif item.param4 != 0.0:
        parts.append(f"yaw_deg: {float_text(item.param4)}")
    if item.x or item.y:
        parts += [f"lat_deg: {coordinate_text(item.x)}", f"lon_deg: {coordinate_text(item.y)}"]
    if item.frame != MAV_FRAME_GLOBAL_RELATIVE_ALT:
        parts.append(f"frame: {item.frame}")
    if speed is not None:
        parts.append(f"speed_m_s: {float_text(speed.param2)}")
    return "  - {" + ", ".join(parts) + "}"


def dump_yaml_mission(items: tuple[MissionItem, ...]) -> str:
    """YAML text for ``items``, which it reads back to exactly (a placeholder home left out);
    anything it cannot hold is a MissionError naming the first such thing."""
    sent = without_placeholder_home(tuple(as_transmitted(item) for item in items))
    problem = yaml_problem(sent)
    if problem is not None:
        raise MissionError(problem)
    lines = []
    home = sent[0] if sent[0].frame == MAV_FRAME_GLOBAL else None
    if home is not None:
        lines.append(
            f"home: {{lat_deg: {coordinate_text(home.x)}, lon_deg: {coordinate_text(home.y)}, "
            f"alt_m: {float_text(home.z)}}}"
        )
    lines.append("setpoints:")
    seqs: list[int] = []
    """The seq of each entry's set-point, for the reader's refusals."""
    speed: MissionItem | None = None
    for item in sent:
        if item is home:
            continue
        if item.command == MAV_CMD_DO_CHANGE_SPEED:
            speed = item
            continue
        lines.append(_entry(item, speed))
        seqs.append(item.seq)
        speed = None
    text = "\n".join(lines) + "\n"
    try:
        back = parse_yaml_mission(text, "<YAML written>")
    except MissionFileError as exc:
        raise MissionError(f"cannot be written as YAML: {_in_item_terms(exc, seqs)}") from None
    difference = first_difference(sent, back)
    if difference is not None:
        raise MissionError(f"cannot be written as YAML: {difference}")
    return text


def _in_item_terms(exc: MissionFileError, seqs: list[int]) -> str:
    """The reader's refusal of the written text, with ``setpoints.N`` as the item it came from
    (``seqs``: each entry's item)."""
    field_path, reason = exc.field or "", exc.reason
    parts = field_path.split(".")
    if (
        len(parts) >= 2
        and parts[0] == "setpoints"
        and parts[1].isdigit()
        and int(parts[1]) < len(seqs)
    ):
        seq = seqs[int(parts[1])]
        return f"item {seq}: {'.'.join(parts[2:]) or 'the entry'}: {reason}"
    return f"{field_path}: {reason}" if field_path else reason


def write_yaml_mission(path: str | Path, items: tuple[MissionItem, ...]) -> None:
    Path(path).write_text(dump_yaml_mission(items), encoding="utf-8")
