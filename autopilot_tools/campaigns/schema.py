"""The campaign file's schema: knobs, scenarios, studies and the report block, with their checks.

Loaded strictly by :mod:`autopilot.typedyaml` (unknown or missing keys, wrong types, values out
of range stop the command, naming file, line and key); cross-field checks are in the
dataclasses' ``validate``. A study flies one controller kind (``mpc`` or ``pid``) over the cross
product of its scenarios, its named tunings (MPC), its ``grid`` of knob values, and — if given —
``count`` random points drawn from its ``random`` ranges with a fixed seed. Knobs are the names
in :data:`KNOBS`; ``docs/campaigns.md`` has the table. Expansion is in
:mod:`autopilot_tools.campaigns.spec`.

A knob that sets a field of the vehicle config (the MPC tuning knobs) takes that field's range
from its declaration in :mod:`autopilot.config`, so a campaign cannot fly a tuning the vehicle
would refuse; the limit knobs are checked against the thrusters when the campaign is loaded.
A campaign expands to at most :data:`MAX_RUNS` runs, counted before anything is expanded.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from autopilot.config.control import DragAwareSettings, Tuning
from autopilot.config.simulator import BuoyancyStep, SimFaultParams
from autopilot.typedyaml.building import Invalid
from autopilot_tools.analysis.metrics import SUMMARY_METRICS
from sitl.faults import LINK_KINDS, parse_fault

CONTROLLERS = ("mpc", "pid")
MAX_RUNS = 20_000
"""Runs one campaign file may expand to (the shipped ones: 846 and 168); resolving each takes
about 3 ms, so this is a minute of loading. Split a larger search into several files."""


@dataclass(frozen=True)
class Knob:
    """One thing a study can vary: its kind, who it applies to, and its range."""

    integer: bool
    applies: str
    """``mpc``, ``pid`` or ``any``."""
    low: float
    low_open: bool
    doc: str
    high: float = math.inf
    high_open: bool = False


_POS, _NONNEG = (0.0, True), (0.0, False)


def _k(integer: bool, applies: str, bound: tuple[float, bool], doc: str) -> Knob:
    return Knob(integer, applies, bound[0], bound[1], doc)


def _tuning_knob(name: str, doc: str, cls: type = Tuning) -> Knob:
    """A knob with the range of the Tuning (or DragAwareSettings) field it sets, as the config
    declares it."""
    meta = {f.name: f.metadata for f in dataclasses.fields(cls)}[name]
    low, low_open = (meta["gt"], True) if "gt" in meta else (meta.get("ge", -math.inf), False)
    high, high_open = (meta["lt"], True) if "lt" in meta else (meta.get("le", math.inf), False)
    integer = name in ("np", "nc", "iterations")
    return Knob(integer, "mpc", float(low), low_open, doc, float(high), high_open)


def _drag_aware_knob(name: str, doc: str) -> Knob:
    return _tuning_knob(name, f"drag-aware: {doc}", DragAwareSettings)


KNOBS: dict[str, Knob] = {
    # MPC tuning, on top of the study's named tuning (Table 2).
    "np": _tuning_knob("np", "prediction horizon N_p"),
    "nc": _tuning_knob("nc", "control horizon N_c"),
    "r_w": _tuning_knob("r_w", "move weight r_w of (14)"),
    "r_o": _tuning_knob("r_o", "observer weight r_o of (19)"),
    "w_depth": _tuning_knob("output_weights", "output weight on depth in (14)"),
    "w_pitch": _tuning_knob("output_weights", "output weight on pitch in (14)"),
    "dob_force_noise_n": _k(
        False, "mpc", _NONNEG, "disturbance feedforward: force random walk per sample; 0 = off"
    ),
    # The drag-aware formulation's own settings (its tunings only; autopilot.config).
    "da_force_noise_n": _drag_aware_knob("force_noise_n", "d_F random walk per sample, N"),
    "da_moment_noise_n_m": _drag_aware_knob("moment_noise_n_m", "d_M random walk per sample"),
    "da_mass_uncertainty": _drag_aware_knob("mass_uncertainty", "spread of the mass error"),
    "da_drag_uncertainty": _drag_aware_knob("drag_uncertainty", "spread of the drag error"),
    "da_overshoot_margin_m": _drag_aware_knob("overshoot_margin_m", "the plan's overshoot margin"),
    "da_drag_slope_speed_m_s": _drag_aware_knob("drag_slope_speed_m_s", "drag slope speed in A"),
    "da_iterations": _drag_aware_knob("iterations", "rollout passes per sample"),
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
    "noise_scale": _k(False, "any", _POS, "depth, pitch and pitch-rate noise over the config's"),
    "mass_scale": _k(False, "any", _POS, "true m_z over the design value"),
    "inertia_scale": _k(False, "any", _POS, "true I_y over the design value"),
    "drag_scale": _k(False, "any", _POS, "true C_Dw and C_Dq over the assumed values"),
    "z_g_m": _k(False, "any", _POS, "true CG offset below the centre of buoyancy"),
    "buoyancy_surplus_n": _k(False, "any", (-math.inf, False), "true B − W at the start"),
}
PID_REQUIRED = tuple(name for name, knob in KNOBS.items() if knob.applies == "pid")
DRAG_AWARE_KNOBS = {
    "da_force_noise_n": "force_noise_n",
    "da_moment_noise_n_m": "moment_noise_n_m",
    "da_mass_uncertainty": "mass_uncertainty",
    "da_drag_uncertainty": "drag_uncertainty",
    "da_overshoot_margin_m": "overshoot_margin_m",
    "da_drag_slope_speed_m_s": "drag_slope_speed_m_s",
    "da_iterations": "iterations",
}
"""Knob → field of :class:`autopilot.config.control.DragAwareSettings`; only on drag-aware
tunings."""
SCENARIO_KNOBS = (
    "seed",
    "depth_noise_m",
    "pitch_noise_rad",
    "noise_scale",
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
    vehicle: dict[str, float] = field(default_factory=dict, metadata={"allow_empty": True})
    """Scenario knobs other than the seed (mismatch, noise) that hold in this scenario: a
    vehicle that differs from what the controller believes, without crossing a study's grid."""
    faults: tuple[str, ...] = field(default=(), metadata={"allow_empty": True})
    """The SITL's ``--fault`` kinds as ``KIND@T`` (T in s of the run), those of the vehicle, its
    sensors and its clock (sitl/faults.py; not the link's). A run with faults that latches a
    failsafe goes on until the vehicle is at the surface."""
    fault_sizes: dict[str, float] = field(default_factory=dict, metadata={"allow_empty": True})
    """``simulator.faults`` sizes that differ from the vehicle config's (``heavy_n: 4.0``)."""

    def validate(self) -> None:
        for name, value in self.vehicle.items():
            if name not in SCENARIO_KNOBS or name == "seed":
                allowed = ", ".join(k for k in SCENARIO_KNOBS if k != "seed")
                raise Invalid(f"vehicle.{name}", f"not a scenario knob ({allowed})")
            _check_knob(name, value, f"vehicle.{name}")
        for i, text in enumerate(self.faults):
            try:
                fault = parse_fault(text)
            except argparse.ArgumentTypeError as exc:
                raise Invalid(f"faults.{i}", str(exc)) from None
            if math.isinf(fault.time_s):
                raise Invalid(f"faults.{i}", "a campaign run has no SIGUSR1: give the time")
            if fault.kind in LINK_KINDS:
                raise Invalid(f"faults.{i}", f"{fault.kind} is a fault of the link (SITL only)")
        sizes = {f.name for f in dataclasses.fields(SimFaultParams)}
        for name, value in self.fault_sizes.items():
            if name not in sizes:
                raise Invalid(f"fault_sizes.{name}", f"not a fault size ({', '.join(sizes)})")
            if not value > 0.0:
                raise Invalid(f"fault_sizes.{name}", f"must be positive, got {value:g}")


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
        raise Invalid(key, f"{name} must be {words} {knob.low:g}, got {value:g}")
    if value > knob.high or (knob.high_open and value == knob.high):
        words = "less than" if knob.high_open else "at most"
        raise Invalid(key, f"{name} must be {words} {knob.high:g}, got {value:g}")


