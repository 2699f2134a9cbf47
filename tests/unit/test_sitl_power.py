"""The SITL's electrics (the thrusters' and the propeller's), hull, drop-weight and faults of the
physics against closed forms.

In-process and pure (:class:`sitl.vehicle.Delphin2`, :mod:`sitl.power`): every expected value is
derived here from the config's parameters, not read off a previous run. Frame: z positive
down, thrust and rpm positive pushing the vehicle down.
"""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from autopilot.config import VehicleConfig
from autopilot.config.simulator import SimulatorParams
from autopilot.config.vertical_plane import VerticalPlaneParams
from autopilot.core.control.plane import Plane
from sitl.faults import Fault, FaultSet
from sitl.power import KELVIN_OFFSET, SECONDS_PER_HOUR, ideal_propeller_w
from sitl.vehicle import (
    NO_COMMAND,
    NO_FAULTS,
    Command,
    Delphin2,
    RigidBody,
    VehicleFaults,
    VehicleState,
    command_from_controls,
)

H_S = 0.1
MID_DEPTH_M = 2.0
ESC_SETTLE_S = 5.0
"""More than 30 time constants of the ESC lag (0.15 s) after the slew ramp."""
REL_TOL = 1e-9
"""Closed forms against sums of many substeps: float rounding only."""
RPM_TOL = 1e-6
TRAJECTORY_TOL = 1e-12
"""Two runs of the same RK4 substeps, grouped into samples differently."""
FAULT_AT_S = 2.0
STEADY_TOL = 1e-9
"""At the steady set-point the thrust equals the drag to the bisection's 2⁻⁶⁰ of its range, and
the speed stays where it starts: float rounding only."""
HAND_TOL = 1e-6
"""A power worked out by hand to seven figures."""


def _sim(config: VehicleConfig, **changes: object) -> SimulatorParams:
    return replace(config.simulator, **changes)


def _vehicle(
    config: VehicleConfig,
    sim: SimulatorParams | None = None,
    faults: VehicleFaults = NO_FAULTS,
    plane: VerticalPlaneParams | None = None,
) -> Delphin2:
    return Delphin2(config.vehicle, config.thrusters, sim or config.simulator, faults, plane)


def _state(
    vehicle: Delphin2,
    rpm: tuple[float, float] = (0.0, 0.0),
    surge_m_s: float = 0.0,
    setpoint: float = 0.0,
) -> VehicleState:
    body = RigidBody(MID_DEPTH_M, 0.0, 0.0, 0.0)
    surplus = vehicle.vehicle.buoyancy_surplus_n
    return VehicleState(
        0.0,
        body,
        rpm,
        surplus,
        power=vehicle.power.initial(),
        surge_m_s=surge_m_s,
        propeller_setpoint=setpoint,
    )


def _plane(config: VehicleConfig) -> VerticalPlaneParams:
    assert config.vertical_plane is not None, "the shipped config has the vehicle at speed"
    return config.vertical_plane


def _fly(
    vehicle: Delphin2,
    state: VehicleState,
    command: Command | tuple[float, float] | None,
    seconds: float,
    dt_s: float = H_S,
) -> list[VehicleState]:
    """Step sample by sample; a fresh rpm command each sample, or one fixed Command (None: none)."""
    states = [state]
    for _ in range(round(seconds / dt_s)):
        if isinstance(command, tuple):
            held = Command(command, state.t_s)
        else:
            held = NO_COMMAND if command is None else replace(command, received_s=state.t_s)
        state = vehicle.step(state, held, dt_s)
        states.append(state)
    return states


def _open_v(config: VehicleConfig, used_ah: float = 0.0) -> float:
    b = config.simulator.battery
    charge = b.initial_charge - used_ah / b.capacity_ah
    return b.empty_v + (b.full_v - b.empty_v) * charge


def _shaft_w(config: VehicleConfig, rpm: float) -> float:
    """2π n Q with Q = T D K_Q / K_T: the torque from eq. (3)'s thrust at the same n and D."""
    rps = abs(rpm) / 60.0
    thrusters, p = config.thrusters, config.simulator.thruster
    thrust_n = config.vehicle.rho_kg_m3 * thrusters.k_t * thrusters.diameter_m**4 * rps * rps
    return (
        2.0
        * math.pi
        * rps
        * thrust_n
        * thrusters.diameter_m
        * p.torque_coefficient
        / (thrusters.k_t)
    )


