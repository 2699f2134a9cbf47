"""The pure core cannot import pymavlink, so autopilot/core/vehicle/mission.py (and the mission
server's state) write the MAVLink enum values they use as plain integers. Each must equal the
dialect's value of the same name, so the copies cannot drift from the XML the wire is generated
from."""

from __future__ import annotations

import pytest

from autopilot.core.vehicle import mission
from autopilot.mavlink import mission_state
from autopilot.mavlink.dialect import delphin as mavlink2

MIRRORED = [
    (module.__name__, name, value)
    for module in (mission, mission_state)
    for name, value in vars(module).items()
    if name.startswith(("MAV_", "MISSION_STATE_")) and isinstance(value, int)
]
"""MISSION_MODE_* are not an enum in common.xml (MISSION_CURRENT.mission_mode's description
lists 0 unknown, 1 in mission, 2 suspended), so they have no name to compare with."""


def test_there_are_mirrored_values_to_check() -> None:
    assert len(MIRRORED) > 25


@pytest.mark.parametrize(("module", "name", "value"), MIRRORED, ids=[m[1] for m in MIRRORED])
def test_each_mirrored_value_is_the_dialects(module: str, name: str, value: int) -> None:
    assert hasattr(mavlink2, name), f"{module}.{name} is not a name of the dialect"
    assert getattr(mavlink2, name) == value, f"{module}.{name}"
