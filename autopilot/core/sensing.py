"""Hydrostatic depth ↔ absolute pressure, p = p_surface + ρ g z (pressure in hPa, depth in m).

The board reports depth as absolute pressure (SCALED_PRESSURE2.press_abs, hPa); the autopilot
turns it back into depth with the surface pressure it was configured with or calibrated at
start, and the SITL uses the same relation to produce the reading.
"""

from __future__ import annotations

PA_PER_HPA = 100.0


def pressure_from_depth(
    depth_m: float, surface_hpa: float, rho_kg_m3: float, gravity_m_s2: float
) -> float:
    return surface_hpa + rho_kg_m3 * gravity_m_s2 * depth_m / PA_PER_HPA


def depth_from_pressure(
    press_abs_hpa: float, surface_hpa: float, rho_kg_m3: float, gravity_m_s2: float
) -> float:
    return (press_abs_hpa - surface_hpa) * PA_PER_HPA / (rho_kg_m3 * gravity_m_s2)
