"""The simulator's configuration: the thrusters' dynamics and electrical load, the propeller's
electrical load, the battery, the hull's heat, the drop-weight, the sensors' noise, the tank, the
buoyancy steps and the sizes of the faults ``--fault`` injects."""

from __future__ import annotations

from dataclasses import dataclass, field

from autopilot.config.fields import (
    GRAVITY_M_S2,
    NON_NEGATIVE,
    POSITIVE,
    SURFACE_PRESSURE_HPA,
    plausible,
)
from autopilot.typedyaml.building import Invalid

FRACTION = {"gt": 0.0, "le": 1.0}
TEMPERATURE_C = plausible(-5.0, 60.0)
"""A hull or the water around it, from ice to a tropical harbour in the sun."""


@dataclass(frozen=True)
class SimThrusterParams:
    """The simulated thruster and its ESC (assumed: the paper gives no thruster dynamics)."""

    time_constant_s: float = field(metadata=POSITIVE)
    """First-order lag of the actual rpm behind the commanded rpm."""
    slew_rpm_per_s: float = field(metadata=POSITIVE)
    """Largest rate of change of the actual rpm."""
    dead_band_rpm: float = field(metadata=NON_NEGATIVE)
    """Below this commanded speed the motor does not turn (text section 2: about 500 rpm)."""
    command_timeout_s: float = field(metadata=POSITIVE)
    """The ESC stops the thruster when no command arrived for this long."""
    max_reverse_rpm: float = field(metadata=POSITIVE)
    """The ESC clips a reverse (negative, upward-thrust) set-point to minus this."""
    torque_coefficient: float = field(metadata=plausible(0.0, 1.0, low_open=True))
    """K_Q: the propeller's shaft torque is ρ K_Q n² D⁵ (n in rev/s), as its thrust is
    ρ K_T n² D⁴ by eq. (3); the shaft power is 2π n times that torque."""
    motor_efficiency: float = field(metadata=FRACTION)
    """Shaft power over the electrical power that motor and ESC draw from the battery."""


@dataclass(frozen=True)
class SimPropellerParams:
    """The electrical load of the rear propeller (``vertical_plane.propeller``; a vehicle without
    one draws nothing): its ideal power by momentum theory over one overall efficiency
    (:mod:`sitl.power`)."""

    efficiency: float = field(metadata=FRACTION)
    """The ideal (actuator-disk) power over the electrical power drawn from the battery: the
    propeller's figure of merit times its motor's and ESC's efficiency."""


@dataclass(frozen=True)
class SimSensorParams:
    """Simulated sensors: what the board reports and how noisy it is (noise is assumed)."""

    rate_hz: float = field(metadata={"gt": 0.0, "le": 1000.0})
    """ATTITUDE, SCALED_PRESSURE2 and ESC_STATUS rate; the physics' own step is 1/(rate ×
    substeps) whatever rate the board is told to send at (``autopilot-sitl --rate-hz``)."""
    surface_pressure_hpa: float = field(metadata=SURFACE_PRESSURE_HPA)
    """Air pressure at the water surface."""
    gravity_m_s2: float = field(metadata=GRAVITY_M_S2)
    depth_noise_m: float = field(metadata=NON_NEGATIVE)
    """Standard deviation of the depth (as pressure) noise."""
    pitch_noise_rad: float = field(metadata=NON_NEGATIVE)
    pitch_rate_noise_rad_s: float = field(metadata=NON_NEGATIVE)
    rpm_noise: float = field(metadata=NON_NEGATIVE)
    voltage_noise_v: float = field(metadata=NON_NEGATIVE)
    """Of the battery voltage (BATTERY_STATUS, ESC_STATUS)."""
    current_noise_a: float = field(metadata=NON_NEGATIVE)
    """Of the battery current and each thruster's current."""
    temperature_noise_c: float = field(metadata=NON_NEGATIVE)
    """Of the hull's temperature (SCALED_PRESSURE)."""
    seed: int = field(metadata={"ge": 0})
    """Seed of the noise generator: the same seed gives the same run."""


@dataclass(frozen=True)
class SimBatteryParams:
    """The battery: its open-circuit voltage falls linearly with the charge drawn from it, and
    its terminal voltage sags under load through its internal resistance."""

    full_v: float = field(metadata=plausible(1.0, 1000.0))
    """Open-circuit voltage when full."""
    empty_v: float = field(metadata=plausible(1.0, 1000.0))
    """Open-circuit voltage when empty (the charge goes no lower)."""
    capacity_ah: float = field(metadata=plausible(0.0, 1e4, low_open=True))
    internal_resistance_ohm: float = field(metadata=plausible(0.0, 100.0))
    initial_charge: float = field(metadata=FRACTION)
    """The fraction of the capacity left at the start."""
    hotel_load_w: float = field(metadata=plausible(0.0, 1e5))
    """What everything but the thrusters and the propeller draws (computer, sensors, board), all
    the time."""

    def validate(self) -> None:
        if self.empty_v >= self.full_v:
            raise Invalid("empty_v", "must be below full_v")


