"""The service and the offline loop fly the one control sample, row for row.

The daemon (its real parts, over real UDP on 127.0.0.1) and the SITL board (lockstep) run in
this test's event loop; the operator arms and starts the mission as soon as the first estimate
exists, exactly where the offline loop's operator does. Every column of every run-log row is
then identical to ``sitl.closed_loop`` for the same config and seed, but ``step_us`` and
``solve_us`` (wall time) and ``buoyancy_surplus_n`` (simulator truth the board does not send).
"""

from __future__ import annotations

import asyncio
import math
from dataclasses import fields, replace
from pathlib import Path

import pytest

from autopilot.config import VehicleConfig, load_config
from autopilot.core.control.thrusters import ActuatorCommand
from autopilot.core.vehicle import sample as cs
from autopilot.core.vehicle.board import BoardSample
from autopilot.mavlink.mission_items import MissionItem
from autopilot.runlog import Sample, read_run_log
from autopilot.service.daemon import Autopilot
from autopilot.service.stores import MissionStore
from autopilot_tools.ground.missionfile import load_mission
from sitl.board import SitlBoard
from sitl.closed_loop import closed_loop
from tests.support import ROOT

SAMPLES = 900
"""90 s: the dive to 1 m with its overshoot, its 60 s hold and the dive to 3 m."""
RUN_TIMEOUT_S = 120.0
NOT_COMPARED = ("step_us", "solve_us", "buoyancy_surplus_n")
MOVING_M_S = 0.5
"""The transit's first 90 s reach this speed once its speed change comes."""


class Operator:
    """Arms and starts the mission on the sample that gives the first estimate, exactly where the
    offline loop's operator does, and counts the samples flown."""

    def __init__(self, daemon: Autopilot, rows: int) -> None:
        self.vehicle = daemon.vehicle
        self.fly = self.vehicle.sample
        self.wanted = rows
        self.enough = asyncio.Event()

    def sample(self, board: BoardSample) -> ActuatorCommand | None:
        command = self.fly(board)
        vehicle = self.vehicle
        if not vehicle.flight.armed and cs.not_ready(vehicle.state) is None:
            assert vehicle.arm(True).accepted
            assert vehicle.mission_start(0).accepted
        if vehicle.state.samples >= self.wanted:
            self.enough.set()
        return command


async def _fly_service(config: VehicleConfig, tmp_path: Path, rows: int) -> None:
    board = SitlBoard(config, "udpin:127.0.0.1:0", lockstep=True)
    board_stop, daemon_stop = asyncio.Event(), asyncio.Event()
    async with asyncio.TaskGroup() as group:
        group.create_task(board.run(board_stop))
        while board.link.local_address is None:
            await asyncio.sleep(0.01)
        port = board.link.local_address[1]
        daemon = Autopilot(
            config,
            vehicle_url=f"udpout:127.0.0.1:{port}",
            gcs_urls=(),
            log_dir=tmp_path / "logs",
            state_dir=tmp_path / "state",
        )
        operator = Operator(daemon, rows)
        daemon.vehicle.sample = operator.sample  # type: ignore[method-assign]
        group.create_task(daemon.run(daemon_stop))
        try:
            await asyncio.wait_for(operator.enough.wait(), RUN_TIMEOUT_S)
        finally:
            daemon_stop.set()
            board_stop.set()


def _compared(sample: Sample) -> tuple[object, ...]:
    keep = [f.name for f in fields(Sample) if f.name not in NOT_COMPARED]
    return tuple(getattr(sample, name) for name in keep)


@pytest.fixture
def mission() -> tuple[MissionItem, ...]:
    return load_mission(ROOT / "configs" / "missions" / "tank_test.yaml")


def _same_rows(
    config: VehicleConfig, tmp_path: Path, mission: tuple[MissionItem, ...]
) -> list[Sample]:
    known = replace(
        config,
        service=replace(
            config.service, surface_pressure_hpa=config.simulator.sensors.surface_pressure_hpa
        ),
    )
    store = MissionStore(tmp_path / "state", known.vehicle.max_speed_m_s)
    store.replace(mission, known.failsafe.max_depth_m)
    asyncio.run(_fly_service(known, tmp_path, SAMPLES))
    (run_log,) = (tmp_path / "logs").glob("run-*.csv")
    service = list(read_run_log(run_log))[:SAMPLES]
    h = known.controller.sample_time_s
    offline = list(closed_loop(known, mission, max_duration_s=SAMPLES * h))
    assert len(service) == len(offline) == SAMPLES
    assert service[0].mode == "DISARMED" and service[1].mode == "AUTO"
    for ours, theirs in zip(service, offline, strict=True):
        # NaN (no set-point in the first row) compares equal to NaN here, as it should.
        assert [str(v) for v in _compared(ours)] == [str(v) for v in _compared(theirs)], (
            f"t = {theirs.t_s} s differs"
        )
    assert all(math.isfinite(s.step_us) for s in service), "the service times each sample"
    return offline


def test_the_service_and_the_offline_loop_log_identical_rows(
    config: VehicleConfig, tmp_path: Path, mission: tuple[MissionItem, ...]
) -> None:
    offline = _same_rows(config, tmp_path, mission)
    assert {s.mission_seq for s in offline} >= {0, 1}, "the run reaches the second set-point"


def test_the_envelope_at_speed_logs_identical_rows_in_the_service_and_offline(
    tmp_path: Path,
) -> None:
    flying = load_config(ROOT / "configs" / "delphin2_flight.yaml")
    transit = load_mission(ROOT / "configs" / "missions" / "transit.yaml")
    offline = _same_rows(flying, tmp_path, transit)
    assert max(s.surge_m_s for s in offline) > MOVING_M_S, "the run gets under way"
    assert any(s.fin_angle_rad != 0.0 for s in offline), "and works the sternplanes"
