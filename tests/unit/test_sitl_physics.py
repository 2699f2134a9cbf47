"""The SITL vehicle against closed forms: eqs. (1)–(3), the ESC, the bounds, disturbances, noise.

Frame: z positive down, θ positive nose-up, thrust positive pushing the vehicle down. Every
expected value is derived here from the config's parameters, not read off a previous run.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from autopilot.config import VehicleConfig
from autopilot.config.simulator import BuoyancyStep
from autopilot.core.control.thrusters import ThrustMap
from autopilot.core.vehicle.sensing import depth_from_pressure
from sitl.sensors import Sensors
from sitl.vehicle import NO_COMMAND, Command, Delphin2, RigidBody, VehicleState

H_S = 0.1
"""The control sample (text section 2); the vehicle is always stepped by one sample here."""
MID_DEPTH_M = 2.0

REST_TOL_M = 1e-6
"""Drift allowed over a minute at the balanced thrust: float rounding only."""
REST_RATE_TOL = 1e-8
TERMINAL_REL_TOL = 1e-6
TRAJECTORY_TOL_M_S = 1e-6
"""RK4 at h/10 against the tanh closed form of the drag-limited ascent."""
PERIOD_REL_TOL = 1e-4
"""Zero crossings interpolated at 0.1 s, amplitude correction θ0²/16 ≈ 6e-6 at 0.01 rad."""
RPM_TOL = 1e-6
THRUST_TOL_N = 1e-6
STOPPED_RPM = 1e-3
PAPER_RPM_REL_TOL = 0.05
"""Section 2 says "approximately" 1800 rpm for 10 N and 500 rpm for 0.7 N."""
NOISE_STD_REL_TOL = 0.05
"""Sample standard deviation of 20 000 draws is within about 1 % of the true one."""
ROUND_TRIP_TOL_M = 1e-12
ESC_SETTLE_S = 5.0
"""More than 30 time constants of the ESC lag (0.15 s) after the slew ramp."""


def _vehicle(config: VehicleConfig, **sim_changes: object) -> Delphin2:
    return Delphin2(config.vehicle, config.thrusters, replace(config.simulator, **sim_changes))


def _state(
    vehicle: Delphin2, depth_m: float, pitch_rad: float = 0.0, rpm: tuple[float, float] = (0.0, 0.0)
) -> VehicleState:
    body = RigidBody(depth_m, 0.0, pitch_rad, 0.0)
    return VehicleState(0.0, body, rpm, vehicle.vehicle.buoyancy_surplus_n)


def _fly(
    vehicle: Delphin2, state: VehicleState, rpm: tuple[float, float] | None, seconds: float
) -> list[VehicleState]:
    """Step sample by sample; a fresh command every sample (``rpm=None``: no command at all)."""
    states = [state]
    for _ in range(round(seconds / H_S)):
        command = NO_COMMAND if rpm is None else Command(rpm, state.t_s)
        state = vehicle.step(state, command, H_S)
        states.append(state)
    return states


def _settled_rpm(vehicle: Delphin2, command_rpm: float) -> float:
    """The rotor speed after the ESC has followed a constant command for ESC_SETTLE_S."""
    dt = H_S / vehicle.sim.substeps
    rpm = 0.0
    for _ in range(round(ESC_SETTLE_S / dt)):
        rpm = vehicle.rotor(rpm, command_rpm, dt)
    return rpm


def _hover_thrust_n(config: VehicleConfig) -> tuple[float, float]:
    """T_f + T_r = B − W and x_f T_f + x_r T_r = 0: no net force, no moment in eqs. (1)–(2)."""
    v = config.vehicle
    span = v.x_front_m - v.x_rear_m
    return (-v.buoyancy_surplus_n * v.x_rear_m / span, v.buoyancy_surplus_n * v.x_front_m / span)


def test_thrust_balancing_buoyancy_by_moments_holds_the_vehicle_at_rest(
    config: VehicleConfig,
) -> None:
    vehicle = _vehicle(config)
    thrust = _hover_thrust_n(config)
    command = (vehicle.thrust_map.rpm_scalar(thrust[0]), vehicle.thrust_map.rpm_scalar(thrust[1]))
    assert min(command) > config.simulator.thruster.dead_band_rpm
    settled = (_settled_rpm(vehicle, command[0]), _settled_rpm(vehicle, command[1]))
    start = _state(vehicle, MID_DEPTH_M, rpm=settled)
    end = _fly(vehicle, start, command, 60.0)[-1]
    assert abs(end.body.depth_m - MID_DEPTH_M) < REST_TOL_M
    assert abs(end.body.heave_m_s) < REST_RATE_TOL
    assert abs(end.body.pitch_rad) < REST_TOL_M
    assert abs(end.body.pitch_rate_rad_s) < REST_RATE_TOL


def test_free_ascent_follows_the_drag_balance_to_its_terminal_velocity(
    config: VehicleConfig,
) -> None:
    # A deep tank, so that the ascent lasts many time constants before the surface stops it.
    vehicle = _vehicle(config, tank_depth_m=20.0)
    v = config.vehicle
    k = 0.5 * v.rho_kg_m3 * v.ref_area_m2 * v.c_dw
    terminal = math.sqrt(v.buoyancy_surplus_n / k)
    assert terminal == pytest.approx(
        math.sqrt(2.0 * v.buoyancy_surplus_n / (v.rho_kg_m3 * v.ref_area_m2 * v.c_dw))
    )
    tau = v.mass_heave_kg / (k * terminal)
    states = _fly(vehicle, _state(vehicle, 19.0), None, 60.0)
    for s in states:
        # m ẇ = −(B − W) + k w² from rest: w = −v_t tanh(t/τ), z = z0 − v_t τ ln cosh(t/τ).
        assert s.body.heave_m_s == pytest.approx(
            -terminal * math.tanh(s.t_s / tau), abs=TRAJECTORY_TOL_M_S
        )
        assert s.body.depth_m == pytest.approx(
            19.0 - terminal * tau * math.log(math.cosh(s.t_s / tau)), abs=TRAJECTORY_TOL_M_S
        )
    assert -states[-1].body.heave_m_s == pytest.approx(terminal, rel=TERMINAL_REL_TOL)


def test_small_pitch_oscillation_has_the_pendulum_period(config: VehicleConfig) -> None:
    undamped = replace(config.vehicle, c_dq=0.0, buoyancy_surplus_n=0.0)
    vehicle = Delphin2(undamped, config.thrusters, config.simulator)
    v = config.vehicle
    expected_s = 2.0 * math.pi * math.sqrt(v.inertia_pitch_kg_m2 / (v.z_g_m * v.weight_n))
    states = _fly(vehicle, _state(vehicle, MID_DEPTH_M, pitch_rad=0.01), None, 6 * expected_s)
    t = np.array([s.t_s for s in states])
    theta = np.array([s.body.pitch_rad for s in states])
    sign_change = np.nonzero(np.sign(theta[:-1]) != np.sign(theta[1:]))[0]
    crossings = t[sign_change] - theta[sign_change] * H_S / (
        theta[sign_change + 1] - theta[sign_change]
    )
    assert len(crossings) >= 10
    measured_s = 2.0 * float(np.mean(np.diff(crossings)))
    assert measured_s == pytest.approx(expected_s, rel=PERIOD_REL_TOL)
    assert np.max(np.abs(theta)) == pytest.approx(0.01, rel=1e-6), "no damping, no growth"


def test_settled_rotor_gives_the_thrust_of_eq_3(config: VehicleConfig) -> None:
    vehicle = _vehicle(config)
    for thrust_n in (5.0, -5.0, 0.7, 10.0):
        command = vehicle.thrust_map.rpm_scalar(thrust_n)
        end = _fly(vehicle, _state(vehicle, MID_DEPTH_M), (command, command), ESC_SETTLE_S)[-1]
        assert end.rpm == pytest.approx((command, command), abs=RPM_TOL)
        assert vehicle.thrust(end.rpm) == pytest.approx((thrust_n, thrust_n), abs=THRUST_TOL_N)


def test_eq_3_meets_the_papers_speeds_at_the_thrust_limits(config: VehicleConfig) -> None:
    thrust_map = ThrustMap.from_config(config.thrusters, config.vehicle.rho_kg_m3)
    assert thrust_map.rpm_scalar(10.0) == pytest.approx(1800.0, rel=PAPER_RPM_REL_TOL)
    assert thrust_map.rpm_scalar(0.7) == pytest.approx(500.0, rel=PAPER_RPM_REL_TOL)


def test_rotor_speed_ramps_at_the_slew_limit(config: VehicleConfig) -> None:
    vehicle = _vehicle(config)
    after_one_sample = _fly(vehicle, _state(vehicle, MID_DEPTH_M), (1800.0, -1800.0), H_S)[-1]
    ramp = config.simulator.thruster.slew_rpm_per_s * H_S
    assert after_one_sample.rpm == pytest.approx((ramp, -ramp), abs=RPM_TOL)


def test_command_below_the_dead_band_gives_no_thrust(config: VehicleConfig) -> None:
    vehicle = _vehicle(config)
    dead_band = config.simulator.thruster.dead_band_rpm
    below, above = 0.8 * dead_band, 1.2 * dead_band
    from_rest = _fly(vehicle, _state(vehicle, MID_DEPTH_M), (below, -below), 2.0)
    assert all(s.rpm == (0.0, 0.0) for s in from_rest)
    assert vehicle.thrust(from_rest[-1].rpm) == (0.0, 0.0)
    spinning = _state(vehicle, MID_DEPTH_M, rpm=(1000.0, 1000.0))
    assert max(_fly(vehicle, spinning, (below, below), 3.0)[-1].rpm) < STOPPED_RPM
    assert _fly(vehicle, _state(vehicle, MID_DEPTH_M), (above, above), ESC_SETTLE_S)[-1].rpm == (
        pytest.approx((above, above), abs=RPM_TOL)
    )


def test_esc_stops_the_thruster_when_commands_stop_arriving(config: VehicleConfig) -> None:
    vehicle = _vehicle(config)
    timeout_s = config.simulator.thruster.command_timeout_s
    command_rpm = 1000.0
    once = Command((command_rpm, command_rpm), 0.0)
    state = _state(vehicle, MID_DEPTH_M)
    speeds = []
    for _ in range(round(3.0 / H_S)):
        state = vehicle.step(state, once, H_S)
        speeds.append((state.t_s, state.rpm[0]))
    before = [rpm for t, rpm in speeds if t <= timeout_s]
    assert before[-1] > 0.9 * command_rpm, "the ESC follows the command until the timeout"
    assert speeds[-1][1] < STOPPED_RPM
    refreshed = _fly(vehicle, _state(vehicle, MID_DEPTH_M), once.rpm, ESC_SETTLE_S)[-1]
    assert refreshed.rpm == pytest.approx(once.rpm, abs=RPM_TOL)


def test_surface_and_floor_stop_the_vehicle(config: VehicleConfig) -> None:
    vehicle = _vehicle(config)
    floor = config.simulator.tank_depth_m
    ascent = _fly(vehicle, _state(vehicle, 1.0), None, 40.0)
    assert min(s.body.depth_m for s in ascent) == 0.0
    assert ascent[-1].body == RigidBody(0.0, 0.0, 0.0, 0.0)
    full = vehicle.thrust_map.rpm_scalar(config.limits.u_max_n[0])
    dive = _fly(vehicle, _state(vehicle, floor - 1.0), (full, full), 40.0)
    assert max(s.body.depth_m for s in dive) == floor
    assert dive[-1].body.depth_m == floor and dive[-1].body.heave_m_s == 0.0


@pytest.mark.parametrize("step_time_s", [10.0, 33.3, 0.0])
def test_buoyancy_step_happens_at_its_time(config: VehicleConfig, step_time_s: float) -> None:
    change_n = -10.0
    vehicle = _vehicle(config, buoyancy_steps=(BuoyancyStep(step_time_s, change_n),))
    states = _fly(vehicle, _state(vehicle, MID_DEPTH_M), None, step_time_s + 1.0)
    # The surplus a state reports is the one its sample was integrated with, so the step
    # at T first shows in the state at T + h: it acted over the sample that starts at T.
    first = next(s for s in states if s.buoyancy_surplus_n != config.vehicle.buoyancy_surplus_n)
    assert first.t_s == pytest.approx(step_time_s + H_S)
    assert first.buoyancy_surplus_n == config.vehicle.buoyancy_surplus_n + change_n
    assert first.applied_steps == 1


def test_sensor_noise_reproduces_with_its_seed_and_differs_with_another(
    config: VehicleConfig,
) -> None:
    vehicle = _vehicle(config)
    states = _fly(vehicle, _state(vehicle, MID_DEPTH_M), None, 2.0)
    params, rho = config.simulator.sensors, config.vehicle.rho_kg_m3

    def readings(seed: int) -> list[object]:
        sensors = Sensors(params, rho, seed)
        return [sensors.read(s) for s in states]

    assert readings(7) == readings(7)
    assert readings(7) != readings(8)


def test_sensor_noise_has_its_configured_size_and_the_depth_round_trips(
    config: VehicleConfig,
) -> None:
    params, rho = config.simulator.sensors, config.vehicle.rho_kg_m3
    state = _state(_vehicle(config), MID_DEPTH_M)
    sensors = Sensors(params, rho, seed=3)
    depth = np.array(
        [
            depth_from_pressure(
                sensors.read(state).press_abs_hpa,
                params.surface_pressure_hpa,
                rho,
                params.gravity_m_s2,
            )
            for _ in range(20_000)
        ]
    )
    assert float(np.std(depth - MID_DEPTH_M)) == pytest.approx(
        params.depth_noise_m, rel=NOISE_STD_REL_TOL
    )
    quiet = Sensors(replace(params, depth_noise_m=0.0), rho, seed=3).read(state)
    assert depth_from_pressure(
        quiet.press_abs_hpa, params.surface_pressure_hpa, rho, params.gravity_m_s2
    ) == pytest.approx(MID_DEPTH_M, abs=ROUND_TRIP_TOL_M)
