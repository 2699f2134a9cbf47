"""Campaign files: the YAML schema, its checks, and the expansion into runs keyed by a hash.

A campaign names a vehicle config, scenarios (a mission and its buoyancy steps) and studies.
A study flies one controller kind (``mpc`` or ``pid``) over the cross product of its scenarios,
its named tunings (MPC), its ``grid`` of knob values, and — if given — ``count`` random points
drawn from its ``random`` ranges with a fixed seed. Knobs are the names in :data:`KNOBS`; the
tables in ``docs/campaigns.md`` say what each does. Paths are relative to the campaign file.

Every run is resolved here, in the parent process, into a :class:`RunSpec`: the config the
controller is designed on (the vehicle config, with the tuning and limit knobs) and the config
the SITL vehicle flies (the same, plus noise, seed, mismatch and buoyancy steps). Its ``key`` is
a hash of everything that decides the run's outcome — both configs, controller settings, mission,
duration and the source of the modules that fly and measure it
(:func:`sitl.runner.code_digest`) — and of nothing else, so a renamed study or a reordered grid
reuses finished runs, and an edited config or controller does not.

A bad file raises :class:`autopilot.errors.ConfigError` naming the file, line, key and reason.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from autopilot.config import BuoyancyStep, Tuning, VehicleConfig, load_config
from autopilot.core.disturbance import DisturbanceParams
from autopilot.core.mission import MAV_MISSION_ACCEPTED, MissionItem, check_mission
from autopilot.core.pid import PidGains, PidParams
from autopilot.errors import ConfigError
from autopilot.missionfile import load_yaml_mission
from autopilot.typedyaml import Invalid, dump_dataclass, load_yaml_dataclass

CONTROLLERS = ("mpc", "pid")
KEY_HEX_DIGITS = 16


@dataclass(frozen=True)
class Knob:
    """One thing a study can vary: its kind, who it applies to, and its range."""

    integer: bool
    applies: str
    """``mpc``, ``pid`` or ``any``."""
    low: float
    low_open: bool
    doc: str


_POS, _NONNEG = (0.0, True), (0.0, False)


def _k(integer: bool, applies: str, bound: tuple[float, bool], doc: str) -> Knob:
    return Knob(integer, applies, bound[0], bound[1], doc)


KNOBS: dict[str, Knob] = {
    # MPC tuning, on top of the study's named tuning (Table 2).
    "np": _k(True, "mpc", (1.0, False), "prediction horizon N_p"),
    "nc": _k(True, "mpc", (1.0, False), "control horizon N_c"),
    "r_w": _k(False, "mpc", _POS, "move weight r_w of (14)"),
    "r_o": _k(False, "mpc", _POS, "observer weight r_o of (19)"),
    "w_depth": _k(False, "mpc", _POS, "output weight on depth in (14)"),
    "w_pitch": _k(False, "mpc", _POS, "output weight on pitch in (14)"),
    "dob_force_noise_n": _k(
        False, "mpc", _NONNEG, "disturbance feedforward: force random walk per sample; 0 = off"
    ),
    # The PID baseline: every one is required in a pid study.
    "kp_depth": _k(False, "pid", _NONNEG, "depth P gain, N/m"),
    "ki_depth": _k(False, "pid", _NONNEG, "depth I gain, N/(m·s)"),
    "kd_depth": _k(False, "pid", _NONNEG, "depth D gain, N·s/m"),
    "zone_depth_m": _k(False, "pid", _POS, "depth integrator runs while |error| ≤ this"),
    "kp_pitch": _k(False, "pid", _NONNEG, "pitch P gain, N·m/rad"),
    "ki_pitch": _k(False, "pid", _NONNEG, "pitch I gain, N·m/(rad·s)"),
    "kd_pitch": _k(False, "pid", _NONNEG, "pitch D gain, N·m·s/rad"),
    "zone_pitch_rad": _k(False, "pid", _POS, "pitch integrator runs while |error| ≤ this"),
    "d_filter_s": _k(False, "pid", _POS, "derivative filter time constant"),
    # Limits (17)–(18), the same on both thrusters, for the controller and for the counts.
    "u_min_n": _k(False, "any", (-math.inf, False), "amplitude limit (17), below"),
    "u_max_n": _k(False, "any", _POS, "amplitude limit (17), above"),
    "du_max_n": _k(False, "any", _POS, "rate limit (18), ± per sample"),
    # Scenario: what the SITL vehicle and its sensors are; the controller keeps the nominal.
    "seed": _k(True, "any", _NONNEG, "sensor noise seed"),
    "depth_noise_m": _k(False, "any", _NONNEG, "depth noise standard deviation"),
    "pitch_noise_rad": _k(False, "any", _NONNEG, "pitch noise standard deviation"),
    "mass_scale": _k(False, "any", _POS, "true m_z over the design value"),
    "inertia_scale": _k(False, "any", _POS, "true I_y over the design value"),
    "drag_scale": _k(False, "any", _POS, "true C_Dw and C_Dq over the assumed values"),
    "z_g_m": _k(False, "any", _POS, "true CG offset below the centre of buoyancy"),
    "buoyancy_surplus_n": _k(False, "any", (-math.inf, False), "true B − W at the start"),
}
PID_REQUIRED = tuple(name for name, knob in KNOBS.items() if knob.applies == "pid")
SCENARIO_KNOBS = (
    "seed",
    "depth_noise_m",
    "pitch_noise_rad",
    "mass_scale",
    "inertia_scale",
    "drag_scale",
    "z_g_m",
    "buoyancy_surplus_n",
)
"""Knobs that describe the conditions rather than the controller: a setting is ranked over them."""
CONDITION_KNOBS = tuple(k for k in SCENARIO_KNOBS if k != "seed")
"""Seeds are averaged; the other scenario knobs make separate conditions."""


@dataclass(frozen=True)
class Scenario:
    """A mission and what happens to the vehicle while it flies it."""

    mission: str
    """Mission file (YAML set-points), relative to the campaign file."""
    buoyancy_steps: tuple[BuoyancyStep, ...] = field(default=(), metadata={"allow_empty": True})
    """Added to the vehicle config's own steps."""