@dataclass(frozen=True)
class SimHullParams:
    """The hull's internal temperature: one heat capacity warmed by the electronics' losses and
    cooled through the hull by the water around it."""

    water_temperature_c: float = field(metadata=TEMPERATURE_C)
    """The water's (SCALED_PRESSURE2.temperature) and what the hull cools toward."""
    initial_temperature_c: float = field(metadata=TEMPERATURE_C)
    """The hull's at the start, when it was sealed (at the surface air pressure)."""
    thermal_resistance_k_per_w: float = field(metadata=POSITIVE)
    """Hull interior to water: the steady rise above the water per watt of heat inside."""
    heat_capacity_j_per_k: float = field(metadata=POSITIVE)
    esc_heat_fraction: float = field(metadata={"ge": 0.0, "le": 1.0})
    """The part of the thrusters' and the propeller's electrical power lost as heat inside the
    hull (the ESCs' losses); the hotel load and the battery's I²R losses are heat inside the
    hull too."""


@dataclass(frozen=True)
class SimDropWeightParams:
    """The drop-weight: released on the board's command (docs/board.md), once, for good."""

    mass_kg: float = field(metadata=plausible(0.0, 1e4))
    """0: none fitted. Part of the vehicle's weight W (and of B − W) until released."""
    density_kg_m3: float = field(metadata=plausible(1100.0, 25_000.0))
    """Denser than any water: its weight in water is m g (1 − ρ / this)."""
    release_time_s: float = field(metadata=plausible(0.0, 600.0))
    """From the first command to release to the weight falling away."""


@dataclass(frozen=True)
class SimFaultParams:
    """How big the faults of ``--fault`` are (sitl/faults.py)."""

    leak_n_per_s: float = field(metadata=POSITIVE)
    """``leak``: water comes in and adds weight at this rate."""
    leak_max_n: float = field(metadata=POSITIVE)
    """``leak``: until this much water has come in (the compartment is full)."""
    heavy_n: float = field(metadata=POSITIVE)
    """``heavy``: B − W falls by this much at once (a flooded compartment)."""
    battery_sag_v_per_s: float = field(metadata=POSITIVE)
    """``battery-sag``: the open-circuit voltage falls at this rate (a failing cell) …"""
    battery_sag_max_v: float = field(metadata=POSITIVE)
    """… until it has lost this much."""
    overheat_w: float = field(metadata=POSITIVE)
    """``temperature``: heat added inside the hull (a shorted ESC, a cell venting)."""
    glitch_m: float = field(metadata=POSITIVE)
    """``glitch``: one pressure sample jumps by this depth, deeper and shallower in turn …"""
    glitch_period_s: float = field(metadata=POSITIVE)
    """… every this many seconds."""
    clock_jump_s: float = field(metadata=POSITIVE)
    """``clock-jump``: ``time_boot_ms`` jumps forward by this, once, and stays ahead."""
    clock_spike_s: float = field(metadata=POSITIVE)
    """``clock-spike``: one sample is stamped this far ahead."""
    clock_back_s: float = field(metadata=POSITIVE)
    """``clock-back``: ``time_boot_ms`` steps back by this, once."""
    reboot_boot_s: float = field(metadata=NON_NEGATIVE)
    """``reboot``: ``time_boot_ms`` starts again from this (the board's boot time)."""


@dataclass(frozen=True)
class BuoyancyStep:
    """At ``time_s`` the buoyancy surplus B − W changes by ``change_n`` (negative: heavier)."""

    time_s: float = field(metadata=NON_NEGATIVE)
    change_n: float


@dataclass(frozen=True)
class SimulatorParams:
    """The SITL vehicle: integration, the tank, thrusters, sensors and disturbances."""

    substeps: int = field(metadata={"ge": 1, "le": 1000})
    """RK4 steps per sensor sample (1 / ``sensors.rate_hz``)."""
    tank_depth_m: float = field(metadata=POSITIVE)
    """The simulated tank's floor (text section 4: the tank is 4 m deep). The simulator's only:
    the vehicle's own limit is ``vehicle.depth_rating_m``."""
    initial_depth_m: float = field(metadata=NON_NEGATIVE)
    initial_pitch_rad: float
    thruster: SimThrusterParams
    propeller: SimPropellerParams
    sensors: SimSensorParams
    battery: SimBatteryParams
    hull: SimHullParams
    drop_weight: SimDropWeightParams
    faults: SimFaultParams
    buoyancy_steps: tuple[BuoyancyStep, ...] = field(metadata={"allow_empty": True})

    def validate(self) -> None:
        if self.initial_depth_m > self.tank_depth_m:
            raise Invalid("initial_depth_m", "starts below the tank floor")
        times = [step.time_s for step in self.buoyancy_steps]
        if times != sorted(times):
            raise Invalid("buoyancy_steps", "steps must be in time order")

    @property
    def substep_s(self) -> float:
        """The length of one RK4 step: the physics' own step, whatever the board's rate."""
        return 1.0 / (self.sensors.rate_hz * self.substeps)
