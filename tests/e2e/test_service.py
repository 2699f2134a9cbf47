"""The onboard service end to end: SITL, daemon and ground station as processes over UDP."""

from __future__ import annotations

import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
from pymavlink import mavutil

from autopilot.mavlink.dialect import delphin as mavlink2
from tests.support import ROOT
from tests.support.flight import flight

BOUND_TOL_N = 1e-9
DEPTH_TOL_M = 0.25
"""How close to a held depth the noisy, lagging telemetry must come."""


def tlog_frames(path: Path) -> int:
    """Walk a tlog record by record; fails unless the file ends exactly at a frame boundary."""
    data = path.read_bytes()
    offset = frames = 0
    while offset < len(data):
        assert len(data) - offset >= 8 + 8, f"truncated record at {offset}"
        stamp = struct.unpack(">Q", data[offset : offset + 8])[0]
        assert stamp > 1_600_000_000_000_000, "µs since the epoch"
        frame = data[offset + 8 :]
        if frame[0] == 0xFD:  # MAVLink 2: 10-byte header, CRC, optional 13-byte signature
            length = 12 + frame[1] + (13 if frame[2] & 0x01 else 0)
        else:  # a ground station may speak MAVLink 1 until it hears MAVLink 2
            assert frame[0] == 0xFE, f"no MAVLink frame at {offset + 8}"
            length = 8 + frame[1]
        assert len(frame) >= length, f"partial frame at {offset + 8}"
        offset += 8 + length
        frames += 1
    return frames


def test_identity_version_and_unsupported_commands(tmp_path: Path) -> None:
    with flight(tmp_path) as f:
        hb = f.wait_status(mavlink2.MAV_STATE_STANDBY)
        assert hb.autopilot == mavlink2.MAV_AUTOPILOT_GENERIC
        assert hb.base_mode & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert not hb.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
        assert hb.custom_mode == 0
        result = f.gcs.command(
            mavlink2.MAV_CMD_REQUEST_MESSAGE, float(mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        )
        assert result == mavlink2.MAV_RESULT_ACCEPTED
        version = f.gcs.wait("AUTOPILOT_VERSION", 5.0)
        assert version is not None
        assert version.capabilities & mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        assert version.capabilities & mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        assert version.capabilities & mavlink2.MAV_PROTOCOL_CAPABILITY_FTP
        assert f.gcs.command(mavlink2.MAV_CMD_NAV_LAND) == mavlink2.MAV_RESULT_UNSUPPORTED
        assert (
            f.gcs.command(mavlink2.MAV_CMD_REQUEST_MESSAGE, 9999.0)
            == mavlink2.MAV_RESULT_UNSUPPORTED
        )
        assert f.gcs.set_mode(3) == mavlink2.MAV_RESULT_TEMPORARILY_REJECTED  # AUTO, no mission
        assert f.gcs.set_mode(77) == mavlink2.MAV_RESULT_DENIED  # no such mode
        assert f.gcs.wait("SYS_STATUS", 5.0) is not None
        assert f.gcs.wait("MISSION_CURRENT", 5.0) is not None
        f.stop()


def test_arm_depth_hold_telemetry_and_clean_stop(tmp_path: Path) -> None:
    with flight(tmp_path) as f:
        gcs = f.gcs
        assert gcs.arm(True) == mavlink2.MAV_RESULT_ACCEPTED
        assert gcs.set_mode(2) == mavlink2.MAV_RESULT_ACCEPTED  # DEPTH_HOLD (ArduSub's ALT_HOLD)
        hb = gcs.wait(
            "HEARTBEAT", 5.0, lambda m: m.type == mavlink2.MAV_TYPE_SUBMARINE and m.custom_mode == 2
        )
        assert hb is not None and hb.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
        assert mavutil.mode_string_v10(hb) == "ALT_HOLD"
        assert hb.system_status == mavlink2.MAV_STATE_ACTIVE
        assert (
            gcs.command(mavlink2.MAV_CMD_DO_CHANGE_ALTITUDE, -1.5) == mavlink2.MAV_RESULT_ACCEPTED
        )
        assert gcs.command(mavlink2.MAV_CMD_DO_CHANGE_ALTITUDE, -10.0) == mavlink2.MAV_RESULT_DENIED
        f.wait_text("outside")
        position = gcs.wait(
            "GLOBAL_POSITION_INT", 60.0, lambda m: abs(m.relative_alt + 1500) < DEPTH_TOL_M * 1000
        )
        assert position is not None, "the vehicle reaches 1.5 m (relative_alt = −depth in mm)"
        hud = gcs.wait("VFR_HUD", 5.0)
        assert hud is not None and hud.alt < -1.0, "VFR_HUD.alt is −depth"
        assert gcs.arm(False) == mavlink2.MAV_RESULT_ACCEPTED
        f.stop()
        log = f.daemon.log()
        assert "Traceback" not in log
    samples = f.run_log()
    held = [s for s in samples if s.mode == "DEPTH_HOLD"]
    assert len(held) > 100
    u = np.array([[s.u_front_n, s.u_rear_n] for s in held])
    du = np.array([[s.du_front_n, s.du_rear_n] for s in held])
    assert np.all(u >= 0.7 - BOUND_TOL_N) and np.all(u <= 10.0 + BOUND_TOL_N)
    assert np.all(np.abs(du) <= 2.0 + BOUND_TOL_N)
    assert {s.depth_ref_m for s in held} >= {1.5}
    stamps = np.array([s.t_s for s in samples])
    np.testing.assert_allclose(
        np.diff(stamps), 0.1, atol=1e-6, err_msg="one row per sample, none missed"
    )
    assert tlog_frames(f.tlog()) > 100
    # pymavlink reads the tlog back too, to its end.
    reader = mavutil.mavlink_connection(str(f.tlog()), dialect="common")
    kinds = set()
    while (msg := reader.recv_match()) is not None:
        kinds.add(msg.get_type())
    assert {"HEARTBEAT", "SCALED_PRESSURE2", "SET_ACTUATOR_CONTROL_TARGET"} <= kinds


def test_bad_config_stops_before_any_link_opens(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    text = (ROOT / "configs" / "delphin2.yaml").read_text()
    bad.write_text(
        text.replace("vehicle_link: udpout:127.0.0.1:14560", "vehicle_link: carrier-pigeon")
    )
    proc = subprocess.run(
        [sys.executable, "-m", "autopilot", "--config", str(bad)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
        check=False,
    )
    assert proc.returncode == 2
    assert "service.vehicle_link" in proc.stderr and str(bad) in proc.stderr
    assert "Traceback" not in proc.stderr
