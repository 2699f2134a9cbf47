"""The pure mission core: item checks give the specific MAV_MISSION_RESULT, ids and rounding."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from autopilot.core.vehicle import mission as flown
from autopilot.mavlink import mission_items as m
from autopilot.mavlink.mission_items import MissionItem, check_item, check_mission, waypoint

MAX_DEPTH_M = 4.0
HOME = MissionItem(
    seq=0,
    frame=m.MAV_FRAME_GLOBAL,
    command=m.MAV_CMD_NAV_WAYPOINT,
    current=1,
    autocontinue=1,
    param1=0.0,
    param2=0.0,
    param3=0.0,
    param4=0.0,
    x=0,
    y=0,
    z=0.0,
)


def good(seq: int = 1) -> MissionItem:
    return waypoint(seq, 2.0, 60.0, 0.2)


@pytest.mark.parametrize(
    ("change", "result"),
    [
        ({}, m.MAV_MISSION_ACCEPTED),
        ({"frame": m.MAV_FRAME_GLOBAL_RELATIVE_ALT}, m.MAV_MISSION_ACCEPTED),
        ({"param4": math.nan}, m.MAV_MISSION_ACCEPTED),
        ({"param3": math.nan}, m.MAV_MISSION_ACCEPTED),
        ({"z": 0.0}, m.MAV_MISSION_ACCEPTED),
        ({"z": -MAX_DEPTH_M}, m.MAV_MISSION_ACCEPTED),
        ({"command": 22}, m.MAV_MISSION_UNSUPPORTED),
        ({"frame": 1}, m.MAV_MISSION_UNSUPPORTED_FRAME),
        ({"frame": m.MAV_FRAME_GLOBAL}, m.MAV_MISSION_UNSUPPORTED_FRAME),
        ({"param1": -1.0}, m.MAV_MISSION_INVALID_PARAM1),
        ({"param1": math.nan}, m.MAV_MISSION_INVALID_PARAM1),
        ({"param1": math.inf}, m.MAV_MISSION_INVALID_PARAM1),
        ({"param1": flown.MAX_HOLD_S + 1.0}, m.MAV_MISSION_INVALID_PARAM1),
        ({"param2": -0.1}, m.MAV_MISSION_INVALID_PARAM2),
        ({"param2": math.nan}, m.MAV_MISSION_INVALID_PARAM2),
        ({"param2": math.inf}, m.MAV_MISSION_INVALID_PARAM2),
        ({"param3": -math.inf}, m.MAV_MISSION_INVALID_PARAM3),
        ({"param4": math.inf}, m.MAV_MISSION_INVALID_PARAM4),
        ({"z": 0.5}, m.MAV_MISSION_INVALID_PARAM7),
        ({"z": -(MAX_DEPTH_M + 0.01)}, m.MAV_MISSION_INVALID_PARAM7),
        ({"z": math.nan}, m.MAV_MISSION_INVALID_PARAM7),
        ({"z": -math.inf}, m.MAV_MISSION_INVALID_PARAM7),
    ],
)
def test_check_item_gives_the_specific_result(change: dict[str, float], result: int) -> None:
    assert check_item(replace(good(), **change), MAX_DEPTH_M) == result


def test_home_is_item_zero_in_frame_global_with_any_finite_altitude() -> None:
    assert m.is_home(HOME)
    assert check_item(replace(HOME, z=584.09), MAX_DEPTH_M) == m.MAV_MISSION_ACCEPTED
    assert check_item(replace(HOME, z=math.nan), MAX_DEPTH_M) == m.MAV_MISSION_INVALID_PARAM7
    assert not m.is_home(replace(HOME, seq=1))
    assert not m.is_home(replace(HOME, frame=m.MAV_FRAME_GLOBAL_RELATIVE_ALT))


def test_check_mission_names_the_first_bad_item() -> None:
    items = (HOME, good(1), replace(good(2), z=-9.0), good(3))
    assert check_mission(items, MAX_DEPTH_M) == (m.MAV_MISSION_INVALID_PARAM7, 2)
    assert check_mission((HOME, good(2)), MAX_DEPTH_M) == (m.MAV_MISSION_INVALID_SEQUENCE, 1)
    too_many = tuple(good(i) for i in range(m.MAX_ITEMS + 1))
    assert check_mission(too_many, MAX_DEPTH_M) == (m.MAV_MISSION_NO_SPACE, None)


def test_setpoints_skip_home_and_default_the_band() -> None:
    items = (HOME, replace(good(1), param2=0.0), good(2))
    plan = m.setpoints(items)
    assert [(sp.seq, sp.depth_m, sp.band_m) for sp in plan] == [
        (1, 2.0, flown.DEFAULT_BAND_M),
        (2, 2.0, 0.2),
    ]


def test_as_transmitted_rounds_floats_to_float32_and_keeps_ints() -> None:
    item = replace(good(), param2=0.2, x=123456789, y=-987654321)
    sent = m.as_transmitted(item)
    assert sent.param2 == pytest.approx(0.2, abs=1e-8)
    assert sent.param2 != 0.2  # float32(0.2) is not the double 0.2
    assert m.as_transmitted(sent) == sent
    assert (sent.x, sent.y) == (item.x, item.y)
    assert math.isinf(m.float32(1e40))
    assert math.isnan(m.float32(math.nan))


def test_mission_id_is_zero_only_for_no_mission_and_changes_with_any_field() -> None:
    items = (HOME, good(1), good(2))
    assert m.mission_id(()) == 0
    ident = m.mission_id(items)
    assert ident != 0
    assert 0 <= ident < 2**32
    assert m.mission_id(items) == ident
    for change in ({"param1": 61.0}, {"current": 1}, {"x": 1}, {"autocontinue": 0}):
        changed = (items[0], replace(items[1], **change), items[2])
        assert m.mission_id(changed) != ident
