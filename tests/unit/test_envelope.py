"""The envelope MPC: its model at rest is the paper's, at speed the vertical plane's terms; its
QP against the closed form; its limits; the speed loop; a flight through every transition; and
a failsafe at speed, the propeller and sternplanes brought to rest within their limits.

Frame: z positive down, θ positive nose-up, u positive ahead; δ positive lifts the stern.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from autopilot.config import VehicleConfig
from autopilot.core.control.envelope.controller import EnvelopeController
from autopilot.core.control.envelope.model import FIN, plane_model, scheduled_model
from autopilot.core.control.envelope.problem import prediction
from autopilot.core.control.envelope.tuned import EnvelopeTuning
from autopilot.core.control.model import design_model, linear_model
from autopilot.core.control.mpc import prediction_matrices
from autopilot.core.control.plane import Plane
from sitl.closed_loop import RunOutcome, closed_loop_steps
from sitl.faults import Fault, FaultSet
from sitl.flight_loop import (
    AT_SPEED,
    CLIMB,
    FlightRow,
    Leg,
    Verdict,
    beyond_limits,
    fly,
    judge,
    mission_of,
)

MATRIX_TOL = 1e-12
SPEED_TOL_M_S = 0.02
"""The speed loop's hold at a steady demand (its PI removes the rest)."""
QP_TOL = 1e-6
"""DAQP is exact: the unconstrained optimum to its tolerances."""


def _plane(config: VehicleConfig) -> Plane:
    assert config.vertical_plane is not None
    return Plane.of(config.vehicle, config.vertical_plane)


def test_at_rest_the_scheduled_model_is_the_papers_with_a_sternplane_column_of_zeros(
    config: VehicleConfig,
) -> None:
    h = config.controller.sample_time_s
    at_rest = plane_model(config.vehicle, _plane(config), 0.0, 0.0)
    paper = linear_model(config.vehicle)
    assert np.array_equal(at_rest.A, paper.A)
    assert np.array_equal(at_rest.B[:, :FIN], paper.B)
    assert not at_rest.B[:, FIN].any()
    augmented = scheduled_model(config.vehicle, _plane(config), 0.0, 0.0, h)
    designed = design_model(config.vehicle, h)
    assert np.allclose(augmented.A, designed.A, rtol=0.0, atol=MATRIX_TOL)
    assert np.allclose(augmented.B[:, :FIN], designed.B, rtol=0.0, atol=MATRIX_TOL)
    assert np.allclose(augmented.B[:, FIN], 0.0, rtol=0.0, atol=MATRIX_TOL)


def test_at_speed_the_thrusters_lose_and_the_sternplanes_gain_authority(
    config: VehicleConfig,
) -> None:
    plane, v = _plane(config), config.vehicle
    rest = plane_model(v, plane, 0.0, 0.0)
    for speed in (0.5, 1.0):
        fast = plane_model(v, plane, speed, plane.drag_n(speed))
        assert np.allclose(fast.B[:, :FIN], rest.B[:, :FIN] * math.exp(-speed), atol=MATRIX_TOL)
        assert fast.B[1, FIN] == pytest.approx(-plane.fin_force_n * speed**2 / v.mass_heave_kg)
        assert fast.B[3, FIN] < 0.0, "a positive sternplane pitches the nose down"
        assert fast.A[3, 2] > rest.A[3, 2], "the hull's moment works against the restoring one"


def test_the_prediction_matrices_are_those_of_section_3(config: VehicleConfig) -> None:
    model = scheduled_model(config.vehicle, _plane(config), 0.8, 19.0, 0.1)
    F, Phi = prediction(model, 60, 8)
    F_ref, Phi_ref = prediction_matrices(model, 60, 8)
    assert np.allclose(F, F_ref, rtol=0.0, atol=MATRIX_TOL)
    assert np.allclose(Phi, Phi_ref, rtol=0.0, atol=MATRIX_TOL)


