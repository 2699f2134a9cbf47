"""MAV_CMD_DO_CHANGE_SPEED with the real MAVProxy against the daemon and the lockstep SITL.

``wp load`` of a .waypoints with a speed change (as MAVProxy saves one) is accepted by a vehicle
configured to fly and ``wp save`` reads back the same items; the mission flies its set-points at
their speed set-points and MAVProxy's ``setspeed`` (COMMAND_LONG, as ArduSub accepts it) changes
the speed in AUTO. The shipped hover-only config refuses the same ``wp load`` with
MAV_MISSION_INVALID_PARAM2 and says why.
"""

from __future__ import annotations

from pathlib import Path

from autopilot.mavlink.mission_items import float32
from autopilot.runlog import read_run_log
from autopilot_tools.ground.missionfile.wpl import load_waypoints, write_waypoints
from autopilot_tools.ground.missionfile.yamlfile import parse_yaml_mission
from autopilot_tools.processes import running_daemon, running_sitl, stop_cleanly
from tests.support import CONFIG_PATH
from tests.support.mavproxy import MAVProxy, free_udp_port

SPEED_MISSION = """setpoints:
  - {depth_m: 0.5, hold_s: 2.0}
  - {depth_m: 0.5, hold_s: 60.0, speed_m_s: 0.6}
"""
"""Lines of the .waypoints: 0 home, 1 the hover set-point, 2 the speed change, 3 at 0.6 m/s.
The last hold is 600 samples, which the vehicle flies after ``setspeed`` is answered: the test
checks that order in MAVProxy's transcript, so the run log has samples after the command."""
SET_SPEED_M_S = 0.3


def _waypoints(tmp_path: Path) -> Path:
    path = tmp_path / "at_speed.waypoints"
    write_waypoints(path, parse_yaml_mission(SPEED_MISSION))
    return path


def _flying_config(tmp_path: Path) -> Path:
    text = CONFIG_PATH.read_text(encoding="utf-8")
    path = tmp_path / "flying.yaml"
    path.write_text(text.replace("  max_speed_m_s: 0.0 ", "  max_speed_m_s: 1.0 ", 1), "utf-8")
    return path


def test_mavproxy_loads_and_flies_a_speed_mission_and_sets_the_speed(tmp_path: Path) -> None:
    waypoints, saved = _waypoints(tmp_path), tmp_path / "saved.waypoints"
    gcs_port = free_udp_port()
    mavproxy = MAVProxy(gcs_port, tmp_path / "mavproxy.log")
    try:
        with (
            running_sitl(tmp_path) as (sitl, board_port),
            running_daemon(
                board_port, gcs_port, tmp_path, config=_flying_config(tmp_path)
            ) as daemon,
        ):
            mavproxy.expect(r"online system 1", 30.0)
            mavproxy.expect(r"AP: surface pressure", 30.0)
            mark = mavproxy.send(f"wp load {waypoints}")
            mavproxy.expect(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", since=mark)
            mark = mavproxy.send(f"wp save {saved}")
            mavproxy.expect(r"Saved 4 waypoints", since=mark)
            mark = mavproxy.send("arm throttle")
            mavproxy.expect(r"COMPONENT_ARM_DISARM: ACCEPTED", since=mark)
            mark = mavproxy.send("mode AUTO")
            mavproxy.expect(r"DO_SET_MODE: ACCEPTED", since=mark)
            mavproxy.expect(r"AP: reached item 1:", 60.0, since=mark)
            mark = mavproxy.send(f"setspeed {SET_SPEED_M_S}")
            mavproxy.expect(r"DO_CHANGE_SPEED: ACCEPTED", since=mark)
            said = rf"AP: speed {SET_SPEED_M_S:.2f} m/s"
            mavproxy.expect(said, since=mark)
            spoken = next(
                i for i, line in enumerate(mavproxy.transcript) if i >= mark and said in line
            )
            mavproxy.expect(r"AP: mission complete", 120.0, since=spoken)
            mark = mavproxy.send("disarm")
            mavproxy.expect(r"COMPONENT_ARM_DISARM: ACCEPTED", since=mark)
            stop_cleanly(daemon)
            stop_cleanly(sitl)
    finally:
        mavproxy.close()
    assert load_waypoints(saved) == load_waypoints(waypoints), "wp save reads back wp load's"
    samples = list(read_run_log(sorted((tmp_path / "logs").glob("run-*.csv"))[-1]))
    flown = [s for s in samples if s.mission_seq >= 0 and s.mode == "AUTO"]
    assert {s.speed_ref_m_s for s in flown if s.mission_seq == 1} == {0.0}
    at_speed = [s.speed_ref_m_s for s in flown if s.mission_seq == 3]
    assert at_speed[0] == float32(0.6), "the speed change applies to the set-point after it"
    assert at_speed[-1] == float32(SET_SPEED_M_S), "until setspeed overrode it"
    assert float32(0.6) in at_speed


def test_mavproxy_is_told_why_a_hover_only_vehicle_refuses_a_speed_mission(
    tmp_path: Path,
) -> None:
    gcs_port = free_udp_port()
    mavproxy = MAVProxy(gcs_port, tmp_path / "mavproxy.log")
    try:
        with (
            running_sitl(tmp_path) as (sitl, board_port),
            running_daemon(board_port, gcs_port, tmp_path) as daemon,
        ):
            mavproxy.expect(r"online system 1", 30.0)
            mavproxy.expect(r"AP: surface pressure", 30.0)
            mark = mavproxy.send(f"wp load {_waypoints(tmp_path)}")
            mavproxy.expect(r"MISSION_ACK: TYPE_MISSION: INVALID_PARAM2", since=mark)
            mavproxy.expect(r"AP: Mission rejected: item 2: speed 0.6 m/s: hover-only", since=mark)
            stop_cleanly(daemon)
            stop_cleanly(sitl)
    finally:
        mavproxy.close()
