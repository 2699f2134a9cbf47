"""The SITL vehicle in the vertical plane: surge against its closed form, the sternplanes' signs,
rate and range, the thrusters' loss with speed, and hover unchanged, float for float.

Frame: z positive down, θ positive nose-up, u positive ahead; δ positive lifts the stern.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from autopilot.config import VehicleConfig
from autopilot.config.vertical_plane import VerticalPlaneParams
from autopilot.core.control.plane import Plane
from sitl.vehicle import (
    STERNPLANE_FULL_SCALE_DEG,
    BodyCoefficients,
    Command,
    Delphin2,
    RigidBody,
    VehicleState,
    command_from_controls,
    plane_accelerations,
)

H_S = 0.1
SURGE_TOL_M_S = 1e-6
"""RK4 at h/10 against the tanh closed form of the drag-limited acceleration."""
FORCE_TOL = 1e-12
HOVER_SAMPLES = 600
MID_DEPTH_M = 2.0


def _plane(config: VehicleConfig) -> VerticalPlaneParams:
    assert config.vertical_plane is not None
    return config.vertical_plane


def _vehicle(config: VehicleConfig, plane: VerticalPlaneParams | None) -> Delphin2:
    return Delphin2(config.vehicle, config.thrusters, config.simulator, plane=plane)


def _at(vehicle: Delphin2, depth_m: float, surge_m_s: float = 0.0) -> VehicleState:
    body = RigidBody(depth_m, 0.0, 0.0, 0.0)
    return VehicleState(
        0.0, body, (0.0, 0.0), vehicle.vehicle.buoyancy_surplus_n, surge_m_s=surge_m_s
    )


def test_surge_from_rest_follows_the_closed_form_of_constant_thrust_and_quadratic_drag(
    config: VehicleConfig,
) -> None:
    """With K_T made independent of J (α large), F_p is constant and
    (m_x − X_u̇) u̇ = F − c u|u| gives u(t) = √(F/c) tanh(t √(F c) / (m_x − X_u̇))."""
    plane = _plane(config)
    flat = replace(plane, propeller=replace(plane.propeller, j_alpha=10.0, j_beta=10.0))
    vehicle = _vehicle(config, flat)
    coefficients = Plane.of(config.vehicle, flat)
    setpoint = 18.0
    n = coefficients.propeller_rps(setpoint)
    p = flat.propeller
    force = config.vehicle.rho_kg_m3 * n * n * p.diameter_m**4 * p.kt0 * (1 - p.thrust_deduction)
    mass = flat.surge.mass_kg + flat.surge.added_mass_kg
    drag = flat.surge.drag_kg_m
    state = _at(vehicle, MID_DEPTH_M)
    for k in range(1, 201):
        state = vehicle.step(state, Command((0.0, 0.0), k * H_S, propeller_setpoint=setpoint), H_S)
        t = k * H_S
        expected = math.sqrt(force / drag) * math.tanh(t * math.sqrt(force * drag) / mass)
        assert state.surge_m_s == pytest.approx(expected, abs=SURGE_TOL_M_S), t
    assert state.propeller_setpoint == setpoint


def test_a_positive_sternplane_at_speed_lifts_the_stern_and_pitches_the_nose_down(
    config: VehicleConfig,
) -> None:
    plane = Plane.of(config.vehicle, _plane(config))
    body = BodyCoefficients.of(config.vehicle)
    speed, fin = 1.0, 10.0
    level = plane_accelerations(body, plane, 0.0, 0.0, 0.0, speed, 0.0, 0.0, 0.0, 0.0, 0.0)
    finned = plane_accelerations(body, plane, 0.0, 0.0, 0.0, speed, 0.0, 0.0, 0.0, 0.0, fin)
    heave = finned[0] - level[0]
    pitch = finned[1] - level[1]
    assert heave < 0.0, "the stern's lift pushes the vehicle up (−z)"
    assert pitch < 0.0, "and pitches the nose down"
    v, fins, length = config.vehicle, _plane(config).sternplanes, _plane(config).length_m
    half_rho = 0.5 * v.rho_kg_m3
    expected_force = -half_rho * length**2 * fins.lift_per_deg * fin * speed * abs(speed)
    expected_moment = -half_rho * length**3 * fins.moment_per_deg * fin * speed * abs(speed)
    assert heave == pytest.approx(expected_force / v.mass_heave_kg, rel=FORCE_TOL)
    assert pitch == pytest.approx(expected_moment / v.inertia_pitch_kg_m2, rel=FORCE_TOL)
    at_rest = plane_accelerations(body, plane, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, fin)
    assert at_rest == (0.0, 0.0, 0.0), "a sternplane does nothing at rest"


def test_the_stepped_vehicle_pitches_nose_down_on_a_positive_sternplane(
    config: VehicleConfig,
) -> None:
    vehicle = _vehicle(config, _plane(config))
    level, finned = _at(vehicle, MID_DEPTH_M, 1.0), _at(vehicle, MID_DEPTH_M, 1.0)
    for k in range(1, 11):
        received = k * H_S
        level = vehicle.step(level, Command((0.0, 0.0), received), H_S)
        finned = vehicle.step(finned, Command((0.0, 0.0), received, sternplane_deg=10.0), H_S)
    assert finned.body.pitch_rad < level.body.pitch_rad


def test_the_sternplanes_move_at_their_rate_and_stop_at_their_range(
    config: VehicleConfig,
) -> None:
    fins = _plane(config).sternplanes
    vehicle = _vehicle(config, _plane(config))
    state = _at(vehicle, MID_DEPTH_M)
    angles = []
    for k in range(1, 31):
        state = vehicle.step(state, Command((0.0, 0.0), k * H_S, sternplane_deg=90.0), H_S)
        angles.append(state.sternplane_deg)
    assert angles[0] == pytest.approx(fins.rate_deg_per_s * H_S)
    assert max(np.diff(angles)) <= fins.rate_deg_per_s * H_S + FORCE_TOL
    assert angles[-1] == fins.max_deg


def test_the_tunnel_thrusters_lose_thrust_as_exp_minus_speed(config: VehicleConfig) -> None:
    plane = Plane.of(config.vehicle, _plane(config))
    body = BodyCoefficients.of(config.vehicle)
    thrust = 5.0
    for speed in (0.0, 0.5, 1.0):
        pushed = plane_accelerations(body, plane, 0.0, 0.0, 0.0, speed, thrust, thrust, 0.0, 0, 0)
        idle = plane_accelerations(body, plane, 0.0, 0.0, 0.0, speed, 0.0, 0.0, 0.0, 0.0, 0.0)
        gained = (pushed[0] - idle[0]) * config.vehicle.mass_heave_kg
        assert gained == pytest.approx(2 * thrust * math.exp(-speed), rel=FORCE_TOL)


def test_hover_is_the_same_floats_with_or_without_the_vertical_plane(
    config: VehicleConfig,
) -> None:
    """At zero propeller the plane's terms are exactly zero: every state field of every sample
    equals the hover-only vehicle's, bit for bit, under varying thrust."""
    hover, plane = _vehicle(config, None), _vehicle(config, _plane(config))
    a, b = hover.initial_state(), plane.initial_state()
    rng = np.random.default_rng(7)
    for k in range(1, HOVER_SAMPLES + 1):
        rpm = (float(rng.uniform(0.0, 1800.0)), float(rng.uniform(0.0, 1800.0)))
        command = Command(rpm, k * H_S)
        a, b = hover.step(a, command, H_S), plane.step(b, command, H_S)
        assert a == b, k
    assert b.surge_m_s == 0.0


