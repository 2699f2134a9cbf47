"""The shipped identification mission (configs/missions/identify.yaml, MAV_CMD_NAV_IDENTIFY).

The offline loop flies it through the control sample, as the service does: every command inside
the limits (17)-(18), the depth inside the item's band while it steps, the steps the fit needs
(docs/identification.md, "What excitation the fit needs"), the whole mission within the time
goal; and the item survives the mission file formats and a MAVLink upload unchanged.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from autopilot.config import VehicleConfig
from autopilot.config.simulator import BuoyancyStep
from autopilot.core.vehicle import excitation as ex
from autopilot.mavlink import mission_items as m
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.mission_items import check_mission, setpoints
from autopilot.runlog import Sample
from autopilot_tools.ground.missionfile import load_mission
from autopilot_tools.ground.missionfile.checks import MissionFileError
from autopilot_tools.ground.missionfile.plan import write_plan
from autopilot_tools.ground.missionfile.wpl import write_waypoints
from autopilot_tools.ground.missionfile.yamlfile import (
    dump_yaml_mission,
    parse_yaml_mission,
    write_yaml_mission,
)
from autopilot_tools.identify.synthetic import IDENTIFY, VEHICLES, true_vehicle
from sitl.closed_loop import RunOutcome, closed_loop
from tests.support import ROOT
from tests.support.flight import flight
from tests.support.missions import Gcs, Vehicle

LIMIT_TOL_N = 1e-9
"""The commands are computed in float64 and meet (17)-(18) exactly; this is rounding."""
MISSION_GOAL_S = 300.0
"""The goal: the whole identification mission in at most 5 minutes of vehicle time."""
MIN_SUM_STEP_N = 0.6
MIN_DIFFERENCE_STEP_N = 0.5
"""docs/identification.md: the smallest steps about hover that still fit to the goals."""
MIN_STEPPED_S = 120.0
"""docs/identification.md: at least 120 s of steps."""
SUBMERGED_M = 0.3
"""The fit's surface margin: the steps must stay deeper."""
MISSION_TIMEOUT_S = 150.0
"""Wall time for the service to fly it (the lockstep SITL runs faster than real time)."""
LOSS_AT_S = 90.0
"""When the failsafe test loses buoyancy: the steps are under way by then."""


def fly(true: VehicleConfig, believed: VehicleConfig) -> tuple[list[Sample], RunOutcome]:
    outcome: list[RunOutcome] = []
    rows = list(closed_loop(true, load_mission(IDENTIFY), outcome=outcome, design=believed))
    return rows, outcome[0]


@pytest.mark.parametrize("name", ["shipped", *VEHICLES])
def test_the_offline_loop_flies_the_identification_within_limits_and_band(
    name: str, config: VehicleConfig
) -> None:
    true, believed = config, config
    if name != "shipped":
        # This vehicle rises from 2 m with a thruster on its floor at under 2 cm/s, which the
        # DISTURBANCE failsafe (a band per FS_SAT_TOUT) calls losing ground on the way up: the
        # operator of an identification flight raises FS_SAT_TOUT, as for the tank test
        # (autopilot_tools/identify/synthetic.py).
        true = true_vehicle(config, VEHICLES[name][0])
        believed = replace(config, failsafe=replace(config.failsafe, saturation_timeout_s=600.0))
    rows, outcome = fly(true, believed)
    assert outcome.complete and outcome.failsafe is None, outcome
    assert outcome.duration_s <= MISSION_GOAL_S
    lim = config.limits
    armed = [r for r in rows if r.mode == "AUTO"]
    u = np.array([(r.u_front_n, r.u_rear_n) for r in armed])
    du = np.array([(r.du_front_n, r.du_rear_n) for r in armed])
    assert np.all(u >= np.array(lim.u_min_n) - LIMIT_TOL_N), "(17): minimum thrust"
    assert np.all(u <= np.array(lim.u_max_n) + LIMIT_TOL_N), "(17): maximum thrust"
    assert np.all(du >= np.array(lim.du_min_n) - LIMIT_TOL_N), "(18): rate, down"
    assert np.all(du <= np.array(lim.du_max_n) + LIMIT_TOL_N), "(18): rate, up"
    np.testing.assert_allclose(np.diff(u, axis=0), du[1:], atol=LIMIT_TOL_N)

    item = next(sp for sp in setpoints(load_mission(IDENTIFY)) if sp.excite is not None)
    steps = [i for i, r in enumerate(rows) if r.solver_status == "excitation"]
    assert steps, "the item never stepped"
    assert (len(steps) * config.controller.sample_time_s) >= MIN_STEPPED_S
    # From its first step to its last the item holds its band, guards included.
    stepping = rows[steps[0] : steps[-1] + 1]
    assert all(r.mission_seq == item.seq for r in stepping)
    depth = np.array([r.true_depth_m for r in stepping])
    assert np.all(np.abs(depth - item.depth_m) <= item.band_m), (depth.min(), depth.max())
    assert depth.min() > SUBMERGED_M

    # The steps the fit needs: the applied sum and difference swing both ways about their
    # means by at least the study's smallest amplitudes.
    stepped = np.array([(r.u_front_n, r.u_rear_n) for r in rows if r.solver_status == "excitation"])
    total, difference = stepped.sum(axis=1), stepped[:, 1] - stepped[:, 0]
    for signal, least in ((total, MIN_SUM_STEP_N), (difference, MIN_DIFFERENCE_STEP_N)):
        about = signal - np.mean(signal)
        assert np.percentile(about, 90) >= least and np.percentile(about, 10) <= -least
    # The dwell: the difference's step is held DIFFERENCE_DWELL_S per value, not sample by
    # sample, so its sign changes at most once per dwell.
    sign = np.sign(difference - np.mean(difference))
    changes = np.count_nonzero(np.diff(sign[sign != 0]))
    assert changes <= len(stepped) * config.controller.sample_time_s / ex.DIFFERENCE_DWELL_S + 1


