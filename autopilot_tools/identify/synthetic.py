"""Logged runs of vehicles whose parameters are known, for testing system identification.

A *true* vehicle (the shipped config with some parameters scaled) flies, in-process and
deterministically, under the control sample designed on the *shipped* config (the autopilot
believes the shipped values; the water knows better) either the paper's tank test or the
shipped identification mission (``configs/missions/identify.yaml``: MAV_CMD_NAV_IDENTIFY,
:mod:`autopilot.core.vehicle.excitation`); or a synthetic excitation run, for the study of what
excitation the fit needs: from rest at a hold depth, random binary steps on the sum and on the
difference of the two thrusts around hover, with a slow depth hold (PI on measured depth)
keeping the vehicle in a band, every command inside the limits (17)–(18). Commands are converted
to rpm by the shipped config's eq. (3), as the autopilot would; the sensors are the SITL's (1 cm
depth noise).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from autopilot.config import VehicleConfig
from autopilot.config.vehicle import VehicleParams
from autopilot.core.control.thrusters import ThrustMap
from autopilot.core.vehicle.sensing import depth_from_pressure
from autopilot.mavlink.mission_items import setpoints
from autopilot.runlog import Sample
from autopilot_tools.analysis.metrics import run_metrics
from autopilot_tools.ground.missionfile.yamlfile import load_yaml_mission
from autopilot_tools.identify.fit import fit
from autopilot_tools.identify.fragment import yaml_number
from autopilot_tools.identify.logs import Run
from autopilot_tools.identify.report import config_values
from sitl.closed_loop import RunOutcome, closed_loop
from sitl.sensors import Sensors
from sitl.vehicle import BodyCoefficients, Command, Delphin2
from tests.support import ROOT

TANK_TEST = ROOT / "configs" / "missions" / "tank_test.yaml"
IDENTIFY = ROOT / "configs" / "missions" / "identify.yaml"


def true_vehicle(config: VehicleConfig, factors: Mapping[str, float]) -> VehicleConfig:
    """The config with ``vehicle.NAME`` (or ``thrusters.k_t``) multiplied by each factor."""
    vehicle, thrusters = config.vehicle, config.thrusters
    for name, factor in factors.items():
        if name == "k_t":
            thrusters = replace(thrusters, k_t=thrusters.k_t * factor)
        else:
            vehicle = replace(vehicle, **{name: getattr(vehicle, name) * factor})
    return replace(config, vehicle=vehicle, thrusters=thrusters)


def with_seed(config: VehicleConfig, seed: int) -> VehicleConfig:
    sim = config.simulator
    return replace(config, simulator=replace(sim, sensors=replace(sim.sensors, seed=seed)))


def tank_test(true: VehicleConfig, believed: VehicleConfig) -> list[Sample]:
    """The paper's tank test: the MPC designed on ``believed`` flies the vehicle ``true``."""
    return fly(TANK_TEST, true, believed)


def identify_mission(true: VehicleConfig, believed: VehicleConfig) -> list[Sample]:
    """The shipped identification mission, flown by the control sample designed on ``believed``."""
    return fly(IDENTIFY, true, believed)


def fly(path: Path, true: VehicleConfig, believed: VehicleConfig) -> list[Sample]:
    """The mission file ``path`` flown to completion; anything else is an AssertionError."""
    # A model 20-40 % off can overshoot and climb back slowly on the thrust floor; the
    # disturbance failsafe would call that a disturbance it cannot hold and surface. On an
    # identification flight in a tank the operator raises its timeout (FS_SAT_TOUT).
    patient = replace(believed, failsafe=replace(believed.failsafe, saturation_timeout_s=600.0))
    outcome: list[RunOutcome] = []
    mission = load_yaml_mission(path)
    samples = list(closed_loop(true, mission, outcome=outcome, design=patient))
    if not outcome[0].complete:
        raise AssertionError(f"{path.name} did not complete: {outcome[0]}")
    return samples


@dataclass(frozen=True)
class Excitation:
    """Random binary steps around hover on the thrust sum and difference, in a depth band."""

    duration_s: float = 240.0
    hold_depth_m: float = 2.0
    band_m: float = 0.6
    sum_amplitude_n: float = 1.2
    sum_clock_s: float = 5.0
    difference_amplitude_n: float = 1.0
    difference_clock_s: float = 7.0
    seed: int = 7
    kp_n_per_m: float = 3.0
    ki_n_per_m_s: float = 0.2
    kd_n_s_per_m: float = 15.0


