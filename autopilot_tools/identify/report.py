"""From fitted parameters to config values with 95 % intervals, and the printed report.

The fit's parameters act on the motion (½ρV^(2/3)C_Dw, z_g·W …); the config holds C_Dw, z_g …
(autopilot/config/). The conversions are by constants of the config (ρ, V^(2/3), W, K_T), so
each interval scales with its value. The design model's linear damping k_z, k_q (eq. (4)) is
the linear drag closest, in least squares over the heave (pitch) rates the fitted model flew
in the logs, to the fitted quadratic drag: k = C_D · Σ|w|³ / Σw² (a statistical
linearisation — the paper's "compromise between low and high speed operation").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from autopilot.config import VehicleConfig
from autopilot.config.vehicle import ThrusterParams, VehicleParams
from autopilot_tools.identify.model import fitted_vehicle
from autopilot_tools.identify.results import Z95, FitResult

POORLY_IDENTIFIED = 0.5
"""A 95 % half-width beyond this fraction of the value: the logs hardly excite it."""
SCALE_PARAMETERS = frozenset(
    {
        "mass_heave_kg",
        "heave_drag_n_s2_m2",
        "inertia_pitch_kg_m2",
        "restoring_n_m",
        "pitch_drag_n_m_s2",
        "thrust_factor",
    }
)
"""Positive by nature, so a half-width can be read against the value (not B − W, the offset)."""


@dataclass(frozen=True)
class Derived:
    """One config value: the fitted estimate (or the base config's, ``fitted`` False)."""

    key: str
    unit: str
    value: float
    std: float
    fitted: bool
    base: float
    note: str = ""

    @property
    def low(self) -> float:
        return self.value - Z95 * self.std

    @property
    def high(self) -> float:
        return self.value + Z95 * self.std


def linearisation_ratio(rates: np.ndarray) -> float:
    """Σ|x|³/Σx²: the slope of the least-squares line through |x|x over the rates x."""
    square = float(np.sum(rates * rates))
    return float(np.sum(np.abs(rates) ** 3)) / square if square > 0 else 0.0


def config_values(
    result: FitResult, base: VehicleConfig, keep_design_damping: bool = False
) -> tuple[VehicleParams, ThrusterParams, dict[str, Derived]]:
    """The fitted vehicle and thrusters sections, and every value with its interval.

    ``keep_design_damping`` leaves k_z and k_q (the MPC's design model) at the base config's
    values: they are a design choice as much as a property of the vehicle (section 2)."""
    v, est = base.vehicle, result.estimates
    area = 0.5 * v.rho_kg_m3 * v.ref_area_m2
    vehicle = fitted_vehicle(v, result.parameters)
    rows = result.segments.rows[..., 0]
    heave_ratio = linearisation_ratio(result.states[..., 1][rows])
    pitch_ratio = linearisation_ratio(result.states[..., 3][rows])
    factor = est["thrust_factor"]
    out: dict[str, Derived] = {}

    def put(key: str, unit: str, name: str, scale: float, was: float, note: str = "") -> None:
        e = est[name]
        if e.fitted and name in SCALE_PARAMETERS and Z95 * e.std > POORLY_IDENTIFIED * e.value:
            poor = f"poorly identified by these logs (±{100 * Z95 * e.std / e.value:.0f} %)"
            note = f"{note}; {poor}" if note else poor
        out[key] = Derived(key, unit, e.value * scale, e.std * scale, e.fitted, was, note)

    put("vehicle.mass_heave_kg", "kg", "mass_heave_kg", 1.0, v.mass_heave_kg)
    put("vehicle.buoyancy_surplus_n", "N", "buoyancy_surplus_n", 1.0, v.buoyancy_surplus_n)
    put("vehicle.c_dw", "", "heave_drag_n_s2_m2", 1.0 / area, v.c_dw)
    put(
        "vehicle.k_z",
        "",
        "heave_drag_n_s2_m2",
        heave_ratio / area,
        v.k_z,
        f"C_Dw x {heave_ratio:.3g} m/s, C_Dw|w|w linearised over the heave rates flown",
    )
    put("vehicle.inertia_pitch_kg_m2", "kg m²", "inertia_pitch_kg_m2", 1.0, v.inertia_pitch_kg_m2)
    put("vehicle.z_g_m", "m", "restoring_n_m", 1.0 / v.weight_n, v.z_g_m, "z_g W / the config's W")
    put("vehicle.c_dq", "", "pitch_drag_n_m_s2", 1.0 / area, v.c_dq)
    put(
        "vehicle.k_q",
        "",
        "pitch_drag_n_m_s2",
        pitch_ratio / area,
        v.k_q,
        f"C_Dq x {pitch_ratio:.3g} rad/s, C_Dq|q|q linearised over the pitch rates flown",
    )
    if keep_design_damping:
        for key, was in (("vehicle.k_z", v.k_z), ("vehicle.k_q", v.k_q)):
            fitted = out[key]
            note = f"kept (--keep-design-damping); the fit gives {fitted.value:.4g}"
            out[key] = Derived(key, "", was, math.nan, False, was, note)
    if factor.fitted:
        put("thrusters.k_t", "", "thrust_factor", base.thrusters.k_t, base.thrusters.k_t)
    else:
        out["thrusters.k_t"] = Derived(
            "thrusters.k_t",
            "",
            base.thrusters.k_t,
            math.nan,
            False,
            base.thrusters.k_t,
            "not fitted: the logs hold no known force (docs/identification.md)",
        )
    vehicle = replace(vehicle, k_z=out["vehicle.k_z"].value, k_q=out["vehicle.k_q"].value)
    thrusters = replace(base.thrusters, k_t=out["thrusters.k_t"].value)
    return vehicle, thrusters, out


def physical_table(result: FitResult) -> list[str]:
    """The fitted parameters as they act on the motion, with intervals."""
    lines = [f"{'parameter':22} {'estimate':>12} {'95 % interval':>27}  unit"]
    for e in result.estimates.values():
        if not e.fitted:
            lines.append(f"{e.name:22} {e.value:12.5g} {'(held)':>27}  {e.unit}")
            continue
        bound = "  at a bound: interval not valid" if e.at_bound else ""
        if not bound and e.name in SCALE_PARAMETERS and Z95 * e.std > POORLY_IDENTIFIED * e.value:
            bound = "  poorly identified: the logs hardly excite it"
        lines.append(
            f"{e.name:22} {e.value:12.5g}   [{e.low:11.5g}, {e.high:11.5g}]  {e.unit}{bound}"
        )
    return lines


def config_table(derived: dict[str, Derived]) -> list[str]:
    lines = [f"{'config key':28} {'fitted':>10} {'95 % interval':>25} {'config':>10} {'change':>8}"]
    for d in derived.values():
        change = (d.value - d.base) / d.base * 100.0 if d.base else math.nan
        interval = f"[{d.low:.4g}, {d.high:.4g}]" if d.fitted else "(not fitted)"
        lines.append(f"{d.key:28} {d.value:10.4g} {interval:>25} {d.base:10.4g} {change:7.1f}%")
    return lines


def residual_table(result: FitResult) -> list[str]:
    lines = [f"{'channel':18} {'samples':>8} {'residual RMS':>13} {'noise floor':>12} {'lag-1':>7}"]
    for c in result.channels:
        lines.append(
            f"{c.name:18} {c.samples:8d} {c.residual_rms:13.4g} {c.noise_floor:12.4g} {c.lag1:7.3f}"
        )
    return lines


def summary(result: FitResult) -> list[str]:
    s = result.segments
    seconds = float(np.sum(s.length - 1) * s.dt_s)
    return [
        f"{s.count} segments, {seconds:.0f} s of {len(result.runs)} runs; "
        f"fit {result.seconds:.1f} s; {result.message}",
        *(f"left out {name}: {why}" for name, why in result.excluded.items()),
    ]
