"""The vehicle's electrics: the thrusters' and the propeller's load, the battery that feeds it
and the hull it heats.

Pure, like :mod:`sitl.vehicle`, which steps it once a sample with the rotor speeds of its
substeps and the propeller's mean electrical power over them:

    shaft power of a thruster   P_s = 2π n Q,  Q = ρ K_Q n² D⁵   (n = rpm / 60, rev/s)
    its electrical power        P_e = P_s / η                    (motor and ESC)
    the propeller's ideal power P_i = T (V_a + v_i),  v_i = (−V_a + √(V_a² + 2T / (ρA))) / 2
    its electrical power        P_e,prop = P_i / η_prop          (figure of merit, motor and ESC)
    the battery's load          P   = P_hotel + P_e,front + P_e,rear + P_e,prop
    open-circuit voltage        E   = E_empty + (E_full − E_empty) · charge − sag
    terminal voltage            V   = E − R I,  I = P / V   ⇒  V = (E + √(E² − 4 R P)) / 2
    hull temperature            C dT/dt = P_heat − (T − T_water) / R_th,
                                P_heat = P_hotel + f_ESC (P_e,front + P_e,rear + P_e,prop) + R I²

Eq. (3) gives the thrust of a thruster from the same ρ, n and D with K_T; K_Q and η are the
simulator's (``simulator.thruster``), so the load follows thrust and rpm: about 3 W a thruster
at hover, 29 W at 10 N. The propeller's ideal power is momentum theory's for an actuator disk of
area A = πD²/4 giving the propeller's own thrust T = ρ n² D⁴ K_T(J) (before the hull's thrust
deduction, ``vertical_plane.propeller``) in water arriving at V_a = u (1 − w_t), v_i the speed
the disk adds; η_prop is ``simulator.propeller.efficiency``. Stopped, or overrun by the water
(T ≤ 0, no regeneration), it draws nothing; at a steady 0.8 m/s it draws about 76 W, at 1.0 m/s
148 W (T = 60 N). Its current is in the pack's (BATTERY_STATUS) and in no ESC_STATUS entry: the
board's interface has no propeller feedback yet (docs/board.md). A pack that cannot deliver P
(E² < 4 R P) gives the most it can, at V = E/2. The ESCs hold their speed whatever the voltage:
no brown-out is modelled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.config.simulator import (
    SimBatteryParams,
    SimHullParams,
    SimPropellerParams,
    SimThrusterParams,
)
from autopilot.config.vehicle import ThrusterParams
from autopilot.config.vertical_plane import PropellerParams

SECONDS_PER_HOUR = 3600.0
KELVIN_OFFSET = 273.15
"""0 °C in kelvin: the hull's sealed air follows the ideal gas law, p ∝ T in kelvin."""


@dataclass(frozen=True)
class PowerState:
    """The battery and the hull at the end of a sample."""

    charge_used_ah: float
    """Drawn from the pack since the start."""
    energy_used_j: float
    voltage_v: float
    """Terminal voltage under the sample's mean load."""
    current_a: float
    """Total current drawn over the sample."""
    thruster_current_a: tuple[float, float]
    """Front and rear thrusters' share of it."""
    propeller_current_a: float
    """The propeller's share of it."""
    hull_temp_c: float


def ideal_propeller_w(
    thrust_n: float, advance_m_s: float, rho_kg_m3: float, disk_area_m2: float
) -> float:
    """P_i = T (V_a + v_i), v_i = (−V_a + √(V_a² + 2T/(ρA)))/2: the power an actuator disk of
    area A gives the water to make ``thrust_n`` in water arriving at ``advance_m_s``; 0 for
    T ≤ 0."""
    if thrust_n <= 0.0:
        return 0.0
    # V_a + v_i = (V_a + √(V_a² + 2T/(ρA))) / 2
    root = math.sqrt(advance_m_s * advance_m_s + 2.0 * thrust_n / (rho_kg_m3 * disk_area_m2))
    return thrust_n * 0.5 * (advance_m_s + root)