def test_at_rest_the_pack_carries_the_hotel_load_through_its_resistance(
    config: VehicleConfig,
) -> None:
    vehicle = _vehicle(config)
    end = _fly(vehicle, _state(vehicle), None, 1.0)[-1]
    assert end.power is not None
    b = config.simulator.battery
    v, i = end.power.voltage_v, end.power.current_a
    assert v * i == pytest.approx(b.hotel_load_w, rel=REL_TOL)
    # The pack delivers a sample's load at the charge it had at the sample's start.
    open_v = _open_v(config, end.power.charge_used_ah - i * H_S / SECONDS_PER_HOUR)
    assert v == pytest.approx(open_v - b.internal_resistance_ohm * i, rel=REL_TOL)
    assert end.power.thruster_current_a == (0.0, 0.0)


def test_a_thruster_draws_its_shaft_power_over_the_motor_efficiency(config: VehicleConfig) -> None:
    vehicle = _vehicle(config)
    command = vehicle.thrust_map.rpm_scalar(10.0)
    end = _fly(vehicle, _state(vehicle), (command, -command), ESC_SETTLE_S)[-1]
    assert end.rpm == pytest.approx((command, -command), abs=RPM_TOL)
    assert end.power is not None
    electrical_w = _shaft_w(config, command) / config.simulator.thruster.motor_efficiency
    front_a, rear_a = end.power.thruster_current_a
    assert front_a * end.power.voltage_v == pytest.approx(electrical_w, rel=1e-6)
    assert rear_a == pytest.approx(front_a, rel=1e-6), "reverse draws as much as forward"
    b = config.simulator.battery
    total_w = b.hotel_load_w + 2.0 * electrical_w
    assert end.power.current_a * end.power.voltage_v == pytest.approx(total_w, rel=1e-6)


def test_the_pack_drains_as_the_closed_form_of_a_linear_open_circuit_voltage(
    config: VehicleConfig,
) -> None:
    # No internal resistance: V = V0 − kQ exactly, and dQ/dt = P / V gives
    # Q(t) = (V0 − √(V0² − 2 k P t)) / k with Q in coulombs.
    b = replace(config.simulator.battery, internal_resistance_ohm=0.0, capacity_ah=0.5)
    vehicle = _vehicle(config, _sim(config, battery=b))
    seconds = 600.0
    end = _fly(vehicle, _state(vehicle), None, seconds)[-1]
    assert end.power is not None
    k = (b.full_v - b.empty_v) / (b.capacity_ah * SECONDS_PER_HOUR)
    v0, load = b.full_v, b.hotel_load_w
    charge_c = (v0 - math.sqrt(v0 * v0 - 2.0 * k * load * seconds)) / k
    assert end.power.charge_used_ah * SECONDS_PER_HOUR == pytest.approx(charge_c, rel=1e-4)
    assert end.power.energy_used_j == pytest.approx(load * seconds, rel=REL_TOL)
    assert end.power.voltage_v == pytest.approx(v0 - k * charge_c, rel=1e-4)
    assert end.power.voltage_v < b.full_v - 1.0, "a small pack visibly drained"


def test_a_failing_cell_lowers_the_voltage_at_its_rate_to_its_limit(config: VehicleConfig) -> None:
    sizes = config.simulator.faults
    b = replace(config.simulator.battery, internal_resistance_ohm=0.0)
    vehicle = _vehicle(config, _sim(config, battery=b), VehicleFaults(battery_sag_s=FAULT_AT_S))
    states = _fly(vehicle, _state(vehicle), None, FAULT_AT_S + 30.0)
    for s in states[1:]:
        assert s.power is not None
        sag = min(sizes.battery_sag_v_per_s * max(0.0, s.t_s - FAULT_AT_S), sizes.battery_sag_max_v)
        # With no resistance the voltage is the open-circuit one, at the charge the pack had
        # at the sample's start.
        start_ah = s.power.charge_used_ah - s.power.current_a * H_S / SECONDS_PER_HOUR
        assert s.power.voltage_v == pytest.approx(_open_v(config, start_ah) - sag, rel=REL_TOL)
    assert states[-1].power is not None
    assert states[-1].power.voltage_v < b.full_v - sizes.battery_sag_max_v


