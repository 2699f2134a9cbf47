"""What the simulated board measures: pressure, attitude and rpm, with seeded noise.

Depth is reported as absolute pressure, p = p_surface + ρ g z, in hPa, as a real pressure sensor
does; the autopilot converts it back with the same relation (:mod:`autopilot.core.vehicle.sensing`).
Noise comes from a seeded ``numpy.random.Generator`` so that a run with the same seed reproduces
exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from autopilot.config.simulator import SimSensorParams
from autopilot.core.vehicle.sensing import PA_PER_HPA
from sitl.vehicle import VehicleState


@dataclass(frozen=True)
class Reading:
    """One sensor sample, stamped with the simulated time since boot."""

    time_boot_ms: int
    press_abs_hpa: float
    pitch_rad: float
    pitch_rate_rad_s: float
    rpm: tuple[float, float]


class Sensors:
    """The board's sensors with their noise; ``read`` draws from the generator it owns."""

    def __init__(self, params: SimSensorParams, rho_kg_m3: float, seed: int | None = None) -> None:
        self.params = params
        self.rho_kg_m3 = rho_kg_m3
        self.rng = np.random.default_rng(params.seed if seed is None else seed)
        self._hpa_per_m = rho_kg_m3 * params.gravity_m_s2 / PA_PER_HPA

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
