"""The SITL's electrics, hull, drop-weight and faults of the physics against closed forms.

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
from sitl.faults import Fault, FaultSet
from sitl.power import KELVIN_OFFSET, SECONDS_PER_HOUR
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


def _sim(config: VehicleConfig, **changes: object) -> SimulatorParams:
    return replace(config.simulator, **changes)


def _vehicle(
    config: VehicleConfig, sim: SimulatorParams | None = None, faults: VehicleFaults = NO_FAULTS
) -> Delphin2:
    return Delphin2(config.vehicle, config.thrusters, sim or config.simulator, faults)


def _state(vehicle: Delphin2, rpm: tuple[float, float] = (0.0, 0.0)) -> VehicleState:
    body = RigidBody(MID_DEPTH_M, 0.0, 0.0, 0.0)
    surplus = vehicle.vehicle.buoyancy_surplus_n
    return VehicleState(0.0, body, rpm, surplus, power=vehicle.power.initial())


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