def study_runs(study: Study) -> int:
    """How many runs a study expands to, without expanding it."""
    points = math.prod(len(values) for values in study.grid.values())
    if study.random is not None:
        points *= study.random.count
    return points * max(len(study.tunings), 1) * len(study.scenarios)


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


NOT_OBJECTIVES = frozenset(
    {"completed", "duration_s", "solve_us_max", "step_us_max", "slow_solves"}
)
METRIC_CHOICES = tuple(m for m in SUMMARY_METRICS if m not in NOT_OBJECTIVES)
"""What a comparison row may minimise or bound: the summary metrics of a run that judge it."""


@dataclass(frozen=True)
class CompareRow:
    """One row of the comparison: the best setting of a study by one metric, within bounds."""

    label: str
    study: str
    setting: str | None = None
    """Only the setting of this label (for example a named tuning)."""
    minimise: str = field(default="settle_total_s", metadata={"choices": METRIC_CHOICES})
    subject_to: dict[str, float] = field(default_factory=dict, metadata={"allow_empty": True})
    """Metric → largest allowed value (its rank value; see campaigns/report.py)."""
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
    trace_rows: tuple[str, ...] = field(default=(), metadata={"allow_empty": True})
    """The comparison rows (labels) the traces draw, in this order; default: every row."""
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
        total = 0
        for i, study in enumerate(self.studies):
            total += study_runs(study)
            if total > MAX_RUNS:
                raise Invalid(
                    f"studies.{i}",
                    f"the campaign expands to more than {MAX_RUNS} runs by this study "
                    f"({study_runs(study)} in it); split it into several files",
                )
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
        for j, label in enumerate(self.report.trace_rows):
            if label not in labels:
                raise Invalid(f"report.trace_rows.{j}", f"no comparison row is labelled {label!r}")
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
