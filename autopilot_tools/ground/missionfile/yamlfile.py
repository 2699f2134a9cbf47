"""The project's YAML mission files: depth set-points, each a MAV_CMD_NAV_WAYPOINT in
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT with z = −depth (see :mod:`autopilot.core.vehicle.mission`), and
identification manoeuvres (``identify: {sum_n, difference_n}``), each a MAV_CMD_NAV_IDENTIFY in
the same frame: ``hold_s`` the time of its steps and ``band_m`` its safe band (param1, param2),
``sum_n`` and ``difference_n`` its steps (param3, param4)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from autopilot.core.vehicle import excitation as ex
from autopilot.core.vehicle.mission import DEFAULT_BAND_M, MAX_HOLD_S
from autopilot.errors import ConfigError, MissionError
from autopilot.mavlink.mission_items import (
    MAV_CMD_NAV_IDENTIFY,
    MAX_ITEMS,
    MissionItem,
    as_transmitted,
    identify,
    waypoint,
)
from autopilot.typedyaml import load_yaml_dataclass
from autopilot.typedyaml.building import Invalid
from autopilot.typedyaml.reading import ParseLimits
from autopilot_tools.ground.missionfile.checks import MAX_NESTING, too_many
from autopilot_tools.ground.missionfile.numbertext import float_text

YAML_LIMITS = ParseLimits(max_bytes=1 << 20, max_depth=MAX_NESTING, max_nodes=10 * MAX_ITEMS + 100)
"""A set-point is 7 nodes; past these the pure-Python parser would spend seconds per MiB."""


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
    band_m: float = field(default=DEFAULT_BAND_M, metadata={"gt": 0.0})
    identify: YamlIdentify | None = None
    """An identification manoeuvre: ``hold_s`` is then how long it steps, ``band_m`` its band."""

    def validate(self) -> None:
        if self.identify is not None and not 0.0 < self.hold_s <= ex.MAX_DURATION_S:
            raise Invalid(
                "hold_s", f"an identification steps for more than 0 s, at most "
                f"{ex.MAX_DURATION_S:g} s; got {self.hold_s:g}"
            )  # fmt: skip


@dataclass(frozen=True)
class YamlMission:
    setpoints: tuple[YamlSetpoint, ...]


def _yaml_item(seq: int, sp: YamlSetpoint) -> MissionItem:
    if sp.identify is None:
        return waypoint(seq, sp.depth_m, sp.hold_s, sp.band_m)
    steps = sp.identify
    return identify(seq, sp.depth_m, sp.hold_s, sp.band_m, steps.sum_n, steps.difference_n)


def yaml_items(mission: YamlMission) -> tuple[MissionItem, ...]:
    return tuple(as_transmitted(_yaml_item(seq, sp)) for seq, sp in enumerate(mission.setpoints))


def load_yaml_mission(path: str | Path) -> tuple[MissionItem, ...]:
    """Read a YAML mission; a bad file raises ConfigError naming the file, line and key."""
    mission = load_yaml_dataclass(YamlMission, path, YAML_LIMITS)
    if len(mission.setpoints) > MAX_ITEMS:
        raise ConfigError(str(path), "setpoints", too_many(len(mission.setpoints)))
    return yaml_items(mission)


def dump_yaml_mission(items: tuple[MissionItem, ...]) -> str:
    """YAML text for items that are depth set-points or identification manoeuvres; anything
    else is a MissionError."""
    if not items:
        raise MissionError("YAML cannot hold an empty mission")
    lines = ["setpoints:"]
    for seq, item in enumerate(items):
        sent = as_transmitted(item)
        depth_m, hold_s, band_m = -sent.z, sent.param1, sent.param2
        expressible = band_m > 0.0 and math.isfinite(depth_m) and depth_m >= 0.0
        steps = sent.command == MAV_CMD_NAV_IDENTIFY
        if steps:
            like = identify(seq, depth_m, hold_s, band_m, sent.param3, sent.param4)
        else:
            like = waypoint(seq, depth_m, hold_s, band_m)
        if not expressible or sent != as_transmitted(like):
            raise MissionError(
                f"item {seq} is neither a plain depth set-point nor an identification (home, "
                "frame, command, lat/lon, param3/4, current, autocontinue or band 0); YAML "
                "cannot hold it"
            )
        extra = (
            f", identify: {{sum_n: {float_text(sent.param3)}, "
            f"difference_n: {float_text(sent.param4)}}}"
            if steps
            else ""
        )
        lines.append(
            f"  - {{depth_m: {float_text(depth_m)}, hold_s: {float_text(hold_s)}, "
            f"band_m: {float_text(band_m)}{extra}}}"
        )
    return "\n".join(lines) + "\n"


def write_yaml_mission(path: str | Path, items: tuple[MissionItem, ...]) -> None:
    Path(path).write_text(dump_yaml_mission(items), encoding="utf-8")