def test_the_disturbance_failsafe_still_judges_the_steps(config: VehicleConfig) -> None:
    """Failsafes unchanged: a buoyancy loss the thrust cannot hold, mid-steps, surfaces."""
    sim = replace(config.simulator, buoyancy_steps=(BuoyancyStep(LOSS_AT_S, -5.0),))
    true = replace(config, simulator=sim)
    rows, outcome = fly(true, config)
    assert not outcome.complete
    assert outcome.failsafe is not None and outcome.failsafe.startswith("disturbance"), outcome
    assert outcome.failsafe_t_s > LOSS_AT_S
    assert any(r.solver_status == "excitation" and r.t_s < LOSS_AT_S for r in rows)
    after = [r for r in rows if r.t_s > outcome.failsafe_t_s + 1.0]
    assert after and all(r.mode == "SURFACE" and r.solver_status != "excitation" for r in after)


def test_the_shipped_mission_is_dive_identify_surface() -> None:
    items = load_mission(IDENTIFY)
    assert check_mission(items, 4.0) == (m.MAV_MISSION_ACCEPTED, None)
    commands = [i.command for i in items]
    assert commands == [m.MAV_CMD_NAV_WAYPOINT, m.MAV_CMD_NAV_IDENTIFY, m.MAV_CMD_NAV_WAYPOINT]
    dive, steps, surface = setpoints(items)
    assert dive.depth_m == steps.depth_m and surface.depth_m == 0.0
    assert steps.excite is not None
    assert steps.excite.sum_n >= MIN_SUM_STEP_N
    assert steps.excite.difference_n >= MIN_DIFFERENCE_STEP_N


def test_the_item_round_trips_through_every_file_format(tmp_path: Path) -> None:
    items = load_mission(IDENTIFY)
    for name, write in (
        ("again.yaml", write_yaml_mission),
        ("again.waypoints", write_waypoints),
        ("again.plan", write_plan),
    ):
        path = tmp_path / name
        write(path, items)
        again = load_mission(path)
        # A .waypoints file begins with a (placeholder) home line, which YAML leaves out.
        assert [i.command for i in setpoints_items(again)] == [i.command for i in items], name
        assert load_mission(IDENTIFY) == parse_yaml_mission(dump_yaml_mission(again)), name
    assert "identify: {sum_n: 1.2, difference_n: 1.0}" in dump_yaml_mission(items)


def setpoints_items(items: tuple[m.MissionItem, ...]) -> tuple[m.MissionItem, ...]:
    return tuple(item for item in items if not m.is_home(item))


def test_the_item_round_trips_through_a_mavlink_upload(tmp_path: Path) -> None:
    """MISSION_ITEM_INT packed by a MAVLink 2 encoder, decoded by the vehicle's own decoder."""
    items = load_mission(ROOT / "configs" / "missions" / "identify.yaml")
    vehicle = Vehicle(tmp_path / "state")
    gcs = Gcs(vehicle, "udp:127.0.0.1:14550")
    assert gcs.upload(items).type == m.MAV_MISSION_ACCEPTED
    assert vehicle.server.items == items
    downloaded, plan_id = gcs.download()
    assert downloaded == items and plan_id == m.mission_id(items)