def excitation(true: VehicleConfig, believed: VehicleConfig, plan: Excitation) -> list[Sample]:
    """The excitation run, starting at rest at the hold depth (see the module docstring)."""
    sim = replace(true.simulator, initial_depth_m=plan.hold_depth_m)
    vehicle = Delphin2(true.vehicle, true.thrusters, sim)
    sensors = Sensors(sim.sensors, true.vehicle.rho_kg_m3)
    thrust_map = ThrustMap.from_config(believed.thrusters, believed.vehicle.rho_kg_m3)
    limits = believed.limits
    h = believed.controller.sample_time_s
    rng = np.random.default_rng(plan.seed)
    steps = round(plan.duration_s / h)
    sum_bits = _bits(rng, steps, round(plan.sum_clock_s / h))
    difference_bits = _bits(rng, steps, round(plan.difference_clock_s / h))
    state = vehicle.initial_state()
    lever = believed.vehicle
    # Hover as the autopilot believes it: B − W shared so that the thrust moments cancel.
    trim = believed.vehicle.buoyancy_surplus_n
    integral, velocity, last_depth = 0.0, 0.0, plan.hold_depth_m
    u_prev = np.zeros(2)
    samples = []
    for k in range(steps):
        reading = sensors.read(state)
        depth = depth_from_pressure(
            reading.press_abs_hpa,
            sim.sensors.surface_pressure_hpa,
            true.vehicle.rho_kg_m3,
            sim.sensors.gravity_m_s2,
        )
        velocity += 0.1 * ((depth - last_depth) / h - velocity)
        last_depth = depth
        error = plan.hold_depth_m - depth
        integral += error * h
        total = trim + plan.kp_n_per_m * error + plan.ki_n_per_m_s * integral
        total -= plan.kd_n_s_per_m * velocity
        push = sum_bits[k]
        if abs(error) > plan.band_m / 2:  # outside the band: the excitation pushes back
            push = math.copysign(1.0, error)
        total += push * plan.sum_amplitude_n
        difference = difference_bits[k] * plan.difference_amplitude_n
        # Split so that x_f T_f + x_r T_r = −(x_f − x_r) · difference / 2 (nose-up for > 0).
        front = (-lever.x_rear_m * total - (lever.x_front_m - lever.x_rear_m) * difference / 2) / (
            lever.x_front_m - lever.x_rear_m
        )
        rear = total - front
        u = np.clip(np.array([front, rear]), limits.u_min_n, limits.u_max_n)
        du = np.clip(u - u_prev, limits.du_min_n, limits.du_max_n)
        u = np.clip(u_prev + du, limits.u_min_n, limits.u_max_n)
        rpm = thrust_map.actuate((float(u[0]), float(u[1]))).rpm
        samples.append(
            Sample(
                t_s=k * h,
                depth_m=float(depth),
                pitch_rad=float(reading.pitch_rad),
                depth_ref_m=plan.hold_depth_m,
                pitch_ref_rad=0.0,
                u_front_n=float(u[0]),
                u_rear_n=float(u[1]),
                du_front_n=float(u[0] - u_prev[0]),
                du_rear_n=float(u[1] - u_prev[1]),
                rpm_front=float(rpm[0]),
                rpm_rear=float(rpm[1]),
                solve_us=math.nan,
                solver_status="excitation",
                mission_seq=0,
                true_depth_m=state.body.depth_m,
                true_pitch_rad=state.body.pitch_rad,
                buoyancy_surplus_n=state.buoyancy_surplus_n,
                tuning="excitation",
            )
        )
        u_prev = u
        state = vehicle.step(state, Command((float(rpm[0]), float(rpm[1])), k * h), h)
    return samples


