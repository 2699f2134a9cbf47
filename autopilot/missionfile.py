"""Mission files: the project's YAML format, read into the MAVLink items a ground station sends.

YAML (``configs/missions/tank_test.yaml``)::

    setpoints:
      - {depth_m: 1.0, hold_s: 60.0, band_m: 0.2}

Each entry becomes a MAV_CMD_NAV_WAYPOINT in MAV_FRAME_GLOBAL_RELATIVE_ALT_INT with
z = −depth (see :mod:`autopilot.core.mission`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from autopilot.core.mission import DEFAULT_BAND_M, MAX_HOLD_S, MissionItem, waypoint
from autopilot.typedyaml import load_yaml_dataclass


@dataclass(frozen=True)
class YamlSetpoint:
    depth_m: float = field(metadata={"ge": 0.0})
    hold_s: float = field(metadata={"ge": 0.0, "le": MAX_HOLD_S})
    band_m: float = field(default=DEFAULT_BAND_M, metadata={"gt": 0.0})


@dataclass(frozen=True)
class YamlMission:
    setpoints: tuple[YamlSetpoint, ...]


def load_yaml_mission(path: str | Path) -> tuple[MissionItem, ...]:
    """Read a YAML mission; a bad file raises ConfigError naming the file, line and key."""
    mission = load_yaml_dataclass(YamlMission, path)
    return tuple(
        waypoint(seq, sp.depth_m, sp.hold_s, sp.band_m) for seq, sp in enumerate(mission.setpoints)
    )