@pytest.mark.parametrize(
    ("change", "result"),
    [
        ({"param1": 0.0}, m.MAV_MISSION_INVALID_PARAM1),
        ({"param3": 0.0, "param4": 0.0}, m.MAV_MISSION_INVALID_PARAM3),
        ({"param4": ex.MAX_AMPLITUDE_N + 1.0}, m.MAV_MISSION_INVALID_PARAM4),
        ({"param2": 1.9}, m.MAV_MISSION_INVALID_PARAM2),  # the band would reach the surface
        ({"z": -3.8}, m.MAV_MISSION_INVALID_PARAM2),  # ... or the floor
    ],
)
def test_an_item_whose_steps_or_band_are_unsafe_is_refused(
    change: dict[str, float], result: int
) -> None:
    steps = load_mission(IDENTIFY)[1]
    assert m.check_item(steps, 4.0) == m.MAV_MISSION_ACCEPTED
    assert m.check_item(replace(steps, **change), 4.0) == result


def test_the_service_flies_the_identification_mission_over_mavlink(
    tmp_path: Path, config: VehicleConfig
) -> None:
    """The real processes: uploaded, flown by the daemon through the same control sample, and
    logged as usual (stepped samples marked, every command inside (17)-(18))."""
    items = load_mission(IDENTIFY)
    with flight(tmp_path) as f:
        gcs = f.gcs
        reached: list[int] = []
        gcs.on_message = lambda msg: (
            reached.append(msg.seq) if msg.get_type() == "MISSION_ITEM_REACHED" else None
        )
        assert gcs.upload(items) == m.MAV_MISSION_ACCEPTED
        assert gcs.download() == items
        assert gcs.arm(True) == mavlink2.MAV_RESULT_ACCEPTED
        assert gcs.mission_start() == mavlink2.MAV_RESULT_ACCEPTED
        f.wait_complete(MISSION_TIMEOUT_S)
        f.stop()
    assert reached == [0, 1, 2]
    assert any("settled, steps for 180 s" in text for text in gcs.statustexts)
    flown = [s for s in f.run_log() if s.mission_seq >= 0]
    stepped = [s for s in flown if s.solver_status == "excitation"]
    assert len(stepped) * config.controller.sample_time_s >= MIN_STEPPED_S
    assert flown[-1].t_s - flown[0].t_s <= MISSION_GOAL_S
    lim = config.limits  # the daemon flies the shipped config
    u = np.array([(s.u_front_n, s.u_rear_n) for s in flown])
    du = np.array([(s.du_front_n, s.du_rear_n) for s in flown])
    assert np.all(u >= np.array(lim.u_min_n) - LIMIT_TOL_N), "(17)"
    assert np.all(u <= np.array(lim.u_max_n) + LIMIT_TOL_N), "(17)"
    assert np.all(du >= np.array(lim.du_min_n) - LIMIT_TOL_N), "(18)"
    assert np.all(du <= np.array(lim.du_max_n) + LIMIT_TOL_N), "(18)"


@pytest.mark.parametrize(
    ("entry", "words"),
    [
        ("{depth_m: 2.0, hold_s: 0.0, identify: {sum_n: 1.0, difference_n: 1.0}}", "hold_s"),
        ("{depth_m: 2.0, hold_s: 60.0, identify: {sum_n: 0.0, difference_n: 0.0}}", "no steps"),
        ("{depth_m: 2.0, hold_s: 60.0, identify: {sum_n: 9.0, difference_n: 1.0}}", "sum_n"),
        ("{depth_m: 2.0, hold_s: 60.0, identify: {sum_n: 1.0}}", "difference_n"),
    ],
)
def test_a_yaml_identification_that_means_nothing_is_refused_naming_the_key(
    tmp_path: Path, entry: str, words: str
) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(f"setpoints:\n  - {entry}\n", encoding="utf-8")
    with pytest.raises(MissionFileError, match=words):
        load_mission(path)


def test_a_lower_max_depth_is_checked_against_the_bottom_of_the_band(tmp_path: Path) -> None:
    """FS_MAX_DEPTH against a mission in play: the item's band counts."""
    items = load_mission(IDENTIFY)
    steps = setpoints(items)[1]
    vehicle = Vehicle(tmp_path / "state")
    assert Gcs(vehicle, "udp:127.0.0.1:14550").upload(items).type == m.MAV_MISSION_ACCEPTED
    assert vehicle.server.deepest_in_play_m() == pytest.approx(steps.deepest_m)
    assert steps.deepest_m == pytest.approx(steps.depth_m + steps.band_m)
    assert steps.band_m > 0.0
    assert max(m.deepest_m(i) for i in items) == pytest.approx(steps.deepest_m)
