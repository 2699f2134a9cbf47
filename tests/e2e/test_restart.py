"""A service killed under water comes back measuring the true depth, failsafes intact.

Three real processes: the lockstep SITL, the daemon (SIGKILLed at 2 m in AUTO, then started
again on the same state directory, as systemd would) and a pymavlink ground station.
"""

from __future__ import annotations

import json
import signal
from pathlib import Path
from typing import Any

import pytest

from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.mission_items import MAV_MISSION_ACCEPTED, waypoint
from autopilot_tools.ground.gcs import GroundStation
from autopilot_tools.processes import running_daemon
from tests.support.flight import READY_TIMEOUT_S, Flight, flight

DEPTH_M = 2.0
DEPTH_TOL_M = 0.05
"""The bound on the depth reported after the restart against the true depth."""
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
            f.wait_prearm()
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


BAD_SURFACE_HPA = 1100.0
"""Above every air pressure (870..1090 hPa in the config): a stored surface no calibration
could have made. Trusted, a restart at a true 2.40 m would measure 1.51 m."""
UNDER_WATER_M = 2.4
SURFACING_TOL_M = 0.1
"""A calibration made once the vehicle is at rest at the surface (``service.calibration_steady_m``;
docs/safety.md) is off by its draft and the sensor's noise, never by a rise still under way."""


def test_a_stored_surface_that_is_not_air_pressure_is_not_trusted_after_a_restart_under_water(
    tmp_path: Path,
) -> None:
    """Killed at 2.40 m, restarted with 1100 hPa stored: the service refuses the stored
    surface and says so, is not ready (MAV_STATE_BOOT, thrusters stopped) while the pressure is
    not air, calibrates once the buoyant vehicle has risen to the surface, and every depth it
    measures from then on is the true one."""
    with flight(tmp_path) as f:
        gcs = f.gcs
        assert gcs.upload((waypoint(0, UNDER_WATER_M, 600.0),)) == MAV_MISSION_ACCEPTED
        assert gcs.arm(True) == mavlink2.MAV_RESULT_ACCEPTED
        assert gcs.mission_start() == mavlink2.MAV_RESULT_ACCEPTED
        _reach(f, gcs, UNDER_WATER_M)
        f.daemon.stop(signal.SIGKILL)
        surface = tmp_path / "state" / "surface.json"
        stored = json.loads(surface.read_text())
        surface.write_text(json.dumps({**stored, "hpa": BAD_SURFACE_HPA}))
        second = tmp_path / "second"
        second.mkdir()
        (second / "logs").mkdir()
        (second / "state").symlink_to(tmp_path / "state")
        heard: list[Any] = []
        gcs.on_message = heard.append  # in order of arrival, from the restart on
        with running_daemon(f.sitl_port, gcs.port, second) as daemon:
            f.daemon = daemon
            refused = f.wait_text("surface.json refused")
            assert f"{BAD_SURFACE_HPA:g} hPa, not an air pressure" in refused
            assert "not air pressure" in f.wait_text("not calibrating")
            f.wait_text("surface pressure 101", READY_TIMEOUT_S)  # risen: calibrated afresh
            f.wait_status(mavlink2.MAV_STATE_STANDBY)
            f.stop()
    assert (tmp_path / "state" / "surface.json.corrupt-1").exists()
    calibrated = next(
        i
        for i, m in enumerate(heard)
        if m.get_type() == "STATUSTEXT" and "surface pressure" in m.text
    )
    vehicle = [
        m
        for m in heard[:calibrated]
        if m.get_type() == "HEARTBEAT" and m.type == mavlink2.MAV_TYPE_SUBMARINE
    ]
    assert vehicle, "heard the restarted service before it calibrated"
    assert {m.system_status for m in vehicle} == {mavlink2.MAV_STATE_BOOT}, "not ready till then"
    f.tmp_path = second
    rows = f.run_log()
    assert rows, "it flew after the calibration"
    assert rows[0].true_depth_m < SURFACING_TOL_M, "calibrated at the surface, not under water"
    worst = max(abs(s.depth_m - s.true_depth_m) for s in rows)
    assert worst < SURFACING_TOL_M, f"measured depth off the truth by up to {worst:.3f} m"