@dataclass(frozen=True)
class Range:
    """Where a random knob is drawn: uniform in [low, high], or log-uniform."""

    low: float
    high: float
    log: bool = False

    def validate(self) -> None:
        if self.low > self.high:
            raise Invalid("low", f"low {self.low} exceeds high {self.high}")
        if self.log and self.low <= 0.0:
            raise Invalid("low", "a log range needs low > 0")


@dataclass(frozen=True)
class RandomSample:
    """``count`` points drawn from the ranges with ``seed`` (the same seed, the same points)."""

    count: int = field(metadata={"ge": 1, "le": 100_000})
    seed: int = field(metadata={"ge": 0})
    ranges: dict[str, Range]


def _check_knob(name: str, value: float, key: str) -> None:
    knob = KNOBS.get(name)
    if knob is None:
        raise Invalid(key, f"unknown knob (expected one of {', '.join(KNOBS)})")
    if knob.integer and not float(value).is_integer():
        raise Invalid(key, f"{name} must be an integer, got {value}")
    if value < knob.low or (knob.low_open and value == knob.low):
        words = "greater than" if knob.low_open else "at least"
        raise Invalid(key, f"{name} must be {words} {knob.low:g}, got {value}")


@dataclass(frozen=True)
class Study:
    """One controller kind over the cross product of its scenarios, tunings, grid and sample."""

    name: str
    controller: str = field(metadata={"choices": CONTROLLERS})
    scenarios: tuple[str, ...]
    tunings: tuple[str, ...] = field(default=(), metadata={"allow_empty": True})
    """Named tunings of the vehicle config (mpc); the other MPC knobs change them."""
    grid: dict[str, tuple[float, ...]] = field(default_factory=dict, metadata={"allow_empty": True})
    random: RandomSample | None = None

    def validate(self) -> None:
        if self.controller == "mpc" and not self.tunings:
            raise Invalid("tunings", "an mpc study needs at least one named tuning")
        if self.controller == "pid" and self.tunings:
            raise Invalid("tunings", "a pid study has no MPC tunings")
        for name, values in self.grid.items():
            if name not in KNOBS:
                raise Invalid(f"grid.{name}", f"unknown knob (expected one of {', '.join(KNOBS)})")
            if not values:
                raise Invalid(f"grid.{name}", "needs at least one value")
            for i, value in enumerate(values):
                _check_knob(name, value, f"grid.{name}.{i}")
        ranges = self.random.ranges if self.random is not None else {}
        for name, span in ranges.items():
            if name not in KNOBS:
                raise Invalid(f"random.ranges.{name}", f"unknown knob ({', '.join(KNOBS)})")
            _check_knob(name, span.low, f"random.ranges.{name}.low")
            _check_knob(name, span.high, f"random.ranges.{name}.high")
            if name in self.grid:
                raise Invalid(f"random.ranges.{name}", f"{name} is also in the grid")
        for name in (*self.grid, *ranges):
            applies = KNOBS[name].applies
            if applies not in ("any", self.controller):
                where = f"grid.{name}" if name in self.grid else f"random.ranges.{name}"
                raise Invalid(
                    where, f"{name} is a {applies} knob, this is a {self.controller} study"
                )
        if self.controller == "pid":
            missing = [k for k in PID_REQUIRED if k not in self.grid and k not in ranges]
            if missing:
                raise Invalid("grid", f"a pid study must set {', '.join(missing)}")