def test_with_no_limit_active_the_plan_is_the_unconstrained_optimum(
    config: VehicleConfig,
) -> None:
    """Inside every limit, ΔU = −H⁻¹ q: the QP adds nothing but the limits."""
    controller = EnvelopeController(config)
    model, _ = controller.model_at(1.0, _plane(config).drag_n(1.0))
    u_prev = np.array([5.0, 5.0, 0.0])
    x = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    r = np.array([1.01, 0.0])
    plan = controller.problem.solve(model, x, r, u_prev)
    assert plan.ok and plan.moves is not None
    s, t = controller.settings, controller.tuning
    F, Phi = prediction(model, t.np, t.nc)
    q = np.tile(t.output_weights, t.np)
    weights = np.tile([t.r_w, t.r_w, t.r_w * s.fin_move_weight], t.nc)
    fin = np.kron(np.tril(np.ones((t.nc, t.nc))), np.eye(3))[FIN::3]
    H = 2.0 * ((Phi.T * q) @ Phi + np.diag(weights) + s.fin_centre_weight * fin.T @ fin)
    f = 2.0 * (Phi.T * q) @ (F @ x - np.tile(r, t.np))
    expected = np.linalg.solve(H, -f)
    assert np.abs(expected).max() < 1.0, "the case must leave every limit inactive"
    assert np.allclose(plan.moves.ravel(), expected, rtol=0.0, atol=QP_TOL)


def test_every_move_keeps_every_limit_from_rest_and_at_speed(config: VehicleConfig) -> None:
    controller = EnvelopeController(config)
    fins = config.vertical_plane.sternplanes if config.vertical_plane else None
    assert fins is not None
    state = controller.start(np.array([0.0, 0.0]), speed_m_s=1.0)
    u_prev = state.u.copy()
    for _ in range(100):  # a 3 m step at 1 m/s: the plan wants more than any limit gives
        result, state = controller.step(state, np.array([0.0, 0.0]), np.array([3.0, 0.0]), 1.0)
        du = result.u - u_prev
        assert np.all(du <= controller.problem.du_max + MATRIX_TOL)
        assert np.all(du >= controller.problem.du_min - MATRIX_TOL)
        assert fins.min_deg <= result.u[FIN] <= fins.max_deg
        u_prev = result.u
    assert result.u[0] == pytest.approx(config.limits.u_max_n[0]), "the front thruster is at max"


def test_the_speed_loop_reaches_its_demand_within_the_propellers_limits(
    config: VehicleConfig,
) -> None:
    controller = EnvelopeController(config)
    prop = config.vertical_plane.propeller if config.vertical_plane else None
    assert prop is not None
    state = controller.start(np.array([1.0, 0.0]))
    setpoints = []
    for _ in range(600):
        result, state = controller.step(state, np.array([1.0, 0.0]), np.array([1.0, 0.0]), 0.8)
        setpoints.append(result.propeller_setpoint)
    assert state.speed.estimate_m_s == pytest.approx(0.8, abs=SPEED_TOL_M_S)
    assert min(setpoints) >= 0.0 and max(setpoints) <= prop.max_setpoint
    largest = max(np.abs(np.diff([0.0, *setpoints])))
    assert largest <= prop.rate_setpoint_per_s * config.controller.sample_time_s + MATRIX_TOL


def _noisy(config: VehicleConfig) -> VehicleConfig:
    """The config with the goals' 1 cm of depth noise, seed 1."""
    sensors = replace(config.simulator.sensors, depth_noise_m=0.01, seed=1)
    return replace(config, simulator=replace(config.simulator, sensors=sensors))


def _flown_within_the_goals(
    config: VehicleConfig, legs: tuple[Leg, ...]
) -> tuple[list[FlightRow], Verdict]:
    """The legs flown by the envelope and held to the goals: complete, within ±0.2 m once
    reached, pitch within ±5°, no command beyond a limit, no failed solve."""
    rows = list(fly(config, legs, seed=1))
    verdict = judge(config, legs, rows)
    assert verdict.complete
    assert verdict.excursions == 0, "out of the band once in it"
    assert verdict.peak_pitch_deg <= 5.0
    assert verdict.beyond_limits == 0 and verdict.failed_solves == 0
    return rows, verdict


def test_the_vehicles_at_speed_test_holds_depth_pitch_and_every_limit(
    config: VehicleConfig,
) -> None:
    """The Delphin2's own test (1 m, then 0.8 m/s for 80 s, then stop) in the offline flight
    loop with 1 cm depth noise: within ±0.2 m once reached, pitch within ±5°, no command beyond
    a limit, no failed solve."""
    rows, verdict = _flown_within_the_goals(_noisy(config), AT_SPEED)
    assert max(verdict.leg_peaks_m[1:]) <= AT_SPEED[0].band_m / 2, "at the speed changes"
    assert max(row.surge_m_s for row in rows) == pytest.approx(0.8, abs=SPEED_TOL_M_S)