def test_the_hull_warms_toward_its_steady_temperature_with_its_time_constant(
    config: VehicleConfig,
) -> None:
    b = replace(config.simulator.battery, internal_resistance_ohm=0.0)
    hull = config.simulator.hull
    vehicle = _vehicle(config, _sim(config, battery=b))
    states = _fly(vehicle, _state(vehicle), None, 1200.0)
    steady = hull.water_temperature_c + hull.thermal_resistance_k_per_w * b.hotel_load_w
    tau = hull.thermal_resistance_k_per_w * hull.heat_capacity_j_per_k
    for s in states[:: round(60.0 / H_S)]:
        assert s.power is not None
        expected = steady + (hull.initial_temperature_c - steady) * math.exp(-s.t_s / tau)
        assert s.power.hull_temp_c == pytest.approx(expected, rel=REL_TOL)
    assert steady < 45.0, "the hotel load alone stays below the Delphin2's 45 °C abort"


def test_thrust_heats_the_hull_through_the_escs_losses(config: VehicleConfig) -> None:
    vehicle = _vehicle(config)
    command = vehicle.thrust_map.rpm_scalar(10.0)
    idle = _fly(vehicle, _state(vehicle), None, 600.0)[-1]
    working = _fly(vehicle, _state(vehicle), (command, command), 600.0)[-1]
    assert idle.power is not None and working.power is not None
    assert working.power.hull_temp_c > idle.power.hull_temp_c + 0.1


def test_an_overheating_hull_rises_at_the_fault_heat_over_its_capacity(
    config: VehicleConfig,
) -> None:
    hull, sizes = config.simulator.hull, config.simulator.faults
    b = replace(config.simulator.battery, internal_resistance_ohm=0.0)
    faults = VehicleFaults(overheat_s=FAULT_AT_S)
    vehicle = _vehicle(config, _sim(config, battery=b), faults)
    seconds = 20.0
    states = _fly(vehicle, _state(vehicle), None, FAULT_AT_S + seconds)
    before = next(s for s in states if s.t_s >= FAULT_AT_S - 1e-9)
    after = states[-1]
    assert before.power is not None and after.power is not None
    heat_w = b.hotel_load_w + sizes.overheat_w
    steady = hull.water_temperature_c + hull.thermal_resistance_k_per_w * heat_w
    tau = hull.thermal_resistance_k_per_w * hull.heat_capacity_j_per_k
    expected = steady + (before.power.hull_temp_c - steady) * math.exp(-seconds / tau)
    assert after.power.hull_temp_c == pytest.approx(expected, rel=REL_TOL)
    slope = (after.power.hull_temp_c - before.power.hull_temp_c) / seconds
    assert slope == pytest.approx(sizes.overheat_w / hull.heat_capacity_j_per_k, rel=0.05)


def test_the_hull_air_follows_the_ideal_gas_law(config: VehicleConfig) -> None:
    vehicle = _vehicle(config)
    hull = config.simulator.hull
    sealed = 1000.0
    at_sealing = vehicle.power.hull_pressure_hpa(hull.initial_temperature_c, sealed)
    assert at_sealing == pytest.approx(sealed, rel=REL_TOL)
    warm = hull.initial_temperature_c + 30.0
    expected = sealed * (warm + KELVIN_OFFSET) / (hull.initial_temperature_c + KELVIN_OFFSET)
    assert vehicle.power.hull_pressure_hpa(warm, sealed) == pytest.approx(expected, rel=REL_TOL)


def test_a_leak_adds_weight_at_its_rate_until_the_compartment_is_full(
    config: VehicleConfig,
) -> None:
    sizes = config.simulator.faults
    vehicle = _vehicle(config, faults=VehicleFaults(leak_s=FAULT_AT_S))
    seconds = FAULT_AT_S + sizes.leak_max_n / sizes.leak_n_per_s + 10.0
    states = _fly(vehicle, _state(vehicle), None, seconds)
    surplus = config.vehicle.buoyancy_surplus_n
    for s in states:
        inflow = min(sizes.leak_n_per_s * max(0.0, s.t_s - FAULT_AT_S), sizes.leak_max_n)
        assert s.flooded_n == pytest.approx(inflow, abs=1e-9)
        assert s.buoyancy_surplus_n == pytest.approx(surplus - inflow, abs=1e-9)
    assert states[-1].body.depth_m > MID_DEPTH_M, "heavier than it floats: it sinks"


