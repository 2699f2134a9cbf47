"""``autopilot-mission`` against the real daemon, bad items over the wire, and restarts."""

from __future__ import annotations

import itertools
import json
import math
import re
import signal
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from autopilot.mavlink import mission_items as m
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot_tools.ground import mission_tool
from autopilot_tools.ground.gcs import GroundStation
from autopilot_tools.ground.missionfile import load_mission, write_mission
from autopilot_tools.processes import START_TIMEOUT_S, running_daemon, running_sitl, stop_cleanly
from tests.support import ROOT
from tests.support.flight import flight
from tests.support.mavproxy import MAVProxy, free_udp_port, heard_on
from tests.support.missions import same_items

MISSIONS = ROOT / "configs" / "missions"


def tool(port: int, *args: str) -> subprocess.CompletedProcess[str]:
    command = [
        sys.executable,
        "-m",
        "autopilot_tools.ground.mission_tool",
        "--link",
        f"udpin:127.0.0.1:{port}",
        "--timeout",
        str(START_TIMEOUT_S),
    ]
    return subprocess.run(
        [*command, *args], capture_output=True, text=True, timeout=60, cwd=ROOT, check=False
    )


def test_the_tool_uploads_every_format_downloads_clears_starts(tmp_path: Path) -> None:
    """Real time, so that the mission is still flying when ``clear`` is refused; the GCS
    failsafe off, so that the gaps between the tool's runs are no lost ground station."""
    port = free_udp_port()
    with (
        running_sitl(tmp_path, lockstep=False) as (sitl, board_port),
        running_daemon(board_port, port, tmp_path) as daemon,
    ):
        done = tool(port, "param", "set", "FS_GCS_ACTION", "0")
        assert done.returncode == 0 and "FS_GCS_ACTION = 0.0 (was 3.0)" in done.stdout, done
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
        assert started.returncode == 0 and "mission started at item 1" in started.stdout, started
        refused = tool(port, "clear")
        assert refused.returncode == 1, "not while AUTO flies"
        assert "clear refused: MAV_MISSION_DENIED: Mission denied: AUTO is flying" in (
            refused.stdout
        )
        status = tool(port, "status")
        assert "vehicle 1: AUTO, armed, ACTIVE" in status.stdout, status.stdout
        assert "mission: item 1 of 3, active" in status.stdout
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
    """Too many items are refused by the file check, naming the file, never a struct.error."""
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
    """A header-only .waypoints is refused, never uploaded as "0 items" over the stored mission."""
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


# --- every format to every other and back -------------------------------------------------

FORMATS = {"yaml": "tank_test.yaml", "plan": "tank_test.plan", "waypoints": "tank_test.waypoints"}


def download_as(gcs: GroundStation, path: Path) -> Path:
    """What ``download --out PATH`` does: the stored mission, written in the format it names."""
    return write_mission(path, gcs.download())


def test_every_format_converts_to_every_other_and_back(tmp_path: Path) -> None:
    """Upload A, download as B, upload B, download as A: the same items as A's file, for every
    ordered pair of formats, and for a mission carrying what YAML's optional keys are for."""
    rich = tmp_path / "rich.waypoints"
    rich.write_text(
        "QGC WPL 110\n"
        "0\t1\t0\t16\t0\t0\t0\t0\t50.93456785\t-1.41234565\t584.09\t1\n"
        "1\t0\t3\t16\t60\t0\t0\tnan\t50.9346\t-1.4124\t-1.5\t1\n"
        "2\t0\t6\t16\t30\t0.5\t0\t90\t0\t0\t-2.5\t1\n"
    )
    gcs = GroundStation()
    try:
        with running_daemon(1, gcs.port, tmp_path) as daemon:
            gcs.wait_heartbeat(30.0)
            for a, b in itertools.permutations(FORMATS, 2):
                original = load_mission(MISSIONS / FORMATS[a])
                assert gcs.upload(original) == m.MAV_MISSION_ACCEPTED
                there = download_as(gcs, tmp_path / f"{a}-as.{b}")
                assert gcs.upload(load_mission(there)) == m.MAV_MISSION_ACCEPTED
                back = download_as(gcs, tmp_path / f"{a}-via-{b}.{a}")
                assert load_mission(back) == original, f"{a} → {b} → {a}"
            for b in ("yaml", "waypoints"):
                assert gcs.upload(load_mission(rich)) == m.MAV_MISSION_ACCEPTED
                there = download_as(gcs, tmp_path / f"rich-as.{b}")
                assert gcs.upload(load_mission(there)) == m.MAV_MISSION_ACCEPTED
                back = download_as(gcs, tmp_path / f"rich-via-{b}.waypoints")
                assert same_items(load_mission(back), load_mission(rich)), f"waypoints → {b} → back"
            stop_cleanly(daemon)
    finally:
        gcs.close()


