"""The SITL board's fault injection (``--fault KIND[@T]``), seen from its peer over real UDP."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import pytest

from autopilot.config import VehicleConfig
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot_tools.processes import running_sitl
from sitl.board import SitlBoard
from sitl.faults import FAULT_KINDS, Fault, FaultSet, parse_fault, parse_sensor_fault
from tests.support import ROOT
from tests.support.board import Client, samples

FAULT_AT_S = 2.0
SAMPLES = 50
"""5 s of simulated time: the fault starts at 2 s and 3 s of it are watched."""
DRIVE_RPM = (1500.0, 900.0)
"""Down and nose-up: depth and pitch both change while the sensor is stuck."""


def test_fault_syntax() -> None:
    assert parse_fault("slow-rate") == Fault("slow-rate", 0.0)
    assert parse_fault("stuck-pressure@30") == Fault("stuck-pressure", 30.0)
    assert parse_fault("stuck-attitude@12.5") == Fault("stuck-attitude", 12.5)
    assert parse_fault("depth-nan@SIGUSR1") == Fault("depth-nan", math.inf)
    assert parse_sensor_fault("depth-stop:30") == Fault("depth-stop", 30.0)
    for bad in ("stuck@3", "stuck-pressure@-1", "stuck-pressure@soon", "slow-rate@nan"):
        with pytest.raises(argparse.ArgumentTypeError, match="KIND one of"):
            parse_fault(bad)
    with pytest.raises(argparse.ArgumentTypeError):
        parse_sensor_fault("depth-stop")  # the older spelling always gave the time


def test_every_kind_parses_and_the_physical_ones_reach_the_vehicle() -> None:
    faults = FaultSet(tuple(parse_fault(f"{kind}@3") for kind in FAULT_KINDS))
    assert {f.kind for f in faults.faults} == set(FAULT_KINDS)
    physics = faults.vehicle()
    assert physics.leak_s == physics.battery_sag_s == physics.overheat_s == 3.0
    assert physics.stall_s == physics.reversed_s == (3.0, 3.0)
    front_only = FaultSet((Fault("thruster-stall-front", 1.0),)).vehicle()
    assert front_only.stall_s == (1.0, math.inf) and front_only.reversed_s == (math.inf, math.inf)


def test_every_kind_is_in_the_board_spec() -> None:
    spec = (ROOT / "docs" / "board.md").read_text(encoding="utf-8")
    missing = [kind for kind in FAULT_KINDS if f"`{kind}" not in spec]
    assert not missing, f"docs/board.md does not list {missing}"


def test_a_stuck_value_is_held_from_its_time_and_a_signal_starts_a_fault() -> None:
    faults = FaultSet((Fault("stuck-pressure", 1.0), Fault("depth-nan", math.inf)))
    assert faults.hold("stuck-pressure", 0.9, 10.0) == 10.0
    assert faults.hold("stuck-pressure", 1.0, 11.0) == 11.0
    assert faults.hold("stuck-pressure", 5.0, 12.0) == 11.0
    assert not faults.active("depth-nan", 100.0)
    assert faults.on_signal(7.0).active("depth-nan", 7.0)


def watch(tmp_path: Path, config: VehicleConfig, *fault: str, answer_stamp: bool = True):  # type: ignore[no-untyped-def]
    """Drive the lockstep SITL for :data:`SAMPLES` samples; (stamps, groups) as received."""
    max_rpm = config.thrusters.max_rpm
    stamps, groups = [], []
    with running_sitl(tmp_path, *fault, "--lockstep-timeout", "0.05") as (_, port):
        client = Client(port)
        client.send(mavlink2.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
        for t_ms, group in samples(client):
            stamps.append(t_ms)
            groups.append(group)
            client.command(t_ms if answer_stamp else 0, *DRIVE_RPM, max_rpm)
            if len(stamps) >= SAMPLES:
                break
        client.close()
    return np.array(stamps), groups


def test_stuck_pressure_keeps_its_value_while_time_goes_on(
    tmp_path: Path, config: VehicleConfig
) -> None:
    stamps, groups = watch(tmp_path, config, "--fault", f"stuck-pressure@{FAULT_AT_S:g}")
    assert np.all(np.diff(stamps) == 100), "stamps keep advancing"
    pressure = np.array([g["SCALED_PRESSURE2"].press_abs for g in groups])
    depth = np.array([-g["SIM_STATE"].alt for g in groups])
    stuck = stamps >= FAULT_AT_S * 1000
    assert np.all(pressure[stuck] == pressure[stuck][0])
    assert len(set(pressure[~stuck])) == int(np.sum(~stuck)), "a live sensor is never constant"
    assert depth[-1] - depth[stuck][0] > 0.05, "the vehicle moved while the sensor stuck"
    pitch = np.array([g["ATTITUDE"].pitch for g in groups])
    assert len(set(pitch[stuck])) == int(np.sum(stuck)), "attitude unaffected"


def test_stuck_attitude_keeps_pitch_and_rate_while_time_goes_on(
    tmp_path: Path, config: VehicleConfig
) -> None:
    stamps, groups = watch(tmp_path, config, "--fault", f"stuck-attitude@{FAULT_AT_S:g}")
    assert np.all(np.diff(stamps) == 100)
    stuck = stamps >= FAULT_AT_S * 1000
    attitude = np.array([(g["ATTITUDE"].pitch, g["ATTITUDE"].pitchspeed) for g in groups])
    assert np.all(attitude[stuck] == attitude[stuck][0])
    assert all(g["ATTITUDE"].time_boot_ms == t for g, t in zip(groups, stamps, strict=True))
    true_pitch = np.array([g["SIM_STATE"].pitch for g in groups])
    assert abs(true_pitch[-1] - true_pitch[stuck][0]) > 0.005, "the vehicle pitched meanwhile"
    pressure = np.array([g["SCALED_PRESSURE2"].press_abs for g in groups])
    assert len(set(pressure[stuck])) == int(np.sum(stuck)), "pressure unaffected"


def test_frozen_timestamp_stops_every_stamp(tmp_path: Path, config: VehicleConfig) -> None:
    stamps, groups = watch(
        tmp_path, config, "--fault", f"frozen-timestamp@{FAULT_AT_S:g}", answer_stamp=False
    )
    frozen_ms = round(FAULT_AT_S * 1000)
    assert list(stamps[:20]) == list(range(0, frozen_ms, 100))
    assert np.all(stamps[20:] == frozen_ms)
    assert all(g["ESC_STATUS"].time_usec == frozen_ms * 1000 for g in groups[20:])
    depth = np.array([-g["SIM_STATE"].alt for g in groups])
    assert depth[-1] > depth[20] + 0.01, "the simulation itself goes on"


def test_slow_rate_sends_every_other_sample(tmp_path: Path, config: VehicleConfig) -> None:
    stamps, _ = watch(tmp_path, config, "--fault", "slow-rate")
    assert np.all(np.diff(stamps) == 200)


def test_no_esc_timeout_keeps_the_thrusters_running(tmp_path: Path, config: VehicleConfig) -> None:
    max_rpm = config.thrusters.max_rpm
    timeout_s = config.simulator.thruster.command_timeout_s
    last: float = math.nan
    with running_sitl(tmp_path, "--fault", "no-esc-timeout", "--lockstep-timeout", "0.02") as (
        _,
        port,
    ):
        client = Client(port)
        client.send(mavlink2.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
        for t_ms, group in samples(client):
            if t_ms <= 2000:
                client.command(t_ms, 1500.0, 1500.0, max_rpm)
            last = float(group["ESC_STATUS"].rpm[0])
            if t_ms >= 2000 + 1000 * (timeout_s + 2.0):
                break
        client.close()
    assert last == pytest.approx(1500.0, abs=40.0), "commands stopped, the ESC kept going"


def test_sigusr1_starts_the_vehicles_faults_and_buoyancy_steps_in_the_physics(
    config: VehicleConfig,
) -> None:
    board = SitlBoard(config, "udpin:127.0.0.1:0", lockstep=True)
    board.faults = FaultSet((Fault("heavy", math.inf), Fault("leak", math.inf)))
    board.signal_steps = (-3.0,)
    for _ in range(20):
        board.advance()
    assert board.vehicle.faults.leak_s == math.inf and not board.vehicle.sim.buoyancy_steps
    board.trigger_faults()
    now = board.state.t_s
    sizes = config.simulator.faults
    assert board.vehicle.faults.leak_s == now
    steps = sorted((s.time_s, s.change_n) for s in board.vehicle.sim.buoyancy_steps)
    assert steps == sorted([(now, -sizes.heavy_n), (now, -3.0)])
    surplus = board.state.buoyancy_surplus_n
    board.advance()
    inflow = sizes.leak_n_per_s * board.sample_s
    expected = surplus - sizes.heavy_n - 3.0 - inflow
    assert board.state.buoyancy_surplus_n == pytest.approx(expected)