def test_heavy_is_a_buoyancy_step_of_its_configured_size(config: VehicleConfig) -> None:
    sizes = config.simulator.faults
    faults = FaultSet((Fault("heavy", FAULT_AT_S), Fault("heavy", math.inf)))
    (step,) = faults.buoyancy_steps(sizes)
    assert (step.time_s, step.change_n) == (FAULT_AT_S, -sizes.heavy_n)
    started = faults.on_signal(5.0).buoyancy_steps(sizes)
    assert [s.time_s for s in started] == [FAULT_AT_S, 5.0], "SIGUSR1 starts the waiting one"


def test_the_drop_weight_falls_once_its_release_time_after_the_first_command(
    config: VehicleConfig,
) -> None:
    drop = config.simulator.drop_weight
    vehicle = _vehicle(config)
    expected_n = (
        drop.mass_kg
        * config.simulator.sensors.gravity_m_s2
        * (1.0 - config.vehicle.rho_kg_m3 / drop.density_kg_m3)
    )
    assert vehicle.drop_weight_n == pytest.approx(expected_n) and expected_n > 10.0
    max_rpm = config.thrusters.max_rpm
    release = command_from_controls(0.0, 0.0, max_rpm, FAULT_AT_S, release=1.0)
    assert release is not None and release.release_s == FAULT_AT_S
    state, surplus = _state(vehicle), config.vehicle.buoyancy_surplus_n
    command = NO_COMMAND
    for k in range(round(10.0 / H_S)):
        t_s = k * H_S
        if t_s >= FAULT_AT_S - 1e-9:
            # One command asks for the release, every later one not: it stays released.
            asked = 1.0 if abs(t_s - FAULT_AT_S) < 1e-9 else 0.0
            received = command_from_controls(0.0, 0.0, max_rpm, t_s, release=asked)
            assert received is not None
            command = received.after(command)
        state = vehicle.step(state, command, H_S)
        due = t_s >= FAULT_AT_S + drop.release_time_s - 1e-9
        assert state.weight_dropped == due
        assert state.buoyancy_surplus_n == pytest.approx(surplus + (expected_n if due else 0.0))


def test_a_nan_or_small_drop_weight_control_releases_nothing(config: VehicleConfig) -> None:
    max_rpm = config.thrusters.max_rpm
    for value in (math.nan, 0.0, -1.0, 0.5):
        command = command_from_controls(0.1, 0.1, max_rpm, 1.0, release=value)
        assert command is not None and math.isinf(command.release_s), value


def test_reverse_commands_give_reverse_thrust_by_eq_3_within_the_reverse_limit(
    config: VehicleConfig,
) -> None:
    vehicle = _vehicle(config)
    command = vehicle.thrust_map.rpm_scalar(-8.0)
    end = _fly(vehicle, _state(vehicle), (command, command), ESC_SETTLE_S)[-1]
    assert end.rpm == pytest.approx((command, command), abs=RPM_TOL)
    assert vehicle.thrust(end.rpm) == pytest.approx((-8.0, -8.0), abs=1e-6)
    assert end.body.depth_m < MID_DEPTH_M, "upward thrust: it rises"
    limit = 1000.0
    limited_sim = _sim(config, thruster=replace(config.simulator.thruster, max_reverse_rpm=limit))
    limited = _vehicle(config, limited_sim)
    end = _fly(limited, _state(limited), (-2000.0, 2000.0), ESC_SETTLE_S)[-1]
    assert end.rpm == pytest.approx((-limit, 2000.0), abs=RPM_TOL)