def _bits(rng: np.random.Generator, steps: int, clock: int) -> np.ndarray:
    """±1 held for ``clock`` samples, switching at random (a random binary sequence)."""
    levels = rng.choice((-1.0, 1.0), size=steps // clock + 1)
    return np.repeat(levels, clock)[:steps]


def write_vehicle_config(base_text: str, vehicle: VehicleParams, path: Path) -> Path:
    """The base config's text with the vehicle section's values replaced by ``vehicle``'s."""
    lines = base_text.splitlines(keepends=True)
    section = ""
    for i, line in enumerate(lines):
        top = re.match(r"^(\w+):", line)
        if top:
            section = top.group(1)
            continue
        key = re.match(r"^(  (\w+):\s*)([^#\s]+)(.*)$", line, re.DOTALL)
        if section == "vehicle" and key and hasattr(vehicle, key.group(2)):
            value = yaml_number(getattr(vehicle, key.group(2)))
            lines[i] = f"{key.group(1)}{value}{key.group(4)}"
    path.write_text("".join(lines), encoding="utf-8")
    return path


def as_run(name: str, samples: list[Sample]) -> Run:
    def column(attr: str) -> np.ndarray:
        return np.array([getattr(s, attr) for s in samples], dtype=float)

    return Run(
        name=name,
        t_s=column("t_s"),
        depth_m=column("depth_m"),
        pitch_rad=column("pitch_rad"),
        pitch_rate_rad_s=np.full(len(samples), np.nan),
        command_rpm=np.column_stack([column("rpm_front"), column("rpm_rear")]),
        measured_rpm=None,
    )


def designs(config: VehicleConfig, true: VehicleConfig, seed: int) -> dict[str, VehicleConfig]:
    """The configs a controller can be designed on for ``true``: the shipped one, the fitted one
    (from the tank test and the identify mission, as the tests fly them), the fitted one with the
    shipped linear damping k_z, k_q, and the truth itself."""
    runs = [
        as_run("tank", tank_test(with_seed(true, 1000 * seed), config)),
        as_run("identify", identify_mission(with_seed(true, 1000 * seed + 1), config)),
    ]
    result = fit(runs, config)
    out = {"shipped": config}
    for keep, label in ((False, "fitted"), (True, "fitted, shipped k_z k_q")):
        vehicle, thrusters, _ = config_values(result, config, keep)
        out[label] = replace(config, vehicle=vehicle, thrusters=thrusters)
    out["truth"] = replace(true, controller=config.controller)
    return out


def tank_metrics(true: VehicleConfig, design: VehicleConfig, seed: int) -> dict[str, float]:
    """The tank test flown on ``true`` by the control sample designed on ``design``, with the
    shipped failsafes: its metrics (autopilot_tools/analysis/metrics.py) and its failsafe."""
    mission = load_yaml_mission(TANK_TEST)
    outcome: list[RunOutcome] = []
    rows = list(closed_loop(with_seed(true, seed), mission, outcome=outcome, design=design))
    o = outcome[0]
    row = run_metrics(rows, setpoints(mission), design.limits, (), o.complete, o.failsafe)
    return row | {"failsafe": 0.0 if o.failsafe is None else 1.0}


VEHICLES = {
    # name: (factors on the shipped config, noise seed)
    "heavier-stiffer-less-drag": (
        {
            "mass_heave_kg": 1.3,
            "inertia_pitch_kg_m2": 0.7,
            "buoyancy_surplus_n": 1.3,
            "c_dw": 0.7,
            "z_g_m": 1.35,
            "c_dq": 1.4,
        },
        3,
    ),
    "lighter-softer-more-drag": (
        {
            "mass_heave_kg": 0.7,
            "inertia_pitch_kg_m2": 1.35,
            "buoyancy_surplus_n": 0.7,
            "c_dw": 1.4,
            "z_g_m": 0.7,
            "c_dq": 0.6,
        },
        7,
    ),
    "heavier-inertia-lower-cg": (
        {
            "mass_heave_kg": 1.2,
            "inertia_pitch_kg_m2": 1.25,
            "buoyancy_surplus_n": 0.75,
            "c_dw": 1.25,
            "z_g_m": 0.8,
            "c_dq": 0.75,
        },
        5,
    ),
}


def truth(true: VehicleConfig) -> dict[str, float]:
    c = BodyCoefficients.of(true.vehicle)
    return {
        "mass_heave_kg": c.mass_heave_kg,
        "inertia_pitch_kg_m2": c.inertia_pitch_kg_m2,
        "buoyancy_surplus_n": true.vehicle.buoyancy_surplus_n,
        "heave_drag_n_s2_m2": c.heave_drag_n_s2_m2,
        "restoring_n_m": c.restoring_n_m,
    }
