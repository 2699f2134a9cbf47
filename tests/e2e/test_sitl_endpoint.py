"""The SITL vehicle process over real UDP: its sensor stream, its thrusters, lockstep."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from autopilot.config import VehicleConfig
from autopilot.core.control.controller import Controller
from autopilot.core.vehicle.mission import Progress, advance, target
from autopilot.core.vehicle.sensing import depth_from_pressure
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.mission_items import setpoints
from autopilot_tools.ground.missionfile.yamlfile import load_yaml_mission
from autopilot_tools.processes import running_sitl
from tests.support import ROOT
from tests.support.board import Client, samples

RPM_TOL = 40.0
"""Sensor noise (5 rpm) plus the rounding of ESC_STATUS to whole rpm, with margin."""


def test_sensor_stream_and_thrust_following_commands(tmp_path: Path, config: VehicleConfig) -> None:
    max_rpm = config.thrusters.max_rpm
    with running_sitl(tmp_path) as (_, port):
        client = Client(port)
        client.send(mavlink2.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
        stamps, rpms, depths = [], [], []
        heartbeat_seen = False
        for t_ms, group in samples(client):
            stamps.append(t_ms)
            rpms.append(group["ESC_STATUS"].rpm[:2])
            depths.append(-group["SIM_STATE"].alt)
            assert group["ATTITUDE"].time_boot_ms == t_ms
            assert group["ESC_STATUS"].time_usec == t_ms * 1000
            k = len(stamps)
            if k <= 30:
                client.command(t_ms, 1500.0, 1500.0, max_rpm)  # 3 s at 1500 rpm
            elif k <= 60:
                client.command(t_ms, 200.0, -200.0, max_rpm)  # inside the dead band
            else:
                break
        for msg in client.messages():
            if msg.get_type() == "HEARTBEAT":
                heartbeat_seen = True
                break
        client.close()
    assert np.all(np.diff(stamps) == 100), "one sample per 0.1 s of simulated time, stamped"
    assert stamps[0] == 0
    rpm = np.array(rpms, dtype=float)
    np.testing.assert_allclose(rpm[25:31], 1500.0, atol=RPM_TOL)  # the lag has settled
    assert rpm[1, 0] < 1500.0 - RPM_TOL, "the rotor lags the command"
    np.testing.assert_allclose(rpm[55:61], 0.0, atol=RPM_TOL)  # dead band: the motor stalls
    # 2 × 1500 rpm is about 13.8 N down against 4 N of buoyancy: the vehicle descends.
    assert depths[30] > depths[0] + 0.05
    assert heartbeat_seen


def test_esc_timeout_stops_the_thrusters(tmp_path: Path, config: VehicleConfig) -> None:
    max_rpm = config.thrusters.max_rpm
    timeout_s = config.simulator.thruster.command_timeout_s
    with running_sitl(tmp_path, "--lockstep-timeout", "0.02") as (_, port):
        client = Client(port)
        client.send(mavlink2.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
        rpm_at: dict[int, float] = {}
        for t_ms, group in samples(client):
            rpm_at[t_ms] = float(group["ESC_STATUS"].rpm[0])
            if t_ms <= 2000:
                client.command(t_ms, 1500.0, 1500.0, max_rpm)
            if t_ms >= 2000 + 1000 * (timeout_s + 2.0):
                break
        client.close()
    assert rpm_at[2000] == pytest.approx(1500.0, abs=RPM_TOL)
    stopped = 2000 + round(1000 * (timeout_s + 1.5))
    assert abs(rpm_at[stopped]) < RPM_TOL, "no command for longer than the timeout: ESC stops"


def fly_tank_test_over_udp(port: int, config: VehicleConfig) -> tuple[list[float], bool, float]:
    """The core controller as a client of the lockstep SITL: the paper's tank test."""
    plan = setpoints(load_yaml_mission(ROOT / "configs" / "missions" / "tank_test.yaml"))
    controller = Controller(config, config.controller.tunings["aggressive"])
    surface = config.simulator.sensors.surface_pressure_hpa
    gravity = config.simulator.sensors.gravity_m_s2
    client = Client(port)
    client.send(mavlink2.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
    progress, state, depths = Progress(), None, []
    started = time.perf_counter()
    for t_ms, group in samples(client):
        depth = depth_from_pressure(
            group["SCALED_PRESSURE2"].press_abs, surface, config.vehicle.rho_kg_m3, gravity
        )
        y = np.array([depth, group["ATTITUDE"].pitch])
        progress, _ = advance(plan, progress, depth, t_ms / 1000.0)
        if progress.complete or t_ms > 900_000:
            break
        current = target(plan, progress)
        assert current is not None
        state = controller.start(y) if state is None else state
        result, state = controller.step(state, y, np.array([current.depth_m, 0.0]))
        rpm = controller.thrust_map.actuate((float(result.u_n[0]), float(result.u_n[1]))).rpm
        client.command(t_ms, rpm[0], rpm[1], config.thrusters.max_rpm)
        depths.append(-group["SIM_STATE"].alt)
    client.close()
    return depths, progress.complete, time.perf_counter() - started


def test_lockstep_flies_the_whole_paper_test_and_is_deterministic(
    tmp_path: Path, config: VehicleConfig
) -> None:
    runs = []
    for attempt in range(2):
        run_dir = tmp_path / f"run{attempt}"
        run_dir.mkdir()
        with running_sitl(run_dir) as (_, port):
            runs.append(fly_tank_test_over_udp(port, config))
    (depths_a, complete_a, wall_a), (depths_b, complete_b, wall_b) = runs
    assert complete_a and complete_b
    simulated_s = len(depths_a) * config.controller.sample_time_s
    assert simulated_s > 180.0, "three set-points with 60 s holds"
    assert depths_a == depths_b, "lockstep with the same seed reproduces exactly"
    print(f"lockstep tank test: {simulated_s:.0f} s simulated in {wall_a:.2f}/{wall_b:.2f} s wall")


def test_bad_config_exits_2(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        (ROOT / "configs" / "delphin2.yaml").read_text().replace("substeps: 10", "substeps: 0")
    )
    proc = subprocess.run(
        [sys.executable, "-m", "sitl", "--config", str(bad), "--lockstep"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
        check=False,
    )
    assert proc.returncode == 2
    assert "simulator.substeps" in proc.stderr and str(bad) in proc.stderr