def test_the_board_reads_the_propeller_and_the_sternplanes_from_their_controls(
    config: VehicleConfig,
) -> None:
    """controls[2] is the propeller's set-point over its largest, controls[3] the sternplanes'
    angle over 30° (docs/board.md); clipped, and a non-finite value stops or centres them."""
    top = _plane(config).propeller.max_setpoint
    command = command_from_controls(0.1, 0.1, 2500.0, 1.0, 0.0, 0.5, -0.5, top)
    assert command is not None
    assert command.propeller_setpoint == 0.5 * top
    assert command.sternplane_deg == -0.5 * STERNPLANE_FULL_SCALE_DEG
    clipped = command_from_controls(0.1, 0.1, 2500.0, 1.0, 0.0, 3.0, -3.0, top)
    assert clipped is not None
    assert (clipped.propeller_setpoint, clipped.sternplane_deg) == (top, -30.0)
    bad = command_from_controls(0.1, 0.1, 2500.0, 1.0, 0.0, math.nan, math.inf, top)
    assert bad is not None and (bad.propeller_setpoint, bad.sternplane_deg) == (0.0, 0.0)
    hover = command_from_controls(0.1, 0.1, 2500.0, 1.0)
    assert hover is not None and (hover.propeller_setpoint, hover.sternplane_deg) == (0.0, 0.0)
