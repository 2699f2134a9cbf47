"""Hydrostatic depth ↔ absolute pressure, p = p_surface + ρ g z, and stuck sensors (pure).

The board reports depth as absolute pressure (SCALED_PRESSURE2.press_abs, hPa); the autopilot
turns it back into depth with its surface reference (:mod:`autopilot.core.vehicle.surface`), and the
SITL uses the same relation to produce the reading.

A live sensor is never perfectly still: its noise floor (about 1 hPa for the SITL's 1 cm, a
fraction of a hPa for a real pressure sensor; a few milliradians for an attitude estimate)
makes consecutive readings differ in their last bits. A reading that repeats bit for bit while
its timestamps advance is a sensor that has stuck (a frozen driver, a dead I²C bus behind a
board that keeps publishing the last value): :class:`Repeats` measures for how long.
"""

from __future__ import annotations

from dataclasses import dataclass

PA_PER_HPA = 100.0


def pressure_from_depth(
    depth_m: float, surface_hpa: float, rho_kg_m3: float, gravity_m_s2: float
) -> float:
    return surface_hpa + rho_kg_m3 * gravity_m_s2 * depth_m / PA_PER_HPA


def depth_from_pressure(
    press_abs_hpa: float, surface_hpa: float, rho_kg_m3: float, gravity_m_s2: float
) -> float:
    return (press_abs_hpa - surface_hpa) * PA_PER_HPA / (rho_kg_m3 * gravity_m_s2)


@dataclass(frozen=True)
class Repeats:
    """How long one sensor's reading has repeated exactly while its timestamp advanced."""

    value: tuple[float, ...] | None = None
    since_ms: int | None = None
    """Board time of the first of the identical readings."""
    last_ms: int | None = None

    def observe(self, value: tuple[float, ...], t_ms: int) -> Repeats:
        if t_ms == self.last_ms:
            return self  # the same reading seen again, not a new one
        if value != self.value or self.since_ms is None:
            return Repeats(value, t_ms, t_ms)
        return Repeats(value, self.since_ms, t_ms)

    def stuck(self, name: str, t_ms: int, timeout_s: float) -> str | None:
        """Why ``name`` counts as stuck at ``t_ms``, or None."""
        if self.since_ms is None or self.last_ms is None or self.last_ms == self.since_ms:
            return None
        held_s = (t_ms - self.since_ms) / 1000.0
        if held_s < timeout_s:
            return None
        return f"{name} reading frozen for {held_s:.1f} s"
