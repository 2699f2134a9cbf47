"""Speed changes (MAV_CMD_DO_CHANGE_SPEED): their checks, the set-points they apply to, the
mission files that carry them, the command in flight, the run log's speed columns and VFR_HUD."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import pytest
from pymavlink import mavutil, mavwp

from autopilot.config import VehicleConfig
from autopilot.core.vehicle import flight as fl
from autopilot.core.vehicle.mission import Problem, check_speed
from autopilot.core.vehicle.modes import Mode
from autopilot.errors import MissionError
from autopilot.mavlink import mission_items as m
from autopilot.mavlink.mission_items import (
    MissionItem,
    as_transmitted,
    change_speed,
    check_item,
    check_mission,
    reason_text,
    setpoints,
    waypoint,
)
from autopilot.service import telemetry
from autopilot_tools.ground.missionfile import load_mission
from autopilot_tools.ground.missionfile.checks import MissionFileError, a_mission
from autopilot_tools.ground.missionfile.plan import dump_plan, parse_plan
from autopilot_tools.ground.missionfile.wpl import dump_waypoints, parse_waypoints
from autopilot_tools.ground.missionfile.yamlfile import dump_yaml_mission, parse_yaml_mission
from sitl.closed_loop import closed_loop
from tests.support import ROOT

MAX_DEPTH_M = 3.8
MAX_SPEED_M_S = 1.2
"""A vehicle that flies (the issue's campaign goes to 1.2 m/s)."""
HOVER_ONLY_M_S = 0.0

AT_SPEED = """setpoints:
  - {depth_m: 1.0, hold_s: 50.0}
  - {depth_m: 1.0, hold_s: 80.0, band_m: 0.2, speed_m_s: 0.8}
  - {depth_m: 2.0, hold_s: 30.0, speed_m_s: 1.0, identify: {sum_n: 1.0, difference_n: 0.5}}
  - {depth_m: 1.0, hold_s: 60.0}
  - {depth_m: 1.0, hold_s: 10.0, speed_m_s: 0.0}
"""
"""Hover, 0.8 m/s, 1.0 m/s through an identification and the hold after it, then hover."""


def speed_item(seq: int = 1, **change: float) -> MissionItem:
    return as_transmitted(replace(change_speed(seq, 0.5), **change))


def wp(seq: int, depth_m: float) -> MissionItem:
    """A waypoint as MAVProxy and QGC send it (frame 3)."""
    return as_transmitted(replace(waypoint(seq, depth_m, 5.0), frame=3))


# ---- the checks ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("change", "result"),
    [
        ({}, m.MAV_MISSION_ACCEPTED),
        ({"param2": 0.0}, m.MAV_MISSION_ACCEPTED),
        ({"param2": MAX_SPEED_M_S}, m.MAV_MISSION_ACCEPTED),
        ({"param2": -1.0}, m.MAV_MISSION_ACCEPTED),  # no change
        ({"param2": -2.0}, m.MAV_MISSION_ACCEPTED),  # the default: hover
        ({"param2": -0.5}, m.MAV_MISSION_INVALID_PARAM2),
        ({"param2": math.nan}, m.MAV_MISSION_INVALID_PARAM2),
        ({"param2": math.inf}, m.MAV_MISSION_INVALID_PARAM2),
        ({"param2": 1.3}, m.MAV_MISSION_INVALID_PARAM2),
        ({"param1": 1.0}, m.MAV_MISSION_INVALID_PARAM1),  # ground speed: no DVL
        ({"param1": 2.0}, m.MAV_MISSION_INVALID_PARAM1),  # climb speed
        ({"param1": 3.0}, m.MAV_MISSION_INVALID_PARAM1),  # descent speed
        ({"param1": math.nan}, m.MAV_MISSION_INVALID_PARAM1),
        ({"param3": 50.0}, m.MAV_MISSION_INVALID_PARAM3),  # a throttle
        ({"param3": 0.0}, m.MAV_MISSION_ACCEPTED),  # MAVProxy's setspeed sends 0
        ({"param3": math.nan}, m.MAV_MISSION_ACCEPTED),
        ({"param4": math.inf}, m.MAV_MISSION_INVALID_PARAM4),
        ({"z": -math.inf}, m.MAV_MISSION_INVALID_PARAM7),
        ({"z": -30.0, "x": 5, "y": -7}, m.MAV_MISSION_ACCEPTED),  # reserved, not a depth
        ({"frame": 3}, m.MAV_MISSION_ACCEPTED),
        ({"frame": 6}, m.MAV_MISSION_ACCEPTED),
        ({"frame": 0}, m.MAV_MISSION_UNSUPPORTED_FRAME),
        ({"frame": 10}, m.MAV_MISSION_UNSUPPORTED_FRAME),
    ],
)
def test_a_speed_change_gets_the_result_naming_its_field(
    change: dict[str, float], result: int
) -> None:
    assert check_item(speed_item(**change), MAX_DEPTH_M, MAX_SPEED_M_S) == result