def test_judge_counts_a_command_beyond_a_limit(config: VehicleConfig) -> None:
    """The measure can fail: a sternplane command past its range is counted."""
    legs = (Leg(1.0, 0.0, 1.0),)
    rows = list(fly(config, legs, seed=1))
    fins = config.vertical_plane.sternplanes if config.vertical_plane else None
    assert fins is not None
    assert judge(config, legs, rows).beyond_limits == 0
    bad = [replace(rows[0], sternplane_deg=fins.max_deg + 1.0), *rows[1:]]
    assert judge(config, legs, bad).beyond_limits == 2  # beyond the range, then the rate back


DIVE_AT_SPEED = (Leg(1.0, 0.0, 20.0, settle=True), Leg(1.0, 1.0, 40.0), Leg(2.0, 1.0, 90.0))
"""Hover at 1 m, 1.0 m/s, then down to 2 m at that speed."""
LEAK_AT_S = 77.0
"""In the middle of the 1 → 2 m change at 1 m/s, the sternplanes deflected beyond one sample's
move: the leak detector trips and the SURFACE failsafe latches at once."""
AT_SPEED_TOL_M_S = 0.05


@pytest.fixture(scope="module")
def leak_at_speed(config: VehicleConfig) -> list[FlightRow]:
    """The flight, a leak latching its failsafe at speed, on until the vehicle is at the
    surface in truth."""
    leak = FaultSet((Fault("leak", LEAK_AT_S),))
    return list(fly(config, DIVE_AT_SPEED, seed=1, faults=leak, until_surface=True))


def test_a_failsafe_at_speed_brings_propeller_and_sternplanes_to_rest_within_every_limit(
    config: VehicleConfig, leak_at_speed: list[FlightRow]
) -> None:
    """Every command of the flight, through the latch and the ascent, within its amplitude and
    rate limits; the propeller and the sternplanes at rest as soon as their rates let them;
    and the vehicle at the surface."""
    plane = config.vertical_plane
    assert plane is not None
    h = config.controller.sample_time_s
    fin_step = plane.sternplanes.rate_deg_per_s * h
    setpoint_step = plane.propeller.rate_setpoint_per_s * h
    rows = leak_at_speed
    latch = next(i for i, row in enumerate(rows) if row.mode == "SURFACE")
    before, after = rows[latch - 1], rows[latch:]
    assert before.mode == "AUTO" and before.surge_m_s == pytest.approx(1.0, abs=AT_SPEED_TOL_M_S)
    # Stopping and centring in one sample would be beyond both rates.
    assert abs(before.sternplane_deg) > fin_step and before.propeller_setpoint > setpoint_step
    assert all(math.isnan(row.depth_setpoint_m) for row in after), "the vehicle's own ascent"
    assert beyond_limits(config, rows) == 0
    centred = next(i for i, row in enumerate(after) if row.sternplane_deg == 0.0)
    stopped = next(i for i, row in enumerate(after) if row.propeller_setpoint == 0.0)
    assert centred == math.ceil(abs(before.sternplane_deg) / fin_step) - 1
    assert stopped == math.ceil(before.propeller_setpoint / setpoint_step - MATRIX_TOL) - 1
    assert all(row.sternplane_deg == row.propeller_setpoint == 0.0 for row in after[stopped:])
    assert rows[-1].depth_m <= config.failsafe.surface_depth_m, "at the surface in truth"


def test_judge_holds_the_ascent_to_every_limit_but_the_thrust_range(
    config: VehicleConfig, leak_at_speed: list[FlightRow]
) -> None:
    """The measure can fail after a latch: a sternplane or propeller jump is counted there, the
    ascent's reverse thrust (below u_min by design) is not."""
    rows = leak_at_speed
    latch = next(i for i, row in enumerate(rows) if row.mode == "SURFACE")
    assert min(min(row.thrust_n) for row in rows[latch:]) < min(config.limits.u_min_n)
    at_once = [replace(row, sternplane_deg=0.0, propeller_setpoint=0.0) for row in rows[latch:]]
    assert beyond_limits(config, [*rows[:latch], *at_once]) == 1, "stopped, centred at once"
    verdict = judge(config, DIVE_AT_SPEED, rows)
    assert not verdict.complete and verdict.failed_solves == 0, "the ascent is no failed solve"
    assert verdict.beyond_limits == 0 and math.isfinite(verdict.rms_error_m)


