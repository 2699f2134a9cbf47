"""The SITL board's health reports, its drop-weight, its rate and the faults of its physics and
clock, seen from its peer over real UDP (the lockstep ``autopilot-sitl`` process).

What each message carries is docs/board.md's; the physics behind them is tested against closed
forms in tests/test_sitl_power.py. Here: that it reaches the wire, stamped and in units.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from autopilot.config import VehicleConfig
from autopilot.core.vehicle.sensing import depth_from_pressure
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot_tools.processes import running_sitl, stop_cleanly
from sitl.power import KELVIN_OFFSET
from tests.support.board import Client, samples
from tests.support.flight import flight

FAULT_AT_S = 2.0
DRIVE_RPM = (1500.0, 900.0)
RPM_TOL = 40.0
"""Sensor noise (5 rpm) plus the rounding of ESC_STATUS to whole rpm, with margin."""
UINT16_MAX = 65535
LEAK = mavlink2.MAV_SYS_STATUS_SENSOR_LEAK
GLITCH_FREE_TOL_M = 0.05
"""Depth noise is 1 cm: five standard deviations."""

Group = dict[str, mavlink2.MAVLink_message]
Commander = Callable[[int, int], tuple[float, float, float]]
"""(sample index, time_boot_ms) → (front rpm, rear rpm, drop-weight control)."""


@dataclass
class Run:
    stamps: list[int]
    groups: list[Group]
    log: str

    def series(self, kind: str, value: Callable[[mavlink2.MAVLink_message], float]) -> np.ndarray:
        return np.array([value(g[kind]) for g in self.groups])


def drive(
    tmp_path: Path,
    config: VehicleConfig,
    *sitl: str,
    count: int = 50,
    commander: Commander | None = None,
) -> Run:
    """Answer ``count`` samples of the lockstep SITL as an autopilot would, each with its stamp."""
    max_rpm = config.thrusters.max_rpm
    stamps: list[int] = []
    groups: list[Group] = []
    with running_sitl(tmp_path, *sitl, "--lockstep-timeout", "0.05") as (proc, port):
        client = Client(port)
        client.send(mavlink2.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
        for t_ms, group in samples(client):
            front, rear, release = commander(len(stamps), t_ms) if commander else (*DRIVE_RPM, 0.0)
            stamps.append(int(t_ms))
            groups.append(group)
            client.command(t_ms, front, rear, max_rpm, release)
            if len(stamps) >= count:
                break
        client.close()
    return Run(stamps, groups, proc.log())


def _cells_v(msg: mavlink2.MAVLink_message) -> float:
    return sum(v for v in msg.voltages if v != UINT16_MAX) / 1000.0


def test_every_sample_reports_battery_hull_and_a_dry_leak_detector(
    tmp_path: Path, config: VehicleConfig
) -> None:
    run = drive(tmp_path, config, commander=lambda k, t: (1500.0, -1500.0, 0.0))
    sim = config.simulator
    for t_ms, g in zip(run.stamps, run.groups, strict=True):
        assert {"SCALED_PRESSURE", "BATTERY_STATUS", "SYS_STATUS"} <= set(g)
        assert g["SCALED_PRESSURE"].time_boot_ms == t_ms, "the hull's reading is of the instant"
        battery = g["BATTERY_STATUS"]
        assert list(battery.voltages[1:]) == [UINT16_MAX] * 9, "the pack's total in cell 0"
        assert sim.battery.empty_v < _cells_v(battery) <= sim.battery.full_v
        assert battery.current_battery > 100.0 * sim.battery.hotel_load_w / sim.battery.full_v
        assert 0 <= battery.battery_remaining <= 100
        status = g["SYS_STATUS"]
        assert status.onboard_control_sensors_present & mavlink2.MAV_SYS_STATUS_EXTENSION_USED
        assert status.onboard_control_sensors_present_extended & LEAK
        assert status.onboard_control_sensors_enabled_extended & LEAK
        assert status.onboard_control_sensors_health_extended & LEAK, "dry"
        assert status.voltage_battery == UINT16_MAX, "the battery is BATTERY_STATUS's"
        assert g["SCALED_PRESSURE2"].temperature == round(100 * sim.hull.water_temperature_c)
    hull_c = run.series("SCALED_PRESSURE", lambda m: m.temperature / 100.0)
    assert np.all(np.abs(hull_c - sim.hull.initial_temperature_c) < 0.5)
    hull_hpa = run.series("SCALED_PRESSURE", lambda m: m.press_abs)
    sealed_k = sim.hull.initial_temperature_c + KELVIN_OFFSET
    expected_hpa = sim.sensors.surface_pressure_hpa * (hull_c + KELVIN_OFFSET) / sealed_k
    np.testing.assert_allclose(hull_hpa, expected_hpa, rtol=1e-4)
    # Signed rpm both ways, each thruster's current in ESC_STATUS, the total in BATTERY_STATUS.
    last = run.groups[-1]
    esc = last["ESC_STATUS"]
    assert esc.rpm[0] == pytest.approx(1500.0, abs=RPM_TOL)
    assert esc.rpm[1] == pytest.approx(-1500.0, abs=RPM_TOL)
    assert esc.current[0] > 0.2 and esc.current[1] == pytest.approx(esc.current[0], abs=0.05)
    assert esc.voltage[0] == pytest.approx(_cells_v(last["BATTERY_STATUS"]), abs=0.1)
    total_a = last["BATTERY_STATUS"].current_battery / 100.0
    hotel_a = sim.battery.hotel_load_w / esc.voltage[0]
    assert total_a == pytest.approx(hotel_a + esc.current[0] + esc.current[1], abs=0.05)


def test_a_leak_clears_the_detectors_health_bit_from_its_time(
    tmp_path: Path, config: VehicleConfig
) -> None:
    run = drive(tmp_path, config, "--fault", f"leak@{FAULT_AT_S:g}")
    for t_ms, g in zip(run.stamps, run.groups, strict=True):
        status = g["SYS_STATUS"]
        assert status.onboard_control_sensors_present_extended & LEAK
        assert status.onboard_control_sensors_enabled_extended & LEAK
        wet = t_ms >= FAULT_AT_S * 1000
        assert bool(status.onboard_control_sensors_health_extended & LEAK) == (not wet), t_ms
    assert "fault leak" in run.log


def test_a_failing_cell_drops_the_reported_voltage_at_its_rate(
    tmp_path: Path, config: VehicleConfig
) -> None:
    run = drive(tmp_path, config, "--fault", f"battery-sag@{FAULT_AT_S:g}", count=60)
    volts = run.series("BATTERY_STATUS", _cells_v)
    t_s = np.array(run.stamps) / 1000.0
    after = t_s >= FAULT_AT_S + 0.5
    slope = np.polyfit(t_s[after], volts[after], 1)[0]
    assert slope == pytest.approx(-config.simulator.faults.battery_sag_v_per_s, rel=0.05)
    before = t_s < FAULT_AT_S
    assert np.ptp(volts[before]) < 0.2, "steady before"


def test_an_overheating_hull_reports_its_temperature_running_away(
    tmp_path: Path, config: VehicleConfig
) -> None:
    run = drive(tmp_path, config, "--fault", f"temperature@{FAULT_AT_S:g}", count=80)
    hull_c = run.series("SCALED_PRESSURE", lambda m: m.temperature / 100.0)
    t_s = np.array(run.stamps) / 1000.0
    after = t_s >= FAULT_AT_S + 0.5
    slope = np.polyfit(t_s[after], hull_c[after], 1)[0]
    sim = config.simulator
    expected = sim.faults.overheat_w / sim.hull.heat_capacity_j_per_k
    assert slope == pytest.approx(expected, rel=0.1)


@pytest.mark.parametrize(("kind", "index"), [("stall-front", 0), ("stall-rear", 1)])
def test_a_stalled_thruster_reports_no_rpm_while_commanded(
    tmp_path: Path, config: VehicleConfig, kind: str, index: int
) -> None:
    run = drive(tmp_path, config, "--fault", f"thruster-{kind}@{FAULT_AT_S:g}")
    rpm = run.series("ESC_STATUS", lambda m: m.rpm[index])
    other = run.series("ESC_STATUS", lambda m: m.rpm[1 - index])
    t_ms = np.array(run.stamps)
    assert np.all(np.abs(rpm[t_ms > FAULT_AT_S * 1000]) < RPM_TOL)
    assert np.all(np.abs(rpm[(t_ms > 1000) & (t_ms < FAULT_AT_S * 1000)] - DRIVE_RPM[index]) < 100)
    assert np.all(np.abs(other[t_ms > 1000] - DRIVE_RPM[1 - index]) < 100)
    current = run.series("ESC_STATUS", lambda m: m.current[index])
    assert np.all(np.abs(current[t_ms > FAULT_AT_S * 1000]) < 0.05), "and draws no current"


def test_a_reversed_thruster_reports_rpm_against_its_command(
    tmp_path: Path, config: VehicleConfig
) -> None:
    run = drive(tmp_path, config, "--fault", "thruster-reversed-front")
    rpm = run.series("ESC_STATUS", lambda m: m.rpm[0])
    np.testing.assert_allclose(rpm[20:], -DRIVE_RPM[0], atol=RPM_TOL)
    rear = run.series("ESC_STATUS", lambda m: m.rpm[1])
    np.testing.assert_allclose(rear[20:], DRIVE_RPM[1], atol=RPM_TOL)


def test_a_glitch_moves_one_pressure_sample_in_each_period(
    tmp_path: Path, config: VehicleConfig
) -> None:
    sizes = config.simulator.faults
    run = drive(tmp_path, config, "--fault", "glitch@1", count=130)
    sensors = config.simulator.sensors
    measured = run.series(
        "SCALED_PRESSURE2",
        lambda m: depth_from_pressure(
            m.press_abs,
            sensors.surface_pressure_hpa,
            config.vehicle.rho_kg_m3,
            sensors.gravity_m_s2,
        ),
    )
    true = run.series("SIM_STATE", lambda m: -m.alt)
    error = measured - true
    glitched = {1000: 1.0, 6000: -1.0, 11000: 1.0}
    for t_ms, e in zip(run.stamps, error, strict=True):
        expected = glitched.get(t_ms, 0.0) * sizes.glitch_m
        assert e == pytest.approx(expected, abs=GLITCH_FREE_TOL_M), t_ms


@pytest.mark.parametrize(
    ("fault", "stamp"),
    [
        ("clock-jump", lambda t, at, f: t + (1000 * round(f.clock_jump_s) if t >= at else 0)),
        ("clock-spike", lambda t, at, f: t + (1000 * round(f.clock_spike_s) if t == at else 0)),
        ("clock-back", lambda t, at, f: t - (round(1000 * f.clock_back_s) if t >= at else 0)),
        ("reboot", lambda t, at, f: t - at + round(1000 * f.reboot_boot_s) if t >= at else t),
    ],
)
def test_board_clock_faults_stamp_every_message_of_the_sample(
    tmp_path: Path,
    config: VehicleConfig,
    fault: str,
    stamp: Callable[[int, int, object], int],
) -> None:
    at_ms = round(FAULT_AT_S * 1000)
    run = drive(tmp_path, config, "--fault", f"{fault}@{FAULT_AT_S:g}", count=40)
    sizes = config.simulator.faults
    for k, (t_ms, g) in enumerate(zip(run.stamps, run.groups, strict=True)):
        true_ms = 100 * k
        assert t_ms == stamp(true_ms, at_ms, sizes), (fault, true_ms)
        assert g["ATTITUDE"].time_boot_ms == t_ms
        assert g["ESC_STATUS"].time_usec == t_ms * 1000
        assert g["SCALED_PRESSURE"].time_boot_ms == t_ms
    assert "0 lockstep timeouts" in run.log, "each answer named the stamp it answered"


def test_reordered_samples_arrive_in_swapped_pairs(tmp_path: Path, config: VehicleConfig) -> None:
    run = drive(tmp_path, config, "--fault", f"reorder@{FAULT_AT_S:g}", count=40)
    at_ms = round(FAULT_AT_S * 1000)
    before = [t for t in run.stamps if t < at_ms]
    assert before == list(range(0, at_ms, 100))
    after = run.stamps[len(before) :]
    expected = [
        t + (100 if (t - at_ms) % 200 == 0 else -100) for t in range(at_ms, at_ms + 2000, 100)
    ]
    assert after == expected[: len(after)]


def test_a_faster_board_samples_at_its_rate_on_the_same_physics(
    tmp_path: Path, config: VehicleConfig
) -> None:
    (tmp_path / "10").mkdir()
    (tmp_path / "20").mkdir()
    nominal = drive(tmp_path / "10", config, count=40)
    fast = drive(tmp_path / "20", config, "--rate-hz", "20", count=80)
    assert np.all(np.diff(fast.stamps) == 50)
    depth_10 = nominal.series("SIM_STATE", lambda m: -m.alt)
    depth_20 = fast.series("SIM_STATE", lambda m: -m.alt)[::2]
    # The same RK4 steps under the same command: the truth agrees to float32, the wire's.
    np.testing.assert_allclose(depth_20, depth_10, rtol=1e-6, atol=1e-7)
    assert depth_10[-1] > 0.05, "it moved"
    assert "0 lockstep timeouts" in fast.log, "the lockstep board waits on every other sample"


def test_a_slower_board_samples_at_its_rate(tmp_path: Path, config: VehicleConfig) -> None:
    slow = drive(tmp_path, config, "--rate-hz", "5", count=20)
    assert np.all(np.diff(slow.stamps) == 200)
    assert "0 lockstep timeouts" in slow.log


def test_the_drop_weight_releases_on_command_and_for_good(
    tmp_path: Path, config: VehicleConfig
) -> None:
    release_ms = round(FAULT_AT_S * 1000)

    def commander(k: int, t_ms: int) -> tuple[float, float, float]:
        return (1500.0, 1500.0, 1.0 if t_ms == release_ms else 0.0)

    run = drive(tmp_path, config, count=120, commander=commander)
    heave = run.series("SIM_STATE", lambda m: m.vd)
    t_ms = np.array(run.stamps)
    dropped_ms = release_ms + 1000 * config.simulator.drop_weight.release_time_s
    # 2 × 1500 rpm (13.8 N down) against 4 N up: it descends; 17.9 N more up: it rises.
    assert np.all(heave[(t_ms > 1500) & (t_ms <= dropped_ms)] > 0.0)
    depth = run.series("SIM_STATE", lambda m: -m.alt)
    rising = heave[(t_ms >= dropped_ms + 4000) & (depth > 0.0)]
    assert len(rising) > 10 and np.all(rising < 0.0), "rising, though never asked again"
    assert depth[t_ms == dropped_ms][0] > 0.1 and depth[-1] == 0.0, "from under water to the top"
    assert "drop-weight release commanded" in run.log and "drop-weight released" in run.log


@pytest.mark.parametrize("fault", ["no-battery", "no-leak-report", "no-hull-report"])
def test_a_board_that_omits_a_report(tmp_path: Path, config: VehicleConfig, fault: str) -> None:
    run = drive(tmp_path, config, "--fault", fault, count=10)
    for g in run.groups:
        assert ("BATTERY_STATUS" in g) == (fault != "no-battery")
        assert ("SCALED_PRESSURE" in g) == (fault != "no-hull-report")
        status = g["SYS_STATUS"]
        fitted = bool(status.onboard_control_sensors_present_extended & LEAK)
        assert fitted == (fault != "no-leak-report")


def test_heavy_sinks_a_vehicle_that_floated(tmp_path: Path, config: VehicleConfig) -> None:
    run = drive(
        tmp_path, config, "--fault", "heavy@1", count=60, commander=lambda k, t: (0.0, 0.0, 0.0)
    )
    depth = run.series("SIM_STATE", lambda m: -m.alt)
    t_ms = np.array(run.stamps)
    assert np.all(depth[t_ms <= 1000] == 0.0), "4 N positive: at the surface"
    assert depth[-1] > 0.1, "10 N heavier: 6 N negative, it sinks"
    assert "fault heavy" in run.log


@pytest.mark.parametrize(
    ("sitl", "text"),
    [
        (("--rate-hz", "20"), "board at 20.0 Hz"),
        (("--rate-hz", "15"), "no whole multiple of the 10 Hz control rate"),
        (("--fault", "clock-jump@3"), "board clock jumped"),
        (("--fault", "clock-spike@3"), "stamped +3600.0 s off"),
        (("--fault", "clock-back@3"), "board clock went back"),
        (("--fault", "reboot@3"), "board restarted"),
        (("--fault", "reorder@3"), "older than the last: dropped"),
    ],
)
def test_the_lockstep_board_waits_only_for_what_the_autopilot_answers(
    tmp_path: Path, sitl: tuple[str, ...], text: str
) -> None:
    """Against the real daemon: every sample the board waited on was answered, none timed out,
    whether the daemon decimates a faster board or drops and judges samples of a faulty clock."""
    with flight(tmp_path, sitl_extra=sitl, ready=False) as f:
        f.wait_text(text)
        # The SITL first: stopped while it waits, it counts no timeout of the daemon's going.
        stop_cleanly(f.sitl)
        stop_cleanly(f.daemon)
    log = f.sitl.log()
    assert re.search(r"stopped after \d+ samples .*; 0 lockstep timeouts", log), log