METRIC_CHOICES = (
    "overshoot_max_m",
    "settle_total_s",
    "ss_error_max_m",
    "peak_u_n",
    "rms_u_n",
    "rms_du_n",
    "energy_n_rev",
    "limit_share",
    "violations",
    "clip_max_share",
    "clip_min_share",
    "rate_share",
    "failed_solves",
    "saturation_events",
    "dist_peak_max_m",
    "dist_recovery_max_s",
)


@dataclass(frozen=True)
class CompareRow:
    """One row of the comparison: the best setting of a study by one metric, within bounds."""

    label: str
    study: str
    setting: str | None = None
    """Only the setting of this label (for example a named tuning)."""
    minimise: str = field(default="settle_total_s", metadata={"choices": METRIC_CHOICES})
    subject_to: dict[str, float] = field(default_factory=dict, metadata={"allow_empty": True})
    """Metric → largest allowed value (of its rank value; see sitl/report.py)."""
    judged_on: tuple[str, ...] = field(default=(), metadata={"allow_empty": True})
    """Judge this row's bounds, completion and failures on these scenarios only (default: the
    report's rules); the table still shows the chosen setting in every scenario."""

    def validate(self) -> None:
        for name in self.subject_to:
            if name not in METRIC_CHOICES:
                raise Invalid(f"subject_to.{name}", f"not a metric ({', '.join(METRIC_CHOICES)})")


@dataclass(frozen=True)
class Overlay:
    """A before/after figure: pairs of comparison rows flying one scenario, over a window."""

    name: str
    scenario: str
    pairs: tuple[tuple[str, str], ...]
    """(before, after) labels of comparison rows; before dashed, after solid."""
    start_s: float = field(metadata={"ge": 0.0})
    end_s: float = field(metadata={"gt": 0.0})

    def validate(self) -> None:
        if self.end_s <= self.start_s:
            raise Invalid("end_s", f"the window ends at {self.end_s} s, before it starts")


@dataclass(frozen=True)
class Report:
    """What the summary ranks and compares."""

    scenarios: tuple[str, ...]
    """A setting is ranked by its worst case over these (each the mean over its seeds)."""
    compare: tuple[CompareRow, ...] = field(default=(), metadata={"allow_empty": True})
    traces: tuple[str, ...] = field(default=(), metadata={"allow_empty": True})
    """Scenarios whose time series are drawn for each comparison row (first seed)."""
    require_complete: bool = True
    """Rank only settings that completed every counted mission (off where none can)."""
    overlays: tuple[Overlay, ...] = field(default=(), metadata={"allow_empty": True})


