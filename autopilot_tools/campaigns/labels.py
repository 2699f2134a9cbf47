"""How a run is named and what its row records of its knobs: a setting's short label, and the
knobs as resolved."""

from __future__ import annotations

from collections.abc import Mapping

from autopilot.config import VehicleConfig
from autopilot.config.control import Tuning
from autopilot.core.control.disturbance import DisturbanceParams
from autopilot_tools.campaigns.schema import (
    DRAG_AWARE_KNOBS,
    PID_REQUIRED,
)
from autopilot_tools.pid import PidParams


def knob_text(value: float | str) -> str:
    return value if isinstance(value, str) else f"{value:.4g}"


PID_LABEL_KNOBS = (
    ("z", ("kp_depth", "ki_depth", "kd_depth", "zone_depth_m")),
    ("θ", ("kp_pitch", "ki_pitch", "kd_pitch", "zone_pitch_rad")),
    ("τ_d", ("d_filter_s",)),
)


def setting_label(tuning_name: str | None, knobs: Mapping[str, float]) -> str:
    """A short name for a setting: the tuning and its changed knobs, or the PID's gains."""
    if tuning_name is not None:
        return " ".join([tuning_name] + [f"{k}={knob_text(v)}" for k, v in knobs.items()])
    parts = ["PID"]
    for name, loop in PID_LABEL_KNOBS:
        parts.append(f"{name}=" + "/".join(knob_text(knobs[k]) for k in loop))
    parts += [f"{k}={knob_text(v)}" for k, v in knobs.items() if k not in PID_REQUIRED]
    return " ".join(parts)


def resolved_knobs(
    tuning_name: str | None,
    tuning: Tuning | None,
    pid: PidParams | None,
    dob: DisturbanceParams | None,
    plant: VehicleConfig,
    point: Mapping[str, float],
) -> tuple[tuple[str, float | str], ...]:
    """Every knob as the run flies it, for the results file (also those left at the config's)."""
    knobs: dict[str, float | str] = {"tuning": tuning_name or ""}
    if tuning is not None:
        knobs["formulation"] = tuning.formulation
        knobs |= {"np": tuning.np, "nc": tuning.nc, "r_w": tuning.r_w, "r_o": tuning.r_o}
        knobs |= {"w_depth": tuning.output_weights[0], "w_pitch": tuning.output_weights[1]}
        knobs["dob_force_noise_n"] = dob.force_noise_n if dob is not None else 0.0
        if tuning.drag_aware is not None:
            for knob, field in DRAG_AWARE_KNOBS.items():
                knobs[knob] = getattr(tuning.drag_aware, field)
    if pid is not None:
        knobs |= {k: point[k] for k in PID_REQUIRED}
    lim, sensors = plant.limits, plant.simulator.sensors
    knobs |= {"u_min_n": lim.u_min_n[0], "u_max_n": lim.u_max_n[0], "du_max_n": lim.du_max_n[0]}
    knobs |= {"seed": sensors.seed, "depth_noise_m": sensors.depth_noise_m}
    knobs["pitch_noise_rad"] = sensors.pitch_noise_rad
    for name in ("noise_scale", "mass_scale", "inertia_scale", "drag_scale"):
        knobs[name] = point.get(name, 1.0)
    knobs |= {"z_g_m": plant.vehicle.z_g_m, "buoyancy_surplus_n": plant.vehicle.buoyancy_surplus_n}
    return tuple(knobs.items())