@pytest.mark.parametrize("index", [0, 1])
def test_a_stalled_thruster_stops_dead_and_draws_nothing(config: VehicleConfig, index: int) -> None:
    stall = (FAULT_AT_S, math.inf) if index == 0 else (math.inf, FAULT_AT_S)
    vehicle = _vehicle(config, faults=VehicleFaults(stall_s=stall))
    states = _fly(vehicle, _state(vehicle), (1500.0, 1500.0), FAULT_AT_S + 3.0)
    other = 1 - index
    for s in states[1:]:
        assert s.power is not None
        if s.t_s > FAULT_AT_S + 1e-9:
            assert s.rpm[index] == 0.0 and s.power.thruster_current_a[index] == 0.0
            assert s.rpm[other] > 1400.0
        else:
            assert s.rpm[index] > 0.0


def test_a_reversed_thruster_spins_against_its_command(config: VehicleConfig) -> None:
    vehicle = _vehicle(config, faults=VehicleFaults(reversed_s=(math.inf, 0.0)))
    end = _fly(vehicle, _state(vehicle), (1500.0, 1500.0), ESC_SETTLE_S)[-1]
    assert end.rpm == pytest.approx((1500.0, -1500.0), abs=RPM_TOL)
    # Front down, rear up: the moment x_f T_f + x_r T_r pitches the nose down (θ < 0).
    assert end.body.pitch_rad < -0.01


def test_the_physics_keeps_its_step_whatever_the_sample_time(config: VehicleConfig) -> None:
    vehicle = _vehicle(config)
    assert vehicle.substeps(H_S) == config.simulator.substeps
    assert vehicle.substeps(H_S / 2) == config.simulator.substeps // 2
    assert vehicle.substeps(2 * H_S) == 2 * config.simulator.substeps
    command = Command((1500.0, 900.0), 0.0)
    fine = _fly(vehicle, _state(vehicle), replace(command), 3.0, dt_s=H_S / 2)
    coarse = _fly(vehicle, _state(vehicle), replace(command), 3.0, dt_s=H_S)
    for k, s in enumerate(coarse):
        twin = fine[2 * k]
        assert s.t_s == pytest.approx(twin.t_s)
        assert s.body.depth_m == pytest.approx(twin.body.depth_m, abs=TRAJECTORY_TOL)
        assert s.body.pitch_rad == pytest.approx(twin.body.pitch_rad, abs=TRAJECTORY_TOL)


def _disk_area_m2(plane: VerticalPlaneParams) -> float:
    return math.pi * plane.propeller.diameter_m**2 / 4.0


def test_the_propellers_ideal_power_is_momentum_theorys_for_an_actuator_disk(
    config: VehicleConfig,
) -> None:
    rho, area = config.vehicle.rho_kg_m3, _disk_area_m2(_plane(config))
    # At rest (bollard) v_i = √(T / (2ρA)), so P = T^(3/2) / √(2ρA).
    thrust = 40.0
    bollard = thrust**1.5 / math.sqrt(2.0 * rho * area)
    assert ideal_propeller_w(thrust, 0.0, rho, area) == pytest.approx(bollard, rel=REL_TOL)
    # With T = 3/2 ρ A V_a², √(V_a² + 2T/(ρA)) = 2 V_a: v_i = V_a / 2 and P = 3/2 T V_a.
    advance = 0.64
    thrust = 1.5 * rho * area * advance**2
    half = ideal_propeller_w(thrust, advance, rho, area)
    assert half == pytest.approx(1.5 * thrust * advance, rel=REL_TOL)
    # The Delphin2 at a steady 1.0 m/s, by hand: T = 29.98 N / (1 − 0.5) = 59.96 N at
    # V_a = 1.0 (1 − 0.36) = 0.64 m/s through A = π 0.305² / 4 = 0.07306166 m²:
    # 2T/(ρA) = 1.641353, √(0.4096 + 1.641353) = 1.432115, P = 59.96 (0.64 + 1.432115) / 2.
    assert ideal_propeller_w(59.96, 0.64, rho, area) == pytest.approx(62.12201, rel=HAND_TOL)
    assert ideal_propeller_w(0.0, advance, rho, area) == 0.0
    assert ideal_propeller_w(-5.0, advance, rho, area) == 0.0, "overrun: it gives nothing back"