class PowerModel:
    """The electrical and thermal model of the module docstring for one configured vehicle;
    ``propeller`` None: a vehicle without one."""

    def __init__(
        self,
        thrusters: ThrusterParams,
        sim_thruster: SimThrusterParams,
        battery: SimBatteryParams,
        hull: SimHullParams,
        rho_kg_m3: float,
        propeller: PropellerParams | None,
        sim_propeller: SimPropellerParams,
    ) -> None:
        self.battery = battery
        self.hull = hull
        self.rho_kg_m3 = rho_kg_m3
        self.propeller = propeller
        self.propeller_efficiency = sim_propeller.efficiency
        self._disk_area_m2 = (
            math.pi * propeller.diameter_m**2 / 4.0 if propeller is not None else 0.0
        )
        """A = πD²/4, the propeller's disk."""
        torque_per_rps2 = rho_kg_m3 * sim_thruster.torque_coefficient * thrusters.diameter_m**5
        self._w_per_rpm3 = 2.0 * math.pi * torque_per_rps2 / sim_thruster.motor_efficiency / 60.0**3
        """2π ρ K_Q D⁵ / η over (rev/min per rev/s)³: the electrical power is this times rpm³."""

    def initial(self) -> PowerState:
        b = self.battery
        open_v = self.open_circuit_v(0.0, 0.0)
        voltage, current = self.terminal(open_v, b.hotel_load_w)
        return PowerState(
            0.0, 0.0, voltage, current, (0.0, 0.0), 0.0, self.hull.initial_temperature_c
        )

    def thruster_w(self, rpm: float) -> float:
        """Electrical power of one thruster at ``rpm`` (either sign)."""
        return self._w_per_rpm3 * abs(rpm) ** 3

    def propeller_w(self, setpoint: float, u_m_s: float) -> float:
        """Electrical power of the propeller at ``setpoint`` and the surge speed ``u_m_s``:
        P_i / η_prop of its own thrust T (0 without a propeller, stopped or overrun)."""
        p = self.propeller
        if p is None:
            return 0.0
        thrust_n = p.own_thrust_n(setpoint, u_m_s, self.rho_kg_m3)
        if thrust_n <= 0.0:
            return 0.0
        advance = p.advance_speed_m_s(u_m_s)
        ideal_w = ideal_propeller_w(thrust_n, advance, self.rho_kg_m3, self._disk_area_m2)
        return ideal_w / self.propeller_efficiency

    def open_circuit_v(self, charge_used_ah: float, sag_v: float) -> float:
        b = self.battery
        charge = max(0.0, b.initial_charge - charge_used_ah / b.capacity_ah)
        return b.empty_v + (b.full_v - b.empty_v) * charge - sag_v

    def terminal(self, open_v: float, load_w: float) -> tuple[float, float]:
        """(V, I) of the pack delivering ``load_w`` through its internal resistance."""
        r = self.battery.internal_resistance_ohm
        discriminant = open_v * open_v - 4.0 * r * load_w
        voltage = 0.5 * (open_v + math.sqrt(discriminant)) if discriminant > 0.0 else 0.5 * open_v
        voltage = max(voltage, 0.0)
        return voltage, (load_w / voltage if voltage > 0.0 else 0.0)

    def step(
        self,
        state: PowerState,
        speeds: list[tuple[float, float]],
        sample_s: float,
        sag_v: float = 0.0,
        extra_heat_w: float = 0.0,
        propeller_w: float = 0.0,
    ) -> PowerState:
        """The pack and the hull after a sample of ``sample_s`` whose substeps ran at ``speeds``
        and the propeller drew ``propeller_w`` on average (:meth:`propeller_w`).

        The pack delivers the sample's mean load at the voltage of its charge at the sample's
        start (a 0.1 s sample draws a few microvolts' worth). ``sag_v`` lowers the open-circuit
        voltage (a failing cell); ``extra_heat_w`` heats the hull (a fault).
        """
        b, hull = self.battery, self.hull
        front_cubed = rear_cubed = 0.0
        for front, rear in speeds:  # the hot path of every simulated sample: no calls
            front_cubed += abs(front * front * front)
            rear_cubed += abs(rear * rear * rear)
        per_substep = self._w_per_rpm3 / len(speeds)
        front_w, rear_w = per_substep * front_cubed, per_substep * rear_cubed
        # Without the propeller its 0.0 is added: the same floats as a vehicle without one.
        load_w = b.hotel_load_w + front_w + rear_w + propeller_w
        voltage, current = self.terminal(self.open_circuit_v(state.charge_used_ah, sag_v), load_w)
        split = (front_w / voltage, rear_w / voltage) if voltage > 0.0 else (0.0, 0.0)
        propeller_a = propeller_w / voltage if voltage > 0.0 else 0.0
        loss_w = b.internal_resistance_ohm * current * current
        esc_w = front_w + rear_w + propeller_w
        heat_w = b.hotel_load_w + hull.esc_heat_fraction * esc_w + loss_w
        # Exact over the sample for its heat: T relaxes toward its steady value with the time
        # constant R_th C.
        steady_c = hull.water_temperature_c + hull.thermal_resistance_k_per_w * (
            heat_w + extra_heat_w
        )
        decay = math.exp(-sample_s / (hull.thermal_resistance_k_per_w * hull.heat_capacity_j_per_k))
        return PowerState(
            state.charge_used_ah + current * sample_s / SECONDS_PER_HOUR,
            state.energy_used_j + load_w * sample_s,
            voltage,
            current,
            split,
            propeller_a,
            steady_c + (state.hull_temp_c - steady_c) * decay,
        )

    def hull_pressure_hpa(self, temp_c: float, sealed_hpa: float) -> float:
        """The hull's air, sealed at ``sealed_hpa`` and the initial temperature, at ``temp_c``."""
        sealed_k = self.hull.initial_temperature_c + KELVIN_OFFSET
        return sealed_hpa * (temp_c + KELVIN_OFFSET) / sealed_k

    def remaining(self, state: PowerState) -> float:
        """The fraction of the capacity left."""
        b = self.battery
        return max(0.0, b.initial_charge - state.charge_used_ah / b.capacity_ah)
