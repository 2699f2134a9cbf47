"""End to end: the transit from hover to flight and back, flown by the envelope MPC over MAVLink.

The lockstep SITL and the daemon as separate processes, the flight config (the envelope tuning
active, 1.0 m/s allowed), the transit mission uploaded with the mission protocol: hover at 1 m,
1.0 m/s at 1 m, 2 m at speed, stop and hover at 1 m. The run log is judged against the
envelope's goals, each set-point once first reached, in the simulator's truth.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np

from autopilot.config import load_config
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.mission_items import MAV_MISSION_ACCEPTED, setpoints
from autopilot_tools.ground.missionfile import load_mission
from tests.support import ROOT
from tests.support.flight import flight

FLIGHT_CONFIG = ROOT / "configs" / "delphin2_flight.yaml"
TRANSIT = ROOT / "configs" / "missions" / "transit.yaml"
MISSION_TIMEOUT_S = 120.0
BAND_M = 0.2
"""The mission's band (transit.yaml), which the goals hold the depth within once reached."""
PITCH_MAX_DEG = 5.0
"""The envelope's goal: |pitch| within 5 degrees through every transition."""
SPEED_M_S = 1.0
SPEED_REACHED_M_S = 0.95
"""The surge speed estimate counts as having reached the 1.0 m/s demand above this."""
BOUND_TOL = 1e-9


def test_the_transit_flies_from_hover_to_flight_and_back_within_the_goals(tmp_path: Path) -> None:
    config = load_config(FLIGHT_CONFIG)
    plane = config.vertical_plane
    assert plane is not None
    items = load_mission(TRANSIT)
    hud_speeds: list[float] = []
    with flight(tmp_path, config=FLIGHT_CONFIG) as f:
        gcs = f.gcs
        gcs.on_message = lambda m: (
            hud_speeds.append(float(m.airspeed)) if m.get_type() == "VFR_HUD" else None
        )
        assert gcs.upload(items) == MAV_MISSION_ACCEPTED
        assert gcs.arm(True) == mavlink2.MAV_RESULT_ACCEPTED
        assert gcs.mission_start() == mavlink2.MAV_RESULT_ACCEPTED
        f.wait_complete(MISSION_TIMEOUT_S)
        assert gcs.arm(False) == mavlink2.MAV_RESULT_ACCEPTED
        f.stop()
    flown = [s for s in f.run_log() if s.mission_seq >= 0]
    assert all(s.tuning.startswith("envelope") for s in flown)
    assert next(s.speed_ref_m_s for s in flown if s.mission_seq == 2) == SPEED_M_S
    assert max(s.surge_m_s for s in flown) >= SPEED_REACHED_M_S, "the speed reached"
    assert max(hud_speeds) >= SPEED_REACHED_M_S, "VFR_HUD reports the speed"
    assert flown[-1].speed_ref_m_s == 0.0 and flown[-1].surge_m_s < 0.1, "and back to rest"

    # Depth: each set-point once first within the band (from its start for one at the depth
    # before it, whose band the vehicle is already in), the first dive from the surface included;
    # pitch from the first reach on.
    plan = setpoints(items)
    before = {b.seq: a.depth_m for a, b in itertools.pairwise(plan)}
    reached: set[int] = set()
    errors, pitches = [], []
    for s in flown:
        error = s.true_depth_m - s.depth_ref_m
        if abs(error) <= BAND_M or before.get(s.mission_seq) == s.depth_ref_m:
            reached.add(s.mission_seq)
        if s.mission_seq in reached:
            errors.append(error)
        if reached:
            pitches.append(abs(s.true_pitch_rad))
    assert reached == {sp.seq for sp in plan}
    assert max(abs(e) for e in errors) <= BAND_M, "within the band once reached"
    assert math.degrees(max(pitches)) <= PITCH_MAX_DEG

    # No sample beyond a limit: thrust (17)-(18), the sternplanes' range and rate.
    lim, h = config.limits, config.controller.sample_time_s
    u = np.array([[s.u_front_n, s.u_rear_n] for s in flown])
    du = np.diff(u, axis=0)
    assert np.all(u >= np.array(lim.u_min_n) - BOUND_TOL)
    assert np.all(u <= np.array(lim.u_max_n) + BOUND_TOL)
    assert np.all(du >= np.array(lim.du_min_n) - BOUND_TOL)
    assert np.all(du <= np.array(lim.du_max_n) + BOUND_TOL)
    fins = np.degrees([s.fin_angle_rad for s in flown])
    fins_rate = plane.sternplanes.rate_deg_per_s * h
    assert np.all(fins >= plane.sternplanes.min_deg - BOUND_TOL)
    assert np.all(fins <= plane.sternplanes.max_deg + BOUND_TOL)
    assert np.all(np.abs(np.diff(fins)) <= fins_rate + BOUND_TOL)
    assert all(s.propeller_thrust_n >= 0.0 for s in flown)
    assert all(s.solver_status in ("solved", "time_limit_reached") for s in flown)
