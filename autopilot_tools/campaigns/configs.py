"""A point's knobs applied to the vehicle config: the config the controller is designed on, the
config the SITL vehicle flies, and the tuning or PID gains it flies with."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace

from autopilot.config import VehicleConfig
from autopilot.config.control import Tuning
from autopilot_tools.campaigns.schema import (
    DRAG_AWARE_KNOBS,
    Scenario,
)
from autopilot_tools.pid import PidGains, PidParams


def design_config(
    config: VehicleConfig, knobs: Mapping[str, float], time_limit_s: float
) -> VehicleConfig:
    """The config the controller is designed on: the vehicle config with the limit knobs."""
    lim = config.limits
    if "u_min_n" in knobs:
        lim = replace(lim, u_min_n=(knobs["u_min_n"],) * 2)
    if "u_max_n" in knobs:
        lim = replace(lim, u_max_n=(knobs["u_max_n"],) * 2)
    if "du_max_n" in knobs:
        lim = replace(lim, du_min_n=(-knobs["du_max_n"],) * 2, du_max_n=(knobs["du_max_n"],) * 2)
    solver = replace(config.controller.solver, time_limit_s=time_limit_s)
    return replace(config, limits=lim, controller=replace(config.controller, solver=solver))


def plant_config(
    design: VehicleConfig, knobs: Mapping[str, float], scenario: Scenario
) -> VehicleConfig:
    """The config the SITL vehicle flies: the design config with the scenario knobs and steps."""
    v, sim = design.vehicle, design.simulator
    sensors = sim.sensors
    if "noise_scale" in knobs:
        scale = knobs["noise_scale"]
        sensors = replace(
            sensors,
            depth_noise_m=sensors.depth_noise_m * scale,
            pitch_noise_rad=sensors.pitch_noise_rad * scale,
            pitch_rate_noise_rad_s=sensors.pitch_rate_noise_rad_s * scale,
        )
    if "seed" in knobs:
        sensors = replace(sensors, seed=int(knobs["seed"]))
    if "depth_noise_m" in knobs:
        sensors = replace(sensors, depth_noise_m=knobs["depth_noise_m"])
    if "pitch_noise_rad" in knobs:
        sensors = replace(sensors, pitch_noise_rad=knobs["pitch_noise_rad"])
    v = replace(
        v,
        mass_heave_kg=v.mass_heave_kg * knobs.get("mass_scale", 1.0),
        inertia_pitch_kg_m2=v.inertia_pitch_kg_m2 * knobs.get("inertia_scale", 1.0),
        c_dw=v.c_dw * knobs.get("drag_scale", 1.0),
        c_dq=v.c_dq * knobs.get("drag_scale", 1.0),
        z_g_m=knobs.get("z_g_m", v.z_g_m),
        buoyancy_surplus_n=knobs.get("buoyancy_surplus_n", v.buoyancy_surplus_n),
    )
    steps = tuple(sorted((*sim.buoyancy_steps, *scenario.buoyancy_steps), key=lambda s: s.time_s))
    sizes = replace(sim.faults, **scenario.fault_sizes)
    sim = replace(sim, sensors=sensors, buoyancy_steps=steps, faults=sizes)
    return replace(design, vehicle=v, simulator=sim)


def tuning_with(config: VehicleConfig, name: str, knobs: Mapping[str, float]) -> Tuning:
    base = config.controller.tunings[name]
    weights = (
        knobs.get("w_depth", base.output_weights[0]),
        knobs.get("w_pitch", base.output_weights[1]),
    )
    drag_aware = base.drag_aware
    if drag_aware is not None:
        changes: dict[str, float | int] = {
            field: knobs[knob] for knob, field in DRAG_AWARE_KNOBS.items() if knob in knobs
        }
        if "iterations" in changes:
            changes["iterations"] = int(changes["iterations"])
        drag_aware = replace(drag_aware, **changes)  # type: ignore[arg-type]
    return Tuning(
        np=int(knobs.get("np", base.np)),
        nc=int(knobs.get("nc", base.nc)),
        r_w=knobs.get("r_w", base.r_w),
        r_o=knobs.get("r_o", base.r_o),
        output_weights=weights,
        formulation=base.formulation,
        drag_aware=drag_aware,
    )


def pid_with(config: VehicleConfig, knobs: Mapping[str, float]) -> PidParams:
    def gains(loop: str, zone: str) -> PidGains:
        return PidGains(knobs[f"kp_{loop}"], knobs[f"ki_{loop}"], knobs[f"kd_{loop}"], knobs[zone])

    return PidParams(
        gains("depth", "zone_depth_m"),
        gains("pitch", "zone_pitch_rad"),
        knobs["d_filter_s"],
        config.vehicle.buoyancy_surplus_n,
    )