def test_a_hover_only_vehicle_refuses_any_speed_but_zero_saying_why() -> None:
    assert check_item(speed_item(param2=0.0), MAX_DEPTH_M, HOVER_ONLY_M_S) == m.MAV_MISSION_ACCEPTED
    refused = speed_item(param2=0.5)
    result = check_item(refused, MAX_DEPTH_M, HOVER_ONLY_M_S)
    assert result == m.MAV_MISSION_INVALID_PARAM2
    assert check_speed(0.0, 0.5, -1.0, HOVER_ONLY_M_S) is Problem.HOVER_ONLY
    text = reason_text(result, 1, refused, MAX_DEPTH_M, HOVER_ONLY_M_S)
    assert text == "item 1: speed 0.5 m/s: hover-only vehicle (vehicle.max_speed_m_s 0)"
    assert check_item(refused, MAX_DEPTH_M) == result, "the default is hover-only"
    negative = speed_item(param2=-0.5)
    assert "not 0..0" in reason_text(
        check_item(negative, MAX_DEPTH_M), 1, negative, MAX_DEPTH_M, HOVER_ONLY_M_S
    )


def test_the_shipped_config_is_hover_only(config: VehicleConfig) -> None:
    assert config.vehicle.max_speed_m_s == HOVER_ONLY_M_S
    items = parse_yaml_mission(AT_SPEED)
    assert check_mission(items, MAX_DEPTH_M, config.vehicle.max_speed_m_s) == (
        m.MAV_MISSION_INVALID_PARAM2,
        1,
    )


def test_a_speed_change_is_never_deep() -> None:
    assert m.deepest_m(speed_item(z=-30.0)) == 0.0


# ---- the set-points it applies to -----------------------------------------------------------


def test_a_speed_applies_to_every_set_point_after_it_until_the_next() -> None:
    items = (
        waypoint(0, 1.0, 5.0),
        speed_item(1, param2=0.8),
        waypoint(2, 1.0, 5.0),
        waypoint(3, 2.0, 5.0),
        speed_item(4, param2=-1.0),  # no change
        waypoint(5, 2.0, 5.0),
        speed_item(6, param2=1.0),
        speed_item(7, param2=-2.0),  # the default
        waypoint(8, 1.0, 5.0),
    )
    assert check_mission(items, MAX_DEPTH_M, MAX_SPEED_M_S) == (m.MAV_MISSION_ACCEPTED, None)
    flown = setpoints(items)
    assert [sp.seq for sp in flown] == [0, 2, 3, 5, 8]
    assert [sp.speed_m_s for sp in flown] == [
        0.0,
        m.float32(0.8),
        m.float32(0.8),
        m.float32(0.8),
        0.0,
    ]
    assert [sp.speed_seq for sp in flown] == [-1, 1, 1, 4, 7]


def test_a_mission_without_speed_changes_flies_as_before() -> None:
    items = load_mission(ROOT / "configs" / "missions" / "tank_test.yaml")
    assert all(sp.speed_m_s == 0.0 and sp.speed_seq == -1 for sp in setpoints(items))


# ---- the files ------------------------------------------------------------------------------


