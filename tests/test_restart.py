"""Issue 15: a service killed under water comes back measuring the true depth, failsafes intact.

Three real processes: the lockstep SITL, the daemon (SIGKILLed at 2 m in AUTO, then started
again on the same state directory, as systemd would) and a pymavlink ground station.
"""

from __future__ import annotations

import signal
from pathlib import Path

import pytest

from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.mission_items import MAV_MISSION_ACCEPTED, waypoint
from autopilot_tools.ground.gcs import GroundStation
from autopilot_tools.processes import running_daemon
from tests.flight import READY_TIMEOUT_S, Flight, flight

DEPTH_M = 2.0
DEPTH_TOL_M = 0.05
"""The issue's bound on the depth reported after the restart against the true depth."""
LOWERED_MAX_DEPTH_M = 2.3
HEAVIER_N = -12.0
"""A buoyancy loss the thrusters cannot hold (their range is 1.4–20 N downward)."""
DEPTH_HOLD = 2
FLOAT32_REL = 1e-7
"""PARAM_VALUE carries a float32."""


def _reach(f: Flight, gcs: GroundStation, depth_m: float) -> None:
    msg = gcs.wait(
        "GLOBAL_POSITION_INT",
        60.0,
        lambda m: abs(-m.relative_alt / 1000.0 - depth_m) < 0.05 and abs(m.vz) < 3,
    )
    assert msg is not None, f"never at {depth_m} m; daemon log:\n{f.daemon.log()}"


def test_killed_at_2_m_in_auto_the_restarted_service_reports_the_true_depth(
    tmp_path: Path,
) -> None:
    sitl_extra = ("--signal-buoyancy-step", str(HEAVIER_N))
    with flight(tmp_path, sitl_extra=sitl_extra) as f:
        gcs = f.gcs
        assert gcs.upload((waypoint(0, DEPTH_M, 600.0),)) == MAV_MISSION_ACCEPTED
        assert gcs.arm(True) == mavlink2.MAV_RESULT_ACCEPTED
        assert gcs.mission_start() == mavlink2.MAV_RESULT_ACCEPTED
        _reach(f, gcs, DEPTH_M)
        f.daemon.stop(signal.SIGKILL)
        second = tmp_path / "second"
        second.mkdir()
        (second / "logs").mkdir()
        (second / "state").symlink_to(tmp_path / "state")  # the same state directory
        with running_daemon(f.sitl_port, gcs.port, second) as daemon:
            f.daemon = daemon
            f.wait_status(mavlink2.MAV_STATE_STANDBY, READY_TIMEOUT_S)
            text = f.wait_text("restarted under water")
            assert "stored surface" in text
            assert gcs.arm(True) == mavlink2.MAV_RESULT_ACCEPTED
            assert gcs.set_mode(DEPTH_HOLD) == mavlink2.MAV_RESULT_ACCEPTED
            held = gcs.command(mavlink2.MAV_CMD_DO_CHANGE_ALTITUDE, -DEPTH_M)
            assert held == mavlink2.MAV_RESULT_ACCEPTED
            _reach(f, gcs, DEPTH_M)
            echoed = gcs.set_param("FS_MAX_DEPTH", LOWERED_MAX_DEPTH_M)
            assert echoed == pytest.approx(LOWERED_MAX_DEPTH_M, rel=FLOAT32_REL)
            f.sitl.proc.send_signal(signal.SIGUSR1)  # heavier: it sinks whatever the thrust
            failsafe = f.wait_text("FAILSAFE depth", 60.0)
            assert f"{LOWERED_MAX_DEPTH_M:.2f} m limit" in failsafe
            f.stop()
    logs = sorted((second / "logs").glob("run-*.csv"))
    f.tmp_path = second
    rows = f.run_log()
    assert logs and rows
    worst = max(abs(s.depth_m - s.true_depth_m) for s in rows)
    assert worst < DEPTH_TOL_M, f"measured depth off the truth by up to {worst:.3f} m"
    assert rows[0].true_depth_m > DEPTH_M - 0.2, "the restart really was under water"
    fired = next(s for s in rows if s.mode == "SURFACE")
    assert abs(fired.true_depth_m - LOWERED_MAX_DEPTH_M) < DEPTH_TOL_M, (
        "the depth failsafe fired at FS_MAX_DEPTH of true depth"
    )