def test_a_stopped_or_overrun_propeller_draws_nothing(config: VehicleConfig) -> None:
    plane = _plane(config)
    power = _vehicle(config, plane=plane).power
    p = plane.propeller
    for u in (0.0, 0.5, 1.0):
        assert power.propeller_w(0.0, u) == 0.0
        assert power.propeller_w(p.dead_band_setpoint - 1.0, u) == 0.0
    fast_u = 2.0
    assert p.own_thrust_n(p.dead_band_setpoint, fast_u, config.vehicle.rho_kg_m3) < 0.0
    assert power.propeller_w(p.dead_band_setpoint, fast_u) == 0.0
    assert _vehicle(config).power.propeller_w(p.max_setpoint, 1.0) == 0.0, "no propeller fitted"


def test_a_hovering_vehicle_with_a_propeller_draws_as_one_without_float_for_float(
    config: VehicleConfig,
) -> None:
    command = (1500.0, 900.0)
    with_plane = _vehicle(config, plane=_plane(config))
    without = _vehicle(config)
    hover = _fly(with_plane, _state(with_plane), command, 30.0)
    bare = _fly(without, _state(without), command, 30.0)
    assert [s.power for s in hover] == [s.power for s in bare]
    assert all(s.power is not None and s.power.propeller_current_a == 0.0 for s in hover)


@pytest.mark.parametrize("speed_m_s", [0.8, 1.0])
def test_at_a_steady_speed_the_pack_carries_the_propellers_ideal_power_over_its_efficiency(
    config: VehicleConfig, speed_m_s: float
) -> None:
    """In steady flight the propeller's thrust on the hull, T (1 − t), is the drag −X_uu u²; the
    pack carries P_i(T, u (1 − w_t)) / η on top of the hover's load, and its ESC's share heats
    the hull."""
    plane = _plane(config)
    p, sim = plane.propeller, config.simulator
    b, hull = sim.battery, sim.hull
    vehicle = _vehicle(config, plane=plane)
    setpoint = Plane.of(config.vehicle, plane).steady_setpoint(speed_m_s)
    flight = Command((0.0, 0.0), 0.0, propeller_setpoint=setpoint)
    cruise = _fly(vehicle, _state(vehicle, surge_m_s=speed_m_s, setpoint=setpoint), flight, 1.0)
    hover = _fly(vehicle, _state(vehicle), (0.0, 0.0), 1.0)
    thrust = plane.surge.drag_kg_m * speed_m_s**2 / (1.0 - p.thrust_deduction)
    advance = speed_m_s * (1.0 - p.wake_fraction)
    rho, area = config.vehicle.rho_kg_m3, _disk_area_m2(plane)
    induced = 0.5 * (-advance + math.sqrt(advance**2 + 2.0 * thrust / (rho * area)))
    electrical_w = thrust * (advance + induced) / sim.propeller.efficiency
    for s in cruise[1:]:
        assert s.surge_m_s == pytest.approx(speed_m_s, rel=STEADY_TOL)
        assert s.power is not None
        load_w = s.power.voltage_v * s.power.current_a
        assert load_w == pytest.approx(b.hotel_load_w + electrical_w, rel=STEADY_TOL)
        prop_w = s.power.propeller_current_a * s.power.voltage_v
        assert prop_w == pytest.approx(electrical_w, rel=STEADY_TOL)

    def current_a(load_w: float) -> float:
        """I = P / V from the full pack, V = (E + √(E² − 4 R P)) / 2."""
        e, r = _open_v(config), b.internal_resistance_ohm
        return load_w / (0.5 * (e + math.sqrt(e * e - 4.0 * r * load_w)))

    flying, resting, start = cruise[1].power, hover[1].power, cruise[0].power
    assert flying is not None and resting is not None and start is not None
    extra_a = current_a(b.hotel_load_w + electrical_w) - current_a(b.hotel_load_w)
    assert flying.current_a - resting.current_a == pytest.approx(extra_a, rel=STEADY_TOL)
    assert extra_a > 2.0, "at speed the propeller draws more than the whole hover"
    heat_w = (
        b.hotel_load_w
        + hull.esc_heat_fraction * electrical_w
        + b.internal_resistance_ohm * flying.current_a**2
    )
    steady = hull.water_temperature_c + hull.thermal_resistance_k_per_w * heat_w
    decay = math.exp(-H_S / (hull.thermal_resistance_k_per_w * hull.heat_capacity_j_per_k))
    expected_c = steady + (start.hull_temp_c - steady) * decay
    assert flying.hull_temp_c == pytest.approx(expected_c, rel=STEADY_TOL)