def test_yaml_speeds_become_qgcs_speed_items_before_their_set_points() -> None:
    items = parse_yaml_mission(AT_SPEED)
    commands = [item.command for item in items]
    assert commands == [16, 178, 16, 178, m.MAV_CMD_NAV_IDENTIFY, 16, 178, 16]
    assert [item.seq for item in items] == list(range(len(items)))
    assert [item.current for item in items] == [1] + [0] * (len(items) - 1)
    first = items[1]
    assert (first.frame, first.param1, first.param2, first.param3) == (
        m.MAV_FRAME_MISSION,
        0.0,
        m.float32(0.8),
        -1.0,
    )
    speeds = [sp.speed_m_s for sp in setpoints(items)]
    assert speeds == [0.0, m.float32(0.8), 1.0, 1.0, 0.0]


def test_speeds_round_trip_through_every_format() -> None:
    items = parse_yaml_mission(AT_SPEED)
    from_plan = parse_plan(dump_plan(items))
    assert from_plan == items
    from_waypoints = parse_waypoints(dump_waypoints(from_plan))
    assert from_waypoints[1:] == tuple(replace(i, seq=i.seq + 1, current=0) for i in items)
    assert dump_yaml_mission(from_waypoints) == dump_yaml_mission(items)
    assert parse_yaml_mission(dump_yaml_mission(from_waypoints)) == items
    assert "speed_m_s: 0.8" in dump_yaml_mission(items)


def test_mavproxys_loader_reads_a_written_speed_item_as_it_was(tmp_path: Path) -> None:
    items = parse_yaml_mission(AT_SPEED)
    path = tmp_path / "at_speed.waypoints"
    path.write_text(dump_waypoints(items))
    loader = mavwp.MAVWPLoader()
    loader.load(str(path))
    speed = loader.wp(2)  # line 0 is the placeholder home
    assert (speed.command, speed.frame) == (mavutil.mavlink.MAV_CMD_DO_CHANGE_SPEED, 2)
    sent = (m.float32(speed.param1), m.float32(speed.param2), m.float32(speed.param3))
    assert sent == (0.0, m.float32(0.8), -1.0), "what MAVProxy sends of it, float32"
    assert (speed.x, speed.y, speed.z) == (0, 0, 0.0)


@pytest.mark.parametrize(
    ("items", "words"),
    [
        ((wp(0, 1.0), speed_item(1)), "not followed by a set-point"),
        ((speed_item(0, current=1), speed_item(1), wp(2, 1.0)), "not followed"),
        ((speed_item(0, current=1, param2=-1.0), wp(1, 1.0)), "speed -1.0"),
        ((speed_item(0, current=1, frame=3), wp(1, 1.0)), "frame"),
        ((speed_item(0, current=1, param3=0.0), wp(1, 1.0)), "param3"),
    ],
)
def test_yaml_refuses_a_speed_change_it_cannot_write_back(
    items: tuple[MissionItem, ...], words: str
) -> None:
    sent = tuple(replace(i, current=1 if i.seq == 0 else 0) for i in items)
    with pytest.raises(MissionError) as caught:
        dump_yaml_mission(sent)
    assert "cannot be written as YAML" in str(caught.value) and words in str(caught.value)
    assert parse_plan(dump_plan(sent)) == tuple(as_transmitted(i) for i in sent), ".plan can"


def test_a_file_of_speed_changes_alone_has_no_set_point() -> None:
    text = dump_plan((speed_item(0, current=1),))
    read = parse_plan(text)
    assert len(read) == 1
    with pytest.raises(MissionFileError, match="only speed changes"):
        a_mission(read, "speeds.plan")


# ---- the command in flight ------------------------------------------------------------------


def _auto(items: tuple[MissionItem, ...]) -> fl.Flight:
    return fl.flying(setpoints(items))


def test_the_command_sets_the_speed_until_the_mission_passes_its_next_speed_change() -> None:
    items = parse_yaml_mission(AT_SPEED)
    flight = _auto(items)
    out = fl.change_speed(flight, 0.0, 0.3, MAX_SPEED_M_S)
    assert out.decision.accepted
    flight, reference, _ = fl.reference(out.flight, 5.0, 0.0)  # out of band: stays on item 0
    assert reference is not None and reference.speed_m_s == 0.3
    moved = fl.set_current(flight, 2).flight  # past the speed change at item 1
    _, reference, _ = fl.reference(moved, 5.0, 0.0)
    assert reference is not None and reference.speed_m_s == m.float32(0.8)
    held = fl.set_mode(flight, int(Mode.DEPTH_HOLD), 1.0).flight
    _, reference, _ = fl.reference(held, 1.0, 0.0)
    assert reference is not None and reference.speed_m_s == 0.0, "a mode change ends it"


