"""The surface reference of the depth measurement, and how it survives a restart (pure).

Depth is hydrostatic, z = (p − p_surface)/(ρ g) (:mod:`autopilot.core.vehicle.sensing`), so every
depth the autopilot measures — and the depth failsafe — rests on p_surface. Where it comes from:

1. ``service.surface_pressure_hpa`` in the config, if set: used as it is, never calibrated.
2. Otherwise it is calibrated from the mean of ``calibration_samples`` readings, but only when
   the readings are steady (their least-squares drift across the window is within
   ``steady_within_m`` of water: a vehicle still rising to the surface is not there yet)
   and their mean is a plausible air pressure (``service.atmospheric_hpa``, a range wide enough
   for weather and the altitude of the water): a vehicle that starts under water reads ρ g z
   more than the air (about 98 hPa per metre) and is not calibrated there.
3. Each accepted calibration is persisted in the state directory (the service writes it off
   the control path). After a restart, the stored value is used when the fresh mean is more
   than ``recalibrate_within_m`` of water deeper than it — the service was restarted under
   water (a crash, the systemd watchdog) — and the depth carries on from the stored surface.
   Within that margin (or shallower, the weather having fallen) the vehicle is at the surface
   and is calibrated afresh, which follows the weather between dives.
4. With no stored value and a pressure that is not atmospheric, nothing is calibrated: the
   service reports it, stays un-armable with the thrusters stopped (the positively buoyant
   vehicle rises), and calibrates once the readings are atmospheric.

The window of readings slides, so calibration waits for the last ``calibration_samples``
readings to qualify.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from autopilot.core.vehicle.events import Event, Say, Severity, SurfaceCalibrated
from autopilot.core.vehicle.sensing import PA_PER_HPA


@dataclass(frozen=True)
class SurfaceSettings:
    """The config's part in it (``service``), and the constants of the hydrostatic relation."""

    configured_hpa: float | None
    samples: int
    atmospheric_hpa: tuple[float, float]
    recalibrate_within_m: float
    steady_within_m: float
    rho_kg_m3: float
    gravity_m_s2: float

    def hpa_per_m(self) -> float:
        return self.rho_kg_m3 * self.gravity_m_s2 / PA_PER_HPA


@dataclass(frozen=True)
class SurfaceRef:
    """The surface pressure in force (None until known), where it came from, and the window."""

    hpa: float | None = None
    source: str = "none"
    """``config``, ``calibrated``, ``stored`` (from before a restart) or ``none``."""
    stored_hpa: float | None = None
    """The calibration persisted by a previous run, if any."""
    window: tuple[float, ...] = ()
    refused: bool = False
    """A refusal to calibrate has been announced (so it is said once, not every sample)."""


def initial(settings: SurfaceSettings, stored_hpa: float | None) -> SurfaceRef:
    """Where a run starts: the configured value, or nothing yet (with the stored one in hand)."""
    if settings.configured_hpa is not None:
        return SurfaceRef(settings.configured_hpa, "config", stored_hpa)
    return SurfaceRef(stored_hpa=stored_hpa)


def observe(
    settings: SurfaceSettings, ref: SurfaceRef, press_hpa: float
) -> tuple[SurfaceRef, tuple[Event, ...]]:
    """One pressure reading while the surface is not known yet; see the module docstring."""
    if ref.hpa is not None:
        return ref, ()
    if not (math.isfinite(press_hpa) and press_hpa > 0.0):
        return ref, ()
    window = (*ref.window, press_hpa)[-settings.samples :]
    if len(window) < settings.samples:
        return replace(ref, window=window), ()
    mean = sum(window) / len(window)
    per_m = settings.hpa_per_m()
    stored = ref.stored_hpa
    if stored is not None and mean > stored + settings.recalibrate_within_m * per_m:
        depth = (mean - stored) / per_m
        text = (
            f"restarted under water: {mean:.1f} hPa is {depth:.2f} m below the stored surface "
            f"{stored:.2f} hPa; depth is measured from the stored surface"
        )
        return SurfaceRef(stored, "stored", stored), (Say(Severity.WARNING, text),)
    if drift_hpa(window) > settings.steady_within_m * per_m:
        return replace(ref, window=window), ()  # still moving: wait for the vehicle to settle
    low, high = settings.atmospheric_hpa
    if low <= mean <= high:
        text = f"surface pressure {mean:.2f} hPa"
        return SurfaceRef(mean, "calibrated", stored), (
            Say(Severity.INFO, text),
            SurfaceCalibrated(mean),
        )
    if ref.refused:
        return replace(ref, window=window), ()
    text = (
        f"not calibrating: {mean:.1f} hPa is not air pressure ({low:g}..{high:g} hPa) and no "
        "surface is stored; surface the vehicle or set service.surface_pressure_hpa"
    )
    return replace(ref, window=window, refused=True), (Say(Severity.CRITICAL, text),)


def drift_hpa(window: tuple[float, ...]) -> float:
    """How much the readings' least-squares line changes across the window, in hPa."""
    n = len(window)
    if n < 2:
        return 0.0
    middle = (n - 1) / 2.0
    mean = sum(window) / n
    spread = sum((i - middle) ** 2 for i in range(n))
    slope = sum((i - middle) * (p - mean) for i, p in enumerate(window)) / spread
    return abs(slope) * (n - 1)