@dataclass(frozen=True)
class CampaignFile:
    """The whole campaign file."""

    config: str
    """The vehicle config, relative to the campaign file."""
    max_duration_s: float = field(metadata={"gt": 0.0})
    solver_time_limit_s: float = field(metadata={"gt": 0.0, "le": 1.0})
    """OSQP's wall-clock cap per solve in the campaign's runs. The vehicle's (0.02 s) would make
    a run's outcome depend on the machine's load; solves slower than the vehicle's budget are
    counted in ``slow_solves`` instead."""
    scenarios: dict[str, Scenario]
    studies: tuple[Study, ...]
    report: Report

    def validate(self) -> None:
        names = [s.name for s in self.studies]
        for i, study in enumerate(self.studies):
            if names.index(study.name) != i:
                raise Invalid(f"studies.{i}.name", f"study {study.name!r} is defined twice")
            for j, scenario in enumerate(study.scenarios):
                if scenario not in self.scenarios:
                    raise Invalid(f"studies.{i}.scenarios.{j}", _unknown(scenario, self.scenarios))
        for key, values in (("scenarios", self.report.scenarios), ("traces", self.report.traces)):
            for j, scenario in enumerate(values):
                if scenario not in self.scenarios:
                    raise Invalid(f"report.{key}.{j}", _unknown(scenario, self.scenarios))
        for j, row in enumerate(self.report.compare):
            if row.study not in names:
                raise Invalid(f"report.compare.{j}.study", _unknown(row.study, names))
            for k, scenario in enumerate(row.judged_on):
                if scenario not in self.scenarios:
                    where = f"report.compare.{j}.judged_on.{k}"
                    raise Invalid(where, _unknown(scenario, self.scenarios))
        labels = [row.label for row in self.report.compare]
        for j, overlay in enumerate(self.report.overlays):
            if overlay.scenario not in self.scenarios:
                where = f"report.overlays.{j}.scenario"
                raise Invalid(where, _unknown(overlay.scenario, self.scenarios))
            for k, pair in enumerate(overlay.pairs):
                for m, label in enumerate(pair):
                    if label not in labels:
                        where = f"report.overlays.{j}.pairs.{k}.{m}"
                        raise Invalid(where, f"no comparison row is labelled {label!r}")


def _unknown(name: str, defined: Mapping[str, Any] | list[str]) -> str:
    return f"unknown name {name!r} (defined: {', '.join(defined)})"


@dataclass(frozen=True)
class RunSpec:
    """One run, resolved: everything a worker needs, and nothing it has to look up."""

    key: str
    study: str
    setting: str
    """The controller setting: every knob that is not a scenario knob."""
    scenario: str
    condition: str
    """The scenario with its non-seed scenario knobs: what a setting is ranked over."""
    controller: str
    knobs: tuple[tuple[str, float | str], ...]
    design: VehicleConfig
    plant: VehicleConfig
    tuning: Tuning | None
    pid: PidParams | None
    dob: DisturbanceParams | None
    mission: tuple[MissionItem, ...]
    max_duration_s: float
    solve_budget_s: float
    """The vehicle's own solver time limit: a slower solve would have failed on board."""


@dataclass(frozen=True)
class Campaign:
    """A loaded campaign: the file, where it is, and its runs in a stable order."""

    path: Path
    spec: CampaignFile
    config: VehicleConfig
    missions: dict[str, tuple[MissionItem, ...]]
    runs: tuple[RunSpec, ...]

    @property
    def unique_runs(self) -> tuple[RunSpec, ...]:
        """One run per key, in first-seen order (two studies may share a run)."""
        seen: dict[str, RunSpec] = {}
        for run in self.runs:
            seen.setdefault(run.key, run)
        return tuple(seen.values())


def _line_of(text: str, path: tuple[str, ...]) -> int | None:
    """The line of ``path`` in the YAML text (or of its deepest existing parent)."""
    node = yaml.compose(text, Loader=yaml.SafeLoader)
    line = node.start_mark.line + 1 if node is not None else None
    for part in path:
        if isinstance(node, yaml.MappingNode):
            match = next((v for k, v in node.value if str(k.value) == part), None)
            key_line = next((k.start_mark.line for k, _ in node.value if str(k.value) == part), 0)
            if match is None:
                break
            node, line = match, key_line + 1
        elif isinstance(node, yaml.SequenceNode) and part.isdigit() and int(part) < len(node.value):
            node = node.value[int(part)]
            line = node.start_mark.line + 1
        else:
            break
    return line


def _draw(span: Range, integer: bool, rng: np.random.Generator) -> float:
    if span.log:
        value = math.exp(rng.uniform(math.log(span.low), math.log(span.high)))
    else:
        value = rng.uniform(span.low, span.high)
    if integer:
        return float(min(max(round(value), math.ceil(span.low)), math.floor(span.high)))
    return float(value)


