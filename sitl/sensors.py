"""What the simulated board measures: pressure, attitude and rpm, and its health (the battery,
the thrusters' currents, the hull's temperature and pressure), with seeded noise.

Depth is reported as absolute pressure, p = p_surface + ρ g z, in hPa, as a real pressure sensor
does; the autopilot converts it back with the same relation (:mod:`autopilot.core.vehicle.sensing`).
Noise comes from seeded ``numpy.random.Generator``s so that a run with the same seed reproduces
exactly; the health readings draw from a generator of their own, so that the control readings
are the same whether or not they are read.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from autopilot.config.simulator import SimSensorParams
from autopilot.core.vehicle.sensing import PA_PER_HPA
from sitl.power import PowerModel
from sitl.vehicle import VehicleState

HEALTH_STREAM = 1
"""The health readings' generator is seeded with (seed, this): a stream of its own."""


@dataclass(frozen=True)
class Reading:
    """One sensor sample, stamped with the simulated time since boot."""

    time_boot_ms: int
    press_abs_hpa: float
    pitch_rad: float
    pitch_rate_rad_s: float
    rpm: tuple[float, float]


@dataclass(frozen=True)
class HealthReading:
    """The board's health sensors at one sample."""

    voltage_v: float
    current_a: float
    thruster_current_a: tuple[float, float]
    consumed_mah: float
    energy_hj: float
    remaining: float
    """Fraction of the capacity left, 0–1."""
    hull_temp_c: float
    hull_press_hpa: float


class Sensors:
    """The board's sensors with their noise; ``read`` draws from the generator it owns."""

    def __init__(self, params: SimSensorParams, rho_kg_m3: float, seed: int | None = None) -> None:
        self.params = params
        self.rho_kg_m3 = rho_kg_m3
        self.seed = params.seed if seed is None else seed
        self.rng = np.random.default_rng(self.seed)
        self.health_rng = np.random.default_rng((self.seed, HEALTH_STREAM))
        self._hpa_per_m = rho_kg_m3 * params.gravity_m_s2 / PA_PER_HPA

    @property
    def hpa_per_m(self) -> float:
        """ρ g in hPa per metre of depth."""
        return self._hpa_per_m

    def read(self, state: VehicleState) -> Reading:
        p = self.params
        noise = self.rng.standard_normal(5)
        depth_m = state.body.depth_m + p.depth_noise_m * noise[0]
        return Reading(
            time_boot_ms=round(state.t_s * 1000.0),
            press_abs_hpa=p.surface_pressure_hpa + self._hpa_per_m * depth_m,
            pitch_rad=state.body.pitch_rad + p.pitch_noise_rad * noise[1],
            pitch_rate_rad_s=state.body.pitch_rate_rad_s + p.pitch_rate_noise_rad_s * noise[2],
            rpm=(state.rpm[0] + p.rpm_noise * noise[3], state.rpm[1] + p.rpm_noise * noise[4]),
        )

    def read_health(self, state: VehicleState, power: PowerModel) -> HealthReading:
        p = self.params
        e = state.power if state.power is not None else power.initial()
        noise = self.health_rng.standard_normal(5)
        hull_c = e.hull_temp_c + p.temperature_noise_c * noise[4]
        return HealthReading(
            voltage_v=e.voltage_v + p.voltage_noise_v * noise[0],
            current_a=e.current_a + p.current_noise_a * noise[1],
            thruster_current_a=(
                e.thruster_current_a[0] + p.current_noise_a * noise[2],
                e.thruster_current_a[1] + p.current_noise_a * noise[3],
            ),
            consumed_mah=1000.0 * e.charge_used_ah,
            energy_hj=e.energy_used_j / 100.0,
            remaining=power.remaining(e),
            hull_temp_c=hull_c,
            # One sensor, as ArduSub's internal barometer: its pressure and its temperature.
            hull_press_hpa=power.hull_pressure_hpa(hull_c, p.surface_pressure_hpa),
        )
