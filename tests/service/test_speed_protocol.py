"""MAV_CMD_DO_CHANGE_SPEED through the mission protocol and as a command, against the daemon
and the lockstep SITL over UDP, and the VFR_HUD that reports the speed.

A vehicle configured to fly (``vehicle.max_speed_m_s`` 1.0) stores a mission with a speed change,
downloads it back verbatim and flies its set-points at their speed set-points (the run log's
``speed_ref_m_s``); the shipped, hover-only config refuses the same upload with
MAV_MISSION_INVALID_PARAM2 and the reason, and the command with DENIED.
"""

from __future__ import annotations

from pathlib import Path

from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.mission_items import float32
from autopilot_tools.ground.missionfile.yamlfile import parse_yaml_mission
from tests.support import CONFIG_PATH
from tests.support.flight import flight

SPEED_MISSION = """setpoints:
  - {depth_m: 0.5, hold_s: 2.0}
  - {depth_m: 0.5, hold_s: 3.0, speed_m_s: 0.6}
"""
"""Items: 0 the hover set-point, 1 the speed change, 2 the set-point at 0.6 m/s."""
MAX_SPEED_M_S = 1.0
COMMANDED_M_S = 0.4
MISSION_TIMEOUT_S = 120.0
LOGGED_AFTER_MS = 1000
"""Board time flown after the command's ACK before the run log is read: ten samples."""


def _flying_config(tmp_path: Path) -> Path:
    """The shipped config with a forward speed allowed."""
    text = CONFIG_PATH.read_text(encoding="utf-8")
    line = "  max_speed_m_s: 0.0 "
    assert line in text
    path = tmp_path / "flying.yaml"
    path.write_text(text.replace(line, f"  max_speed_m_s: {MAX_SPEED_M_S} ", 1), encoding="utf-8")
    return path


def test_a_speed_mission_is_stored_downloaded_and_flown_at_its_speed(tmp_path: Path) -> None:
    items = parse_yaml_mission(SPEED_MISSION)
    with flight(tmp_path, config=_flying_config(tmp_path)) as f:
        gcs = f.gcs
        assert gcs.upload(items) == mavlink2.MAV_MISSION_ACCEPTED
        assert gcs.download() == items, "the speed change is stored as it was sent"
        hud = gcs.wait("VFR_HUD", 5.0)
        assert hud is not None and (hud.airspeed, hud.groundspeed) == (0.0, 0.0)
        assert gcs.arm(True) == mavlink2.MAV_RESULT_ACCEPTED
        assert gcs.mission_start() == mavlink2.MAV_RESULT_ACCEPTED
        f.wait_complete(MISSION_TIMEOUT_S)
        speed = gcs.command(mavlink2.MAV_CMD_DO_CHANGE_SPEED, 0.0, COMMANDED_M_S)
        assert speed == mavlink2.MAV_RESULT_ACCEPTED
        f.wait_text(f"speed {COMMANDED_M_S:.2f} m/s")
        first = gcs.wait("ATTITUDE", 5.0)
        assert first is not None
        later = gcs.wait(
            "ATTITUDE", 20.0, lambda m: m.time_boot_ms >= first.time_boot_ms + LOGGED_AFTER_MS
        )
        assert later is not None, "the vehicle flew on after the command"
        too_fast = gcs.command(mavlink2.MAV_CMD_DO_CHANGE_SPEED, 0.0, MAX_SPEED_M_S + 0.5)
        assert too_fast == mavlink2.MAV_RESULT_DENIED
        ground = gcs.command(mavlink2.MAV_CMD_DO_CHANGE_SPEED, 1.0, 0.5)
        assert ground == mavlink2.MAV_RESULT_DENIED, "no speed over the ground without a DVL"
        assert gcs.arm(False) == mavlink2.MAV_RESULT_ACCEPTED
        f.stop()
    rows = [s for s in f.run_log() if s.mission_seq >= 0 and s.mode == "AUTO"]
    by_seq: dict[int, set[float]] = {}
    for row in rows:
        by_seq.setdefault(row.mission_seq, set()).add(row.speed_ref_m_s)
    assert by_seq[0] == {0.0}, "before the speed change: hover"
    assert by_seq[2] >= {float32(0.6), float32(COMMANDED_M_S)}
    assert rows[-1].speed_ref_m_s == float32(COMMANDED_M_S), "the command holds to the end"
    assert all(row.surge_m_s == 0.0 for row in rows), "a hovering vehicle's surge seam"


def test_a_hover_only_vehicle_refuses_a_speed_mission_and_command_saying_why(
    tmp_path: Path,
) -> None:
    items = parse_yaml_mission(SPEED_MISSION)
    with flight(tmp_path) as f:
        gcs = f.gcs
        assert gcs.upload(items) == mavlink2.MAV_MISSION_INVALID_PARAM2
        f.wait_text("item 1: speed 0.6 m/s: hover-only vehicle (vehicle.max_speed_m_s 0)")
        assert gcs.download() == (), "nothing stored"
        hover = parse_yaml_mission(SPEED_MISSION.replace("speed_m_s: 0.6", "speed_m_s: 0.0"))
        assert gcs.upload(hover) == mavlink2.MAV_MISSION_ACCEPTED, "speed 0 is hovering"
        speed = gcs.command(mavlink2.MAV_CMD_DO_CHANGE_SPEED, 0.0, 0.6)
        assert speed == mavlink2.MAV_RESULT_DENIED
        f.wait_text("speed 0.6 m/s: hover-only vehicle")
        hud = gcs.wait("VFR_HUD", 5.0)
        assert hud is not None and (hud.airspeed, hud.groundspeed, hud.heading) == (0.0, 0.0, 0)
        f.stop()