# --- the commands, their answers and their refusals -----------------------------------------


def run(capsys: pytest.CaptureFixture[str], port: int, *args: str) -> tuple[int, str, str]:
    """The tool's main in this process (the same code as the command, without an interpreter
    start per call): exit status, stdout, stderr."""
    link = ["--link", f"udpin:127.0.0.1:{port}", "--timeout", str(START_TIMEOUT_S)]
    code = mission_tool.main([*link, *args])
    out, err = capsys.readouterr()
    return code, out, err


def test_commands_answer_with_the_vehicles_reasons(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A daemon with no board: not calibrated, so arming is refused, and says why."""
    port = free_udp_port()
    with running_daemon(1, port, tmp_path) as daemon:
        code, out, _ = run(capsys, port, "status")
        assert code == 0 and "vehicle 1: STANDBY (STABILIZE), disarmed" in out
        assert "arming would be refused:\n  PreArm: surface pressure not calibrated yet" in out
        assert run(capsys, port, "arm")[:2] == (
            1,
            "arm refused: TEMPORARILY_REJECTED: arming refused: surface pressure not "
            "calibrated yet\n",
        )
        code, out, _ = run(capsys, port, "mode", "AUTO")
        assert (code, out) == (
            1,
            "mode AUTO refused: TEMPORARILY_REJECTED: AUTO refused: no mission stored\n",
        )
        assert run(capsys, port, "mode", "alt_hold")[:2] == (0, "mode DEPTH_HOLD (ALT_HOLD)\n")
        assert run(capsys, port, "mode", "0")[:2] == (0, "mode STANDBY (STABILIZE)\n")
        code, _, err = run(capsys, port, "mode", "5")
        assert code == 2 and "unknown mode '5'; the modes are STANDBY (STABILIZE)" in err
        assert run(capsys, port, "disarm", "--force")[:2] == (0, "disarmed\n")
        assert run(capsys, port, "param", "get", "MPC_RW")[:2] == (0, "MPC_RW = 0.5\n")
        assert run(capsys, port, "param", "set", "MPC_RW", "2")[:2] == (
            0,
            "MPC_RW = 2.0 (was 0.5)\n",
        )
        code, out, _ = run(capsys, port, "param", "set", "MPC_NC", "500")
        assert code == 1
        assert out.startswith("param set refused: MPC_NC stays 8.0: refused MPC_NC: 500 outside")
        assert run(capsys, port, "param", "get", "NOPE")[:2] == (
            1,
            "the vehicle has no parameter NOPE\n",
        )
        assert run(capsys, port, "param", "set", "MPC_RW", "abc")[0] == 2
        code, out, _ = run(capsys, port, "param", "list")
        assert code == 0 and re.search(r"^MPC_RW\s+2\.0$", out, re.M) and "FS_GCS_TOUT" in out
        code, out, _ = run(capsys, port, "upload", "tank_test")
        assert code == 0 and out.startswith("uploaded 3 items (3 set-points) from tank_test (")
        stop_cleanly(daemon)


def test_download_names_the_one_reason_a_format_cannot_hold_the_mission(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    port = free_udp_port()
    int_frames = tmp_path / "int.waypoints"
    int_frames.write_text(
        (MISSIONS / "tank_test.waypoints").read_text().replace("\t3\t16\t", "\t6\t16\t")
    )
    with running_daemon(1, port, tmp_path) as daemon:
        assert run(capsys, port, "upload", str(int_frames))[0] == 0
        out_plan = tmp_path / "int.plan"
        code, out, _ = run(capsys, port, "download", "--out", str(out_plan))
        assert code == 1 and not out_plan.exists()
        assert out == (
            f"cannot write {out_plan}: item 0: frame 6 (GLOBAL_RELATIVE_ALT_INT) cannot be "
            "written as .plan: QGroundControl edits frame 3 (GLOBAL_RELATIVE_ALT) and uploads "
            "that; write .waypoints or YAML\n"
        )
        code, out, _ = run(capsys, port, "download", "--out", str(tmp_path / "int.yaml"))
        assert code == 0 and "frame: 6" in (tmp_path / "int.yaml").read_text()
        code, _, err = run(capsys, port, "download", "--out", str(tmp_path / "int.txt"))
        assert code == 2 and err == (
            f"autopilot-mission: {tmp_path / 'int.txt'}: extension '.txt'; a mission file is "
            ".yaml (or .yml), .plan or .waypoints\n"
        )
        stop_cleanly(daemon)


def test_no_heartbeat_says_where_it_listened_and_where_the_autopilot_sends(
    capsys: pytest.CaptureFixture[str],
) -> None:
    port = free_udp_port()
    code = mission_tool.main(["--link", f"udpin:127.0.0.1:{port}", "--timeout", "0.3", "status"])
    err = capsys.readouterr().err
    assert code == 1
    assert f"no vehicle heartbeat within 0.3 s on udpin:127.0.0.1:{port}" in err
    assert "the autopilot sends to udpout:127.0.0.1:14550" in err and f"port {port}" in err
    assert "MAVProxy" in err


# --- beside MAVProxy, and after it has left -------------------------------------------------

GCS_TIMEOUT_S = 3.0
"""FS_GCS_TOUT for the test: longer than the tool's 1 s heartbeat period with room for a busy
machine, short enough to wait for."""


@contextmanager
def silent_station(port: int) -> Iterator[GroundStation]:
    """A ground station on ``port`` that sends no heartbeat (commands do not count)."""
    station = GroundStation(f"udpin:127.0.0.1:{port}")
    try:
        station.wait_heartbeat(START_TIMEOUT_S)
        yield station
    finally:
        station.close()


def watch_gcs_failsafe(station: GroundStation) -> bool:
    text = station.wait("STATUSTEXT", START_TIMEOUT_S, lambda msg: "FAILSAFE gcs" in msg.text)
    return text is not None


def test_beside_mavproxy_and_after_it_left_the_tool_keeps_the_vehicle_in_touch(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """MAVProxy on the autopilot's first link, passing it on with --out; the tool through
    MAVProxy's --out and on the autopilot's second link. MAVProxy leaves the vehicle armed, the
    GCS failsafe latches; the tool says why it cannot start, clears it, and starts the mission
    long after MAVProxy went, without tripping the failsafe (its heartbeats count)."""
    mavproxy_port, second, forwarded = free_udp_port(), free_udp_port(), free_udp_port()
    mavproxy: MAVProxy | None = None
    try:
        with (
            running_sitl(tmp_path) as (sitl, board_port),
            running_daemon(
                board_port, mavproxy_port, tmp_path, "--gcs", f"udpout:127.0.0.1:{second}"
            ) as daemon,
        ):
            heard_on(mavproxy_port)  # MAVProxy once the daemon sends, as tests/mavproxy.py says
            mavproxy = MAVProxy(
                mavproxy_port, tmp_path / "mavproxy.log", outputs=(f"udp:127.0.0.1:{forwarded}",)
            )
            mavproxy.expect(r"online system 1", 30.0)
            code, _, err = run(capsys, mavproxy_port, "status")
            assert code == 2 and f"UDP port {mavproxy_port} (127.0.0.1) is taken" in err
            assert "--out udp:127.0.0.1:14551" in err and "--gcs udpout:127.0.0.1:14551" in err
            code, out, _ = run(capsys, forwarded, "upload", "tank_test")
            assert code == 0 and "3 set-points" in out, "through MAVProxy's --out"
            code, out, _ = run(capsys, second, "status")
            assert code == 0 and "mission: item 0 of 3, not started" in out, "the second link"
            mavproxy.expect(r"Received \d+ parameters", 30.0)  # before it can set one
            mark = mavproxy.send(f"param set FS_GCS_TOUT {GCS_TIMEOUT_S:g}")
            mavproxy.expect(rf"AP: set FS_GCS_TOUT={GCS_TIMEOUT_S:g}", since=mark)
            mark = mavproxy.send("arm throttle")
            mavproxy.expect(r"COMPONENT_ARM_DISARM: ACCEPTED", since=mark)
            with silent_station(second) as watcher:
                mavproxy.close()
                assert watch_gcs_failsafe(watcher), "the vehicle noticed MAVProxy leave"
            code, out, _ = run(capsys, second, "start")
            assert code == 1 and out.startswith(
                "start refused: DENIED: AUTO refused: failsafe gcs is latched"
            ), out
            code, out, _ = run(capsys, second, "status")
            assert "PreArm: failsafe latched: gcs (no ground-station heartbeat for" in out
            assert run(capsys, second, "disarm")[0] == 0
            code, out, _ = run(capsys, second, "mode", "STANDBY")
            assert code == 0 and "failsafes cleared: gcs" in out
            # Again without the tool's heartbeats, so that the start below comes when the last
            # heartbeat of any ground station is older than FS_GCS_TOUT.
            with silent_station(second) as watcher:
                assert watcher.arm(True) == mavlink2.MAV_RESULT_ACCEPTED
                assert watch_gcs_failsafe(watcher), "no ground station for FS_GCS_TOUT"
                assert watcher.arm(False) == mavlink2.MAV_RESULT_ACCEPTED
                assert watcher.set_mode(0) == mavlink2.MAV_RESULT_ACCEPTED
            code, out, _ = run(capsys, second, "start", "--follow")
            assert code == 0 and "mission complete" in out, out
            assert "FAILSAFE" not in out
            stop_cleanly(daemon)
            stop_cleanly(sitl)
    finally:
        if mavproxy is not None:
            mavproxy.close()