def test_the_pitch_trim_is_zero_at_rest_grows_smoothly_and_keeps_the_thrust_it_should(
    config: VehicleConfig,
) -> None:
    controller = EnvelopeController(config)
    plane, v = controller.plane, config.vehicle
    assert controller.trim_rad(0.0, 0.0) == 0.0
    speeds = np.linspace(0.0, plane.max_speed_m_s(), 200)
    trims = [math.degrees(controller.trim_rad(u, plane.drag_n(u))) for u in speeds]
    assert max(abs(t) for t in trims) < 2.0, "well inside the ±5° goal"
    assert max(abs(np.diff(trims))) < 0.1, "no jump anywhere along the speed"
    assert all(t <= 0.0 for t in trims), "nose down: the hull's lift pushes down"
    settings = controller.settings
    assert settings is not None
    untrimmed = replace(settings, trim_weight=0.0)
    free = EnvelopeController(
        replace(config, controller=replace(config.controller, envelope=untrimmed))
    )
    speed = 1.0
    lift = plane.drag_n(speed) + plane.hull_force_n * speed**2
    theta = free.trim_rad(speed, plane.drag_n(speed))
    thrust = (v.buoyancy_surplus_n + lift * theta) / plane.efficiency(speed)
    assert thrust == pytest.approx(settings.trim_kept_thrust_n)


def test_the_climb_pitch_is_zero_at_rest_and_diving_and_grows_smoothly_to_its_most(
    config: VehicleConfig,
) -> None:
    controller = EnvelopeController(config)
    settings = controller.settings
    most = math.radians(settings.climb_pitch_deg)
    assert most > 0.0
    assert controller.climb_rad(1.0, 0.0) == 0.0, "at rest the vehicle rises on its buoyancy"
    assert controller.climb_rad(-1.0, 1.0) == 0.0, "diving the thrusters push down"
    assert controller.climb_rad(0.0, 1.0) == 0.0
    assert controller.climb_rad(1.0, -0.3) == 0.0, "astern the hull's lift turns over"
    errors = np.linspace(0.0, 3.0, 301)
    speeds = np.linspace(0.0, controller.plane.max_speed_m_s(), 50)
    grid = np.array([[controller.climb_rad(e, u) for e in errors] for u in speeds])
    assert grid.max() < most and grid.min() >= 0.0
    assert np.all(np.diff(grid, axis=0) >= 0.0) and np.all(np.diff(grid, axis=1) >= 0.0)
    slope = most / settings.climb_error_m  # tanh's steepest, at e = 0
    step = errors[1] - errors[0]
    assert np.diff(grid, axis=1).max() <= slope * step + MATRIX_TOL, "no jump in the error"
    half = controller.climb_rad(1e3, settings.climb_speed_m_s)
    assert half == pytest.approx(most / 2)


def _climb_outcome(config: VehicleConfig) -> RunOutcome:
    """How the climb case, flown as a mission through the control sample, ended."""
    outcome: list[RunOutcome] = []
    tuning = EnvelopeTuning(config, EnvelopeController(config))
    steps = closed_loop_steps(
        config, mission_of(CLIMB), controller=tuning, label="climb", outcome=outcome
    )
    for _ in steps:
        pass
    return outcome[0]


def test_a_climb_at_speed_pitches_up_and_completes_where_a_level_climb_latches_a_failsafe(
    config: VehicleConfig,
) -> None:
    """Down 1 m and back up at 0.8 m/s with 1 cm depth noise: with the climb pitch the mission
    completes, pitch within ±5° and every limit held; without it (climb_pitch_deg 0) the rise is
    so slow that the DISTURBANCE watch latches (thrust on its floor, the error not shrinking)."""
    noisy = _noisy(config)
    rows, _ = _flown_within_the_goals(noisy, CLIMB)
    climbing = [r for r in rows if r.leg == 3 and r.depth_m > 1.2]
    assert max(math.degrees(r.pitch_rad) for r in climbing) > 1.0, "nose up to climb"

    settings = noisy.controller.envelope
    assert settings is not None
    level = replace(settings, climb_pitch_deg=0.0)
    outcome = _climb_outcome(replace(noisy, controller=replace(noisy.controller, envelope=level)))
    assert not outcome.complete and outcome.failsafe == "disturbance"
