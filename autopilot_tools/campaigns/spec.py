"""Campaigns loaded and expanded into runs, each resolved and keyed by a hash.

:func:`load_campaign` reads the file (schema in :mod:`autopilot_tools.campaigns.schema`),
checks what needs the vehicle config and the missions, and resolves every run, here in the
parent process, into a :class:`RunSpec`: the config the controller is designed on (the vehicle
config, with the tuning and limit knobs) and the config the SITL vehicle flies (the same, plus
noise, seed, mismatch and buoyancy steps). Its ``key`` is a hash of everything that decides
the run's outcome — both configs, controller settings, mission, duration and the source of
the modules that fly and measure it (:func:`~.digest.code_digest`) — and of nothing
else, so a renamed study or a reordered grid reuses finished runs, and an edited config or
controller does not.

A bad file raises :class:`autopilot.errors.ConfigError` naming the file, line, key and reason.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from autopilot.config import VehicleConfig, load_config
from autopilot.config.control import Tuning
from autopilot.core.control.disturbance import DisturbanceParams
from autopilot.errors import ConfigError, MissionError
from autopilot.mavlink.mission_items import MAV_MISSION_ACCEPTED, MissionItem, check_mission
from autopilot.typedyaml import load_yaml_document
from autopilot.typedyaml.building import Invalid, dump_dataclass
from autopilot_tools.campaigns.configs import design_config, pid_with, plant_config, tuning_with
from autopilot_tools.campaigns.digest import code_digest
from autopilot_tools.campaigns.labels import knob_text, resolved_knobs, setting_label
from autopilot_tools.campaigns.points import expand_points
from autopilot_tools.campaigns.schema import (
    CONDITION_KNOBS,
    DRAG_AWARE_KNOBS,
    SCENARIO_KNOBS,
    CampaignFile,
)
from autopilot_tools.ground.missionfile import load_mission
from autopilot_tools.pid import PidParams
from sitl.faults import Fault, parse_fault

KEY_HEX_DIGITS = 16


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
    faults: tuple[Fault, ...] = ()
    """The scenario's SITL faults (:mod:`sitl.faults`)."""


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
        for study_point, tuning_name, scenario_name in itertools.product(
            expand_points(study), tunings, study.scenarios
        ):
            point = {**spec.scenarios[scenario_name].vehicle, **study_point}
            design = design_config(config, point, spec.solver_time_limit_s)
            plant = plant_config(design, point, spec.scenarios[scenario_name])
            tuning = tuning_with(config, tuning_name, point) if tuning_name is not None else None
            dob_noise = point.get("dob_force_noise_n", 0.0)
            dob = (
                DisturbanceParams(dob_noise, config.simulator.sensors.depth_noise_m)
                if study.controller == "mpc" and dob_noise > 0.0
                else None
            )
            if tuning is not None and "dob_force_noise_n" in point:  # flown as the tuning's
                tuning = replace(
                    tuning,
                    dob_force_noise_n=dob_noise,
                    dob_depth_noise_m=config.simulator.sensors.depth_noise_m,
                )
            pid = pid_with(config, point) if study.controller == "pid" else None
            controller_knobs = [(k, v) for k, v in point.items() if k not in SCENARIO_KNOBS]
            setting = setting_label(tuning_name, dict(controller_knobs))
            condition = " ".join(
                [scenario_name]
                + [f"{k}={knob_text(point[k])}" for k in CONDITION_KNOBS if k in study_point]
            )
            knobs = resolved_knobs(tuning_name, tuning, pid, dob, plant, point)
            faults = tuple(parse_fault(text) for text in spec.scenarios[scenario_name].faults)
            with_faults = {"faults": [(f.kind, f.time_s) for f in faults]} if faults else {}
            key = run_key(
                {
                    **with_faults,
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
                faults=faults,
            )


LIMIT_KNOBS = ("u_min_n", "u_max_n", "du_max_n")


def _check_limit_knobs(
    spec: CampaignFile, config: VehicleConfig, fail: Callable[[tuple[str, ...], str], ConfigError]
) -> None:
    """Every limit a study sets must be one the vehicle's thrusters can give (the vehicle's own
    rule, :meth:`VehicleConfig.check_settings`); a random range is checked at both ends."""
    for i, study in enumerate(spec.studies):
        ranges = study.random.ranges if study.random is not None else {}
        values: list[tuple[tuple[str, ...], str, float]] = []
        for name in LIMIT_KNOBS:
            values += [
                (("studies", str(i), "grid", name, str(j)), name, value)
                for j, value in enumerate(study.grid.get(name, ()))
            ]
            if name in ranges:
                values += [
                    (("studies", str(i), "random", "ranges", name, end), name, value)
                    for end, value in (("low", ranges[name].low), ("high", ranges[name].high))
                ]
        for where, name, value in values:
            design = design_config(config, {name: value}, spec.solver_time_limit_s)
            try:
                config.check_settings(design.limits, design.failsafe)
            except Invalid as exc:
                raise fail(where, exc.reason) from None


def load_campaign(path: str | Path) -> Campaign:
    """Load, check and expand a campaign file; raises ConfigError naming file, line and key."""
    file = Path(path)
    spec, lines = load_yaml_document(CampaignFile, file)
    base = file.resolve().parent

    def fail(key: tuple[str, ...], reason: str) -> ConfigError:
        return lines.error(key, reason)

    try:
        config = load_config(base / spec.config)
    except ConfigError as exc:
        raise fail(("config",), f"the vehicle config is bad: {exc}") from None
    for i, study in enumerate(spec.studies):
        varied = set(study.grid) | set(study.random.ranges if study.random else ())
        for scenario_name in study.scenarios:
            clash = sorted(varied & set(spec.scenarios[scenario_name].vehicle))
            if clash:
                raise fail(
                    ("studies", str(i), "scenarios"),
                    f"{clash[0]} is varied here and set by scenario {scenario_name!r}",
                )
    for i, study in enumerate(spec.studies):
        drag_knobs = [
            k
            for k in (*study.grid, *(study.random.ranges if study.random else ()))
            if k in DRAG_AWARE_KNOBS
        ]
        for j, name in enumerate(study.tunings):
            if name not in config.controller.tunings:
                defined = ", ".join(config.controller.tunings)
                raise fail(
                    ("studies", str(i), "tunings", str(j)), f"unknown tuning {name!r} ({defined})"
                )
            if drag_knobs and config.controller.tunings[name].drag_aware is None:
                raise fail(
                    ("studies", str(i), "tunings", str(j)),
                    f"{', '.join(drag_knobs)} need a drag_aware tuning, {name!r} is "
                    f"{config.controller.tunings[name].formulation}",
                )
    _check_limit_knobs(spec, config, fail)
    missions: dict[str, tuple[MissionItem, ...]] = {}
    floor_m = config.simulator.tank_depth_m
    for name, scenario in spec.scenarios.items():
        where = ("scenarios", name, "mission")
        try:
            items = load_mission(base / scenario.mission)
        except MissionError as exc:
            raise fail(where, f"the mission is bad: {exc}") from None
        result, index = check_mission(items, floor_m, config.vehicle.max_speed_m_s)
        if result != MAV_MISSION_ACCEPTED:
            raise fail(
                where, f"item {index} rejected (MAV_MISSION_RESULT {result}), floor {floor_m} m"
            )
        missions[name] = items

    runs = tuple(_runs(spec, config, missions, code_digest()))
    return Campaign(file, spec, config, missions, runs)