def test_the_command_holds_a_speed_in_depth_hold_and_says_why_it_refuses() -> None:
    flight = replace(fl.flying(()), mode=Mode.DEPTH_HOLD, hold_depth_m=1.0)
    out = fl.change_speed(flight, 0.0, 0.6, MAX_SPEED_M_S)
    _, reference, _ = fl.reference(out.flight, 1.0, 0.0)
    assert reference is not None and reference.speed_m_s == 0.6
    stopped = fl.change_speed(out.flight, 0.0, -2.0, MAX_SPEED_M_S).flight
    assert fl.reference(stopped, 1.0, 0.0)[1].speed_m_s == 0.0  # type: ignore[union-attr]
    refused = fl.change_speed(flight, 0.0, 0.6, HOVER_ONLY_M_S).decision
    assert not refused.accepted and "hover-only" in refused.reason
    assert not fl.change_speed(flight, 1.0, 0.6, MAX_SPEED_M_S).decision.accepted
    assert not fl.change_speed(flight, 0.0, math.nan, MAX_SPEED_M_S).decision.accepted
    idle = fl.change_speed(fl.Flight(), 0.0, 0.6, MAX_SPEED_M_S).decision
    assert not idle.accepted and idle.temporary


def test_set_current_on_a_speed_change_flies_the_set_point_after_it() -> None:
    flight = _auto(parse_yaml_mission(AT_SPEED))
    out = fl.set_current(flight, 1)
    assert out.decision.accepted and fl.mission_state(out.flight)[0] == 2


# ---- the run log and VFR_HUD ---------------------------------------------------------------


def test_the_run_log_carries_the_missions_speed_set_point_and_the_surge_estimate(
    config: VehicleConfig,
) -> None:
    flying = replace(config, vehicle=replace(config.vehicle, max_speed_m_s=MAX_SPEED_M_S))
    items = parse_yaml_mission(
        "setpoints:\n  - {depth_m: 0.5, hold_s: 2.0}\n"
        "  - {depth_m: 0.5, hold_s: 2.0, speed_m_s: 0.8}\n"
    )
    rows = list(closed_loop(flying, items, max_duration_s=60.0))
    by_seq = {row.mission_seq: row.speed_ref_m_s for row in rows if row.mission_seq >= 0}
    assert by_seq == {0: 0.0, 2: m.float32(0.8)}
    assert all(row.surge_m_s == 0.0 for row in rows), "a hovering vehicle: its seam stays 0"
    assert math.isnan(rows[0].speed_ref_m_s), "no set-point before the first estimate"


def test_vfr_hud_reports_the_surge_speed_and_the_propellers_share() -> None:
    base = telemetry.Snapshot(
        time_boot_ms=0,
        armed=True,
        mode=Mode.AUTO,
        system_status=0,
        depth_m=2.0,
        heave_m_s=0.1,
        pitch_rad=0.0,
        pitch_rate_rad_s=0.0,
        thrust_n=(5.0, 2.0),
        max_thrust_n=10.0,
        sensors_healthy=True,
    )
    hover = telemetry.vfr_hud(base)
    assert (hover.airspeed, hover.groundspeed, hover.throttle) == (0.0, 0.0, 50)
    assert (hover.alt, hover.climb) == (-2.0, pytest.approx(-0.1))
    flying = telemetry.vfr_hud(replace(base, surge_m_s=0.8, propeller_share=0.25))
    assert (flying.airspeed, flying.groundspeed, flying.throttle) == (
        pytest.approx(0.8),
        pytest.approx(0.8),
        25,
    )
    assert telemetry.vfr_hud(replace(base, surge_m_s=math.nan)).airspeed == 0.0
