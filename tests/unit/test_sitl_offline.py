"""The offline closed loop with the SITL's faults: what the board would report reaches the one
control sample as the service gathers it, and the vehicle's faults fly offline too."""

from __future__ import annotations

import math

import pytest

from autopilot.config import VehicleConfig
from autopilot.core.vehicle.board import BoardReadings
from autopilot.mavlink.mission_items import MissionItem
from autopilot_tools.ground.missionfile import load_mission
from sitl import wire
from sitl.closed_loop import FAILSAFE_TAIL_S, RunOutcome, board_sample, closed_loop
from sitl.faults import Fault, FaultSet
from sitl.sensors import Sensors
from sitl.vehicle import Delphin2, VehicleState
from tests.support import ROOT

FAULT_AT_S = 30.0
RUN_S = 80.0
SURFACE_M = 0.3
"""FS_SURF_DEPTH of the shipped config."""


@pytest.fixture
def mission() -> tuple[MissionItem, ...]:
    return load_mission(ROOT / "configs" / "missions" / "tank_test.yaml")


def _reported(
    config: VehicleConfig, faults: FaultSet, t_s: float
) -> tuple[wire.Sample, VehicleState]:
    vehicle = Delphin2(config.vehicle, config.thrusters, config.simulator)
    state = vehicle.initial_state()
    sensors = Sensors(config.simulator.sensors, config.vehicle.rho_kg_m3)
    sim = config.simulator
    reported = wire.reported(
        sensors.read(state),
        sensors.read_health(state, vehicle.power),
        faults,
        t_s,
        0.1,
        sim.faults,
        sensors.hpa_per_m,
        sim.hull.water_temperature_c,
    )
    return reported, state


def test_the_health_reaches_the_board_sample_as_the_link_carries_it(
    config: VehicleConfig,
) -> None:
    reported, state = _reported(config, FaultSet((Fault("leak", 0.0),)), 0.0)
    sample = board_sample(BoardReadings(0.1), reported, state)
    assert sample is not None
    battery = wire.battery_status(reported.health)
    assert sample.battery_v == battery.voltages[0] / 1000.0, "BATTERY_STATUS mV"
    assert sample.battery_a == battery.current_battery / 100.0, "and cA"
    assert sample.hull_temp_c == round(100 * reported.health.hull_temp_c) / 100.0, "cdegC"
    assert sample.leak is True and sample.health_ms == sample.t_ms
    silent, state = _reported(config, FaultSet((Fault("no-battery", 0.0),)), 0.0)
    sample = board_sample(BoardReadings(0.1), silent, state)
    assert sample is not None and math.isnan(sample.battery_v) and sample.leak is False
    undetected, state = _reported(config, FaultSet((Fault("no-leak-report", 0.0),)), 0.0)
    sample = board_sample(BoardReadings(0.1), undetected, state)
    assert sample is not None and sample.leak is None, "no detector: neither wet nor dry"


@pytest.mark.parametrize(
    ("fault", "failsafe"),
    [
        ("leak", "leak"),
        ("thruster-stall-rear", "thruster"),
        ("thruster-reversed-front", "thruster"),
    ],
)
def test_a_vehicle_fault_flies_offline_through_the_one_control_sample(
    config: VehicleConfig, mission: tuple[MissionItem, ...], fault: str, failsafe: str
) -> None:
    outcome: list[RunOutcome] = []
    faults = FaultSet((Fault(fault, FAULT_AT_S),))
    rows = list(closed_loop(config, mission, faults=faults, outcome=outcome, max_duration_s=RUN_S))
    (run,) = outcome
    assert run.failsafe is not None and failsafe in run.failsafe, run
    assert run.failsafe_t_s >= FAULT_AT_S, "not before the fault"
    assert rows[-1].true_depth_m < 0.5, "and the vehicle is at the surface"


def test_faults_of_the_link_are_the_sitl_processes(
    config: VehicleConfig, mission: tuple[MissionItem, ...]
) -> None:
    with pytest.raises(ValueError, match="reorder: a fault of the link"):
        next(closed_loop(config, mission, faults=FaultSet((Fault("reorder", 1.0),))))


def test_until_surface_a_run_goes_on_to_the_surface_and_says_when(
    config: VehicleConfig, mission: tuple[MissionItem, ...]
) -> None:
    """10 N heavy at 30 s (the tank test's 1 m item): the depth failsafe only once the vehicle
    has sunk to 3.8 m, reverse thrust 10 s later at the floor, then up: more than the 20 s a run
    shows after a failsafe."""
    faults = FaultSet((Fault("heavy", FAULT_AT_S),))
    short: list[RunOutcome] = []
    rows = list(closed_loop(config, mission, faults=faults, outcome=short))
    (cut,) = short
    assert cut.duration_s == pytest.approx(cut.failsafe_t_s + FAILSAFE_TAIL_S + 0.1)
    assert rows[-1].true_depth_m > SURFACE_M and math.isnan(cut.surfaced_t_s)
    whole: list[RunOutcome] = []
    rows = list(closed_loop(config, mission, faults=faults, outcome=whole, until_surface=True))
    (run,) = whole
    assert run.failsafe_t_s == cut.failsafe_t_s, "the same run, only longer"
    assert run.surfaced_t_s > cut.duration_s
    surfaced = next(s for s in rows if s.t_s >= run.surfaced_t_s)
    assert surfaced.true_depth_m <= SURFACE_M
    assert all(
        s.true_depth_m > SURFACE_M
        for s in rows
        if run.failsafe_t_s < s.t_s < run.surfaced_t_s - 0.2
    )