def expand_points(study: Study) -> list[dict[str, float]]:
    """The numeric knob values of every point of a study: grid × random sample, stable order."""
    names = list(study.grid)
    grid = [
        dict(zip(names, combo, strict=True)) for combo in itertools.product(*study.grid.values())
    ]
    if study.random is None:
        return grid
    rng = np.random.default_rng(study.random.seed)
    ranges = study.random.ranges
    drawn = [
        {name: _draw(span, KNOBS[name].integer, rng) for name, span in ranges.items()}
        for _ in range(study.random.count)
    ]
    return [{**point, **g} for point in drawn for g in grid]


def _fmt(value: float | str) -> str:
    return value if isinstance(value, str) else f"{value:.4g}"


def _design(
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


def _plant(design: VehicleConfig, knobs: Mapping[str, float], scenario: Scenario) -> VehicleConfig:
    """The config the SITL vehicle flies: the design config with the scenario knobs and steps."""
    v, sim = design.vehicle, design.simulator
    sensors = sim.sensors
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
    sim = replace(sim, sensors=sensors, buoyancy_steps=steps)
    return replace(design, vehicle=v, simulator=sim)


def _tuning(config: VehicleConfig, name: str, knobs: Mapping[str, float]) -> Tuning:
    base = config.controller.tunings[name]
    weights = (
        knobs.get("w_depth", base.output_weights[0]),
        knobs.get("w_pitch", base.output_weights[1]),
    )
    return Tuning(
        np=int(knobs.get("np", base.np)),
        nc=int(knobs.get("nc", base.nc)),
        r_w=knobs.get("r_w", base.r_w),
        r_o=knobs.get("r_o", base.r_o),
        output_weights=weights,
    )


def _pid(config: VehicleConfig, knobs: Mapping[str, float]) -> PidParams:
    def gains(loop: str, zone: str) -> PidGains:
        return PidGains(knobs[f"kp_{loop}"], knobs[f"ki_{loop}"], knobs[f"kd_{loop}"], knobs[zone])

    return PidParams(
        gains("depth", "zone_depth_m"),
        gains("pitch", "zone_pitch_rad"),
        knobs["d_filter_s"],
        config.vehicle.buoyancy_surplus_n,
    )


PID_LABEL_KNOBS = (
    ("z", ("kp_depth", "ki_depth", "kd_depth", "zone_depth_m")),
    ("θ", ("kp_pitch", "ki_pitch", "kd_pitch", "zone_pitch_rad")),
    ("τ_d", ("d_filter_s",)),
)


def _setting_label(tuning_name: str | None, knobs: Mapping[str, float]) -> str:
    """A short name for a setting: the tuning and its changed knobs, or the PID's gains."""
    if tuning_name is not None:
        return " ".join([tuning_name] + [f"{k}={_fmt(v)}" for k, v in knobs.items()])
    parts = ["PID"]
    for name, loop in PID_LABEL_KNOBS:
        parts.append(f"{name}=" + "/".join(_fmt(knobs[k]) for k in loop))
    parts += [f"{k}={_fmt(v)}" for k, v in knobs.items() if k not in PID_REQUIRED]
    return " ".join(parts)


def _resolved_knobs(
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
        knobs |= {"np": tuning.np, "nc": tuning.nc, "r_w": tuning.r_w, "r_o": tuning.r_o}
        knobs |= {"w_depth": tuning.output_weights[0], "w_pitch": tuning.output_weights[1]}
        knobs["dob_force_noise_n"] = dob.force_noise_n if dob is not None else 0.0
    if pid is not None:
        knobs |= {k: point[k] for k in PID_REQUIRED}
    lim, sensors = plant.limits, plant.simulator.sensors
    knobs |= {"u_min_n": lim.u_min_n[0], "u_max_n": lim.u_max_n[0], "du_max_n": lim.du_max_n[0]}
    knobs |= {"seed": sensors.seed, "depth_noise_m": sensors.depth_noise_m}
    knobs["pitch_noise_rad"] = sensors.pitch_noise_rad
    for name in ("mass_scale", "inertia_scale", "drag_scale"):
        knobs[name] = point.get(name, 1.0)
    knobs |= {"z_g_m": plant.vehicle.z_g_m, "buoyancy_surplus_n": plant.vehicle.buoyancy_surplus_n}
    return tuple(knobs.items())


def run_key(parts: Mapping[str, Any]) -> str:
    """A stable hash of a run's resolved inputs (canonical JSON, SHA-256, first 16 hex digits)."""
    text = json.dumps(parts, sort_keys=True, separators=(",", ":"), default=repr)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:KEY_HEX_DIGITS]


def _runs(
    spec: CampaignFile,
    config: VehicleConfig,
    missions: Mapping[str, tuple[MissionItem, ...]],
    code: str,
) -> Iterator[RunSpec]:
    for study in spec.studies:
        tunings: tuple[str | None, ...] = study.tunings or (None,)
        for point, tuning_name, scenario_name in itertools.product(
            expand_points(study), tunings, study.scenarios
        ):
            design = _design(config, point, spec.solver_time_limit_s)
            plant = _plant(design, point, spec.scenarios[scenario_name])
            tuning = _tuning(config, tuning_name, point) if tuning_name is not None else None
            dob_noise = point.get("dob_force_noise_n", 0.0)
            dob = (
                DisturbanceParams(dob_noise, config.simulator.sensors.depth_noise_m)
                if study.controller == "mpc" and dob_noise > 0.0
                else None
            )
            pid = _pid(config, point) if study.controller == "pid" else None
            controller_knobs = [(k, v) for k, v in point.items() if k not in SCENARIO_KNOBS]
            setting = _setting_label(tuning_name, dict(controller_knobs))
            condition = " ".join(
                [scenario_name] + [f"{k}={_fmt(point[k])}" for k in CONDITION_KNOBS if k in point]
            )
            knobs = _resolved_knobs(tuning_name, tuning, pid, dob, plant, point)
            key = run_key(
                {
                    "code": code,
                    "controller": study.controller,
                    "design": dump_dataclass(design),
                    "plant": dump_dataclass(plant),
                    "tuning": dump_dataclass(tuning),
                    "pid": dump_dataclass(pid),
                    "dob": dump_dataclass(dob),
                    "mission": dump_dataclass(missions[scenario_name]),
                    "max_duration_s": spec.max_duration_s,
                }
            )
            yield RunSpec(
                key=key,
                study=study.name,
                setting=setting,
                scenario=scenario_name,
                condition=condition,
                controller=study.controller,
                knobs=tuple(knobs),
                design=design,
                plant=plant,
                tuning=tuning,
                pid=pid,
                dob=dob,
                mission=missions[scenario_name],
                max_duration_s=spec.max_duration_s,
                solve_budget_s=config.controller.solver.time_limit_s,
            )


def load_campaign(path: str | Path) -> Campaign:
    """Load, check and expand a campaign file; raises ConfigError naming file, line and key."""
    file = Path(path)
    spec = load_yaml_dataclass(CampaignFile, file)
    text = file.read_text(encoding="utf-8")
    base = file.resolve().parent

    def fail(key: tuple[str, ...], reason: str) -> ConfigError:
        return ConfigError(str(file), ".".join(key), reason, _line_of(text, key))

    try:
        config = load_config(base / spec.config)
    except ConfigError as exc:
        raise fail(("config",), f"the vehicle config is bad: {exc}") from None
    for i, study in enumerate(spec.studies):
        for j, name in enumerate(study.tunings):
            if name not in config.controller.tunings:
                defined = ", ".join(config.controller.tunings)
                raise fail(
                    ("studies", str(i), "tunings", str(j)), f"unknown tuning {name!r} ({defined})"
                )
    missions: dict[str, tuple[MissionItem, ...]] = {}
    floor_m = config.simulator.tank_depth_m
    for name, scenario in spec.scenarios.items():
        where = ("scenarios", name, "mission")
        try:
            items = load_yaml_mission(base / scenario.mission)
        except ConfigError as exc:
            raise fail(where, f"the mission is bad: {exc}") from None
        result, index = check_mission(items, floor_m)
        if result != MAV_MISSION_ACCEPTED:
            raise fail(
                where, f"item {index} rejected (MAV_MISSION_RESULT {result}), floor {floor_m} m"
            )
        missions[name] = items
    from sitl.runner import code_digest  # noqa: PLC0415 - runner imports this module

    runs = tuple(_runs(spec, config, missions, code_digest()))
    return Campaign(file, spec, config, missions, runs)
