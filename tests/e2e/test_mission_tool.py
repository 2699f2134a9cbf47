"""``autopilot-mission`` against the real daemon, bad items over the wire, and restarts."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from autopilot.mavlink import mission_items as m
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot_tools.ground.gcs import GroundStation
from autopilot_tools.ground.missionfile import load_mission
from autopilot_tools.processes import running_daemon, running_sitl, stop_cleanly
from tests.support import ROOT
from tests.support.flight import flight
from tests.support.mavproxy import free_udp_port

MISSIONS = ROOT / "configs" / "missions"


def tool(port: int, *args: str) -> subprocess.CompletedProcess[str]:
    command = [
        sys.executable,
        "-m",
        "autopilot_tools.ground.mission_tool",
        "--link",
        f"udpin:127.0.0.1:{port}",
    ]
    return subprocess.run(
        [*command, *args], capture_output=True, text=True, timeout=60, cwd=ROOT, check=False
    )


def test_the_tool_uploads_every_format_downloads_clears_starts(tmp_path: Path) -> None:
    port = free_udp_port()
    with (
        running_sitl(tmp_path) as (sitl, board_port),
        running_daemon(board_port, port, tmp_path) as daemon,
    ):
        for name in ("tank_test.yaml", "tank_test.plan", "tank_test.waypoints"):
            done = tool(port, "upload", str(MISSIONS / name))
            assert done.returncode == 0, done.stdout + done.stderr
            assert "3 set-points" in done.stdout
            saved = tmp_path / f"down-{name}"
            done = tool(port, "download", "--out", str(saved))
            assert done.returncode == 0, done.stderr
            assert load_mission(saved) == load_mission(MISSIONS / name), (
                f"{name} reads back as sent"
            )
        listing = tool(port, "download")
        assert "home (not flown)" in listing.stdout and "depth 3.00 m  hold 60 s" in listing.stdout
        status = tool(port, "status")
        assert status.returncode == 0 and "disarmed" in status.stdout and "of 3" in status.stdout
        started = tool(port, "start")
        assert started.returncode == 0, started.stdout
        refused = tool(port, "clear")
        assert refused.returncode == 1 and "MAV_MISSION_DENIED" in refused.stdout, (
            "not while AUTO flies"
        )
        status = tool(port, "status")
        assert "AUTO (3), armed" in status.stdout
        stop_cleanly(daemon)
        stop_cleanly(sitl)


def test_a_malformed_file_names_its_line_and_exits_2(tmp_path: Path) -> None:
    bad = tmp_path / "bad.waypoints"
    lines = (MISSIONS / "tank_test.waypoints").read_text().splitlines()
    lines[2] = lines[2].replace("\t16\t", "\tsixteen\t")
    bad.write_text("\n".join(lines) + "\n")
    done = tool(free_udp_port(), "upload", str(bad))
    assert done.returncode == 2
    assert str(bad) in done.stderr and ":3" in done.stderr


BAD_ITEMS = [
    ("unsupported command", {"command": mavlink2.MAV_CMD_NAV_LAND}, m.MAV_MISSION_UNSUPPORTED),
    ("unsupported frame", {"frame": mavlink2.MAV_FRAME_LOCAL_NED}, m.MAV_MISSION_UNSUPPORTED_FRAME),
    ("deeper than the maximum", {"z": -3.9}, m.MAV_MISSION_INVALID_PARAM7),
    ("above the surface", {"z": 0.5}, m.MAV_MISSION_INVALID_PARAM7),
    ("NaN depth", {"z": math.nan}, m.MAV_MISSION_INVALID_PARAM7),
    ("infinite hold", {"param1": math.inf}, m.MAV_MISSION_INVALID_PARAM1),
    ("negative hold", {"param1": -1.0}, m.MAV_MISSION_INVALID_PARAM1),
    ("negative band", {"param2": -0.2}, m.MAV_MISSION_INVALID_PARAM2),
    ("NaN band", {"param2": math.nan}, m.MAV_MISSION_INVALID_PARAM2),
]


def test_bad_items_over_udp_get_their_result_and_leave_the_mission(tmp_path: Path) -> None:
    good = load_mission(MISSIONS / "tank_test.yaml")
    with flight(tmp_path) as f:
        assert f.gcs.upload(good) == m.MAV_MISSION_ACCEPTED
        for what, change, expected in BAD_ITEMS:
            bad = (*good[:1], m.MissionItem(**{**good[1].__dict__, **change}), *good[2:])
            assert f.gcs.upload(bad) == expected, what
            assert f.gcs.download() == good, f"{what}: stored mission unchanged"
        f.stop()


@pytest.mark.parametrize("signal_name", ["SIGTERM", "SIGKILL"])
def test_mission_and_parameters_survive_a_restart(tmp_path: Path, signal_name: str) -> None:
    good = load_mission(MISSIONS / "tank_test.waypoints")
    gcs = GroundStation()
    try:
        with running_sitl(tmp_path) as (sitl, board_port):
            with running_daemon(board_port, gcs.port, tmp_path) as daemon:
                gcs.wait_heartbeat(30.0)
                ready = gcs.wait(
                    "HEARTBEAT", 30.0, lambda msg: msg.system_status == mavlink2.MAV_STATE_STANDBY
                )
                assert ready is not None
                assert gcs.upload(good) == m.MAV_MISSION_ACCEPTED
                assert gcs.set_param("MPC_RW", 3.5) == pytest.approx(3.5)
                assert gcs.arm(True) == mavlink2.MAV_RESULT_ACCEPTED
                daemon.stop(getattr(signal, signal_name))
            with running_daemon(board_port, gcs.port, tmp_path) as daemon:
                hb = gcs.wait(
                    "HEARTBEAT", 30.0, lambda msg: msg.type == mavlink2.MAV_TYPE_SUBMARINE
                )
                assert hb is not None
                assert not hb.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED, "comes up disarmed"
                assert gcs.download() == good
                assert gcs.params()["MPC_RW"] == pytest.approx(3.5)
                stop_cleanly(daemon)
            stop_cleanly(sitl)
    finally:
        gcs.close()


def _plan_with(tmp_path: Path, count: int) -> Path:
    plan = json.loads((MISSIONS / "tank_test.plan").read_text())
    entry = plan["mission"]["items"][0]
    plan["mission"]["items"] = [dict(entry, doJumpId=i + 1) for i in range(count)]
    path = tmp_path / f"items-{count}.plan"
    path.write_text(json.dumps(plan))
    return path


@pytest.mark.parametrize("count", [m.MAX_ITEMS + 1, 100_000])
def test_a_plan_with_too_many_items_exits_2_before_any_link_opens(
    tmp_path: Path, count: int
) -> None:
    """Issue 15: 100 000 items passed the file check, then struct.error, exit 1."""
    path = _plan_with(tmp_path, count)
    done = tool(free_udp_port(), "upload", str(path))
    assert done.returncode == 2, done.stderr
    assert str(path) in done.stderr and "Traceback" not in done.stderr


def test_a_waypoint_file_without_its_header_is_not_called_yaml(tmp_path: Path) -> None:
    path = tmp_path / "lost_header.waypoints"
    path.write_text("\n".join((MISSIONS / "tank_test.waypoints").read_text().splitlines()[1:]))
    done = tool(free_udp_port(), "upload", str(path))
    assert done.returncode == 2
    assert f"{path}:1:" in done.stderr and "QGC WPL 110" in done.stderr
    assert "YAML" not in done.stderr


def test_an_empty_file_never_clears_the_stored_mission_clear_does(tmp_path: Path) -> None:
    """Issue 15: a header-only .waypoints uploaded "0 items" and wiped the stored mission."""
    empty = {
        "header_only.waypoints": "QGC WPL 110\n",
        "home_only.waypoints": (MISSIONS / "tank_test.waypoints").read_text().splitlines()[0]
        + "\n"
        + (MISSIONS / "tank_test.waypoints").read_text().splitlines()[1]
        + "\n",
        "no_items.plan": _plan_with(tmp_path, 0).read_text(),
    }
    port = free_udp_port()
    with running_daemon(1, port, tmp_path) as daemon:
        assert tool(port, "upload", str(MISSIONS / "tank_test.yaml")).returncode == 0
        for name, text in empty.items():
            path = tmp_path / name
            path.write_text(text)
            done = tool(port, "upload", str(path))
            assert done.returncode == 2, (name, done.stdout, done.stderr)
            assert "autopilot-mission clear" in done.stderr
        assert "depth 3.00 m" in tool(port, "download").stdout, "the stored mission is kept"
        assert tool(port, "download", "--out", str(tmp_path / "kept.plan")).returncode == 0
        cleared = tool(port, "clear")
        assert cleared.returncode == 0 and "cleared" in cleared.stdout
        assert tool(port, "download").stdout.strip() == ""
        nothing = tool(port, "download", "--out", str(tmp_path / "none.waypoints"))
        assert nothing.returncode == 1 and "no mission" in nothing.stdout
        assert not (tmp_path / "none.waypoints").exists()
        stop_cleanly(daemon)
