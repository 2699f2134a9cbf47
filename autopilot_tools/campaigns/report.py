"""A campaign's summary: the comparison, the best setting per objective, the Pareto front.

Definitions (also in ``docs/campaigns.md``):

* a **setting** is a study's controller with every knob that is not a scenario knob; a
  **condition** is a scenario with its non-seed scenario knobs (noise, mismatch);
* per setting and condition every metric is the **mean over seeds**;
* the conditions of ``report.scenarios`` **count**; a setting's **rank value** of a metric is
  its **worst case** (the largest) over the counted conditions that suit the metric: for the
  step response (``overshoot_max_m``, ``settle_total_s``) those without buoyancy steps (a step
  in a hold would count as overshoot or late settling), for the disturbance metrics
  (``dist_*``) those with steps, for every other metric all of them;
* a setting is **eligible** when none of its runs failed and, if ``report.require_complete``,
  it completed every counted mission;
* **best per objective**: the eligible setting with the smallest rank value;
* **Pareto front**: the eligible settings that no other beats in both overshoot
  (``overshoot_max_m``) and settling (``settle_total_s``) rank values;
* a **comparison row** is the eligible setting of its study (and ``setting``, if given) with the
  smallest rank value of ``minimise`` whose rank values meet the ``subject_to`` bounds; with
  ``judged_on``, those scenarios count for this row instead of ``report.scenarios``.

Writes ``summary.md`` (returned as text), ``pareto.png``, ``overlay_<name>.png`` for each
``report.overlays`` and, for ``report.traces``,
``traces_<scenario>.png`` (each comparison row's depth, thrust and moves, side by side, first
seed, flown again in-process: runs are deterministic but for their wall-clock timings).
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from autopilot_tools.analysis.metrics import SUMMARY_METRICS
from autopilot_tools.campaigns.results import RESULTS_NAME, CampaignRun
from autopilot_tools.campaigns.runner import STATUS_ERROR
from autopilot_tools.campaigns.schema import CompareRow
from autopilot_tools.campaigns.spec import Campaign, RunSpec

PARETO_X, PARETO_Y = "settle_total_s", "overshoot_max_m"
STEP_RESPONSE = (PARETO_X, PARETO_Y)
OBJECTIVES = (
    "overshoot_max_m",
    "settle_total_s",
    "ss_error_max_m",
    "peak_u_n",
    "rms_du_n",
    "energy_n_rev",
    "dist_peak_max_m",
    "dist_recovery_max_s",
)
COMPARE_COLUMNS = (
    ("overshoot_max_m", "overshoot m", 3),
    ("settle_total_s", "settle Σ s", 1),
    ("ss_error_max_m", "hold err mm", -3),
    ("dist_peak_max_m", "dist peak m", 3),
    ("dist_recovery_max_s", "recover s", 1),
    ("peak_u_n", "peak u N", 2),
    ("rms_du_n", "rms Δu N", 3),
    ("energy_n_rev", "energy N·rev", 0),
    ("limit_share", "on limit %", -2),
    ("clip_max_share", "clip>max %", -2),
    ("rate_share", "rate-lim %", -2),
    ("violations", "violations", 0),
    ("failsafe_latched", "failsafe %", -2),
    ("solve_us_max", "worst solve µs", 0),
    ("slow_solves", "slow solves", 1),
    ("completed", "completed", 2),
)
"""(metric, heading, digits); negative digits: shown ×1000 (mm) or ×100 (%) with that many."""


def _float(value: Any) -> float:
    if value is None or value == "":
        return math.nan
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


@dataclass(frozen=True)
class Setting:
    """One study's setting and its per-condition figures."""

    study: str
    label: str
    by_condition: dict[str, dict[str, float]]
    """Condition → metric → mean over seeds."""
    errors: dict[str, int]
    """Condition → errored runs."""
    runs: dict[str, list[RunSpec]]
    """Scenario name → its runs, in campaign order (for traces)."""

    def worst(self, metric: str, conditions: Iterable[str]) -> float:
        """Worst case over ``conditions`` of the seed mean; NaN when it does not apply."""
        values = [self.by_condition[c][metric] for c in conditions if c in self.by_condition]
        finite = [v for v in values if not math.isnan(v)]
        return max(finite) if finite else math.nan


@dataclass(frozen=True)
class Ranking:
    """Which conditions rank which metric, and which settings take part.

    ``counted`` are the conditions of ``report.scenarios``; among them the step response is
    ranked on those without buoyancy steps (all of them, if each has steps), the disturbance
    metrics on those with, everything else on all of them. ``every`` is every condition flown.
    """

    counted: tuple[str, ...]
    every: tuple[str, ...]
    require_complete: bool
    scenario_of: dict[str, str]
    """Condition → its scenario."""
    disturbed_conditions: frozenset[str]
    """The conditions with buoyancy steps."""

    @property
    def step(self) -> tuple[str, ...]:
        calm = tuple(c for c in self.counted if c not in self.disturbed_conditions)
        return calm or self.counted

    @property
    def disturbed(self) -> tuple[str, ...]:
        return tuple(c for c in self.counted if c in self.disturbed_conditions)

    def restrict(self, scenarios: Iterable[str]) -> Ranking:
        """The same rules, counting the conditions of these scenarios only."""
        keep = set(scenarios)
        counted = tuple(c for c in self.every if self.scenario_of[c] in keep)
        return Ranking(
            counted, self.every, self.require_complete, self.scenario_of, self.disturbed_conditions
        )

    def conditions(self, metric: str) -> tuple[str, ...]:
        """The conditions whose worst case is the metric's rank value."""
        if metric.startswith("dist_"):
            return self.disturbed
        return self.step if metric in STEP_RESPONSE else self.counted

    def value(self, s: Setting, metric: str) -> float:
        return s.worst(metric, self.conditions(metric))

    def eligible(self, s: Setting) -> bool:
        """No failed run anywhere; with require_complete, every counted mission completed."""
        flown = [c for c in self.every if c in s.by_condition]
        if not flown or any(s.errors.get(c, 0) for c in flown):
            return False
        counted = [c for c in self.counted if c in s.by_condition]
        return bool(counted) and (
            not self.require_complete or all(s.by_condition[c]["completed"] >= 1.0 for c in counted)
        )

    def meets(self, s: Setting, bounds: Mapping[str, float]) -> bool:
        return all(self.value(s, m) <= bound for m, bound in bounds.items())


def settings(campaign: Campaign, rows: Mapping[str, Mapping[str, Any]]) -> list[Setting]:
    """Every setting of the campaign with its rows, in campaign order."""
    grouped: dict[tuple[str, str], dict[str, list[Mapping[str, Any]]]] = defaultdict(
        lambda: defaultdict(list)
    )
    runs: dict[tuple[str, str], dict[str, list[RunSpec]]] = defaultdict(lambda: defaultdict(list))
    for spec in campaign.runs:
        ident = (spec.study, spec.setting)
        runs[ident][spec.scenario].append(spec)
        row = rows.get(spec.key)
        if row is not None:
            grouped[ident][spec.condition].append(row)
    result = []
    for ident, scenario_runs in runs.items():
        by_condition: dict[str, dict[str, float]] = {}
        errors: dict[str, int] = {}
        for condition, group in grouped[ident].items():
            good = [r for r in group if r.get("status") != STATUS_ERROR]
            errors[condition] = len(group) - len(good)
            by_condition[condition] = {
                m: _mean([_float(r.get(m)) for r in good]) for m in SUMMARY_METRICS
            }
        result.append(Setting(ident[0], ident[1], by_condition, errors, dict(scenario_runs)))
    return result


def _mean(values: Sequence[float]) -> float:
    values = [v for v in values if not math.isnan(v)]
    return math.fsum(values) / len(values) if values else math.nan


def ranking(campaign: Campaign) -> Ranking:
    """The conditions of the campaign, in campaign order, sorted into what ranks what."""
    wanted = set(campaign.spec.report.scenarios)
    every: dict[str, None] = {}
    scenario_of: dict[str, str] = {}
    disturbed: set[str] = set()
    for spec in campaign.runs:
        every.setdefault(spec.condition)
        scenario_of[spec.condition] = spec.scenario
        if spec.plant.simulator.buoyancy_steps:
            disturbed.add(spec.condition)
    counted = tuple(c for c in every if scenario_of[c] in wanted)
    return Ranking(
        counted,
        tuple(every),
        campaign.spec.report.require_complete,
        scenario_of,
        frozenset(disturbed),
    )


def pareto_front(points: Sequence[tuple[float, float]]) -> list[int]:
    """Indices of the points no other point beats in both coordinates (smaller is better)."""
    front = []
    for i, (x, y) in enumerate(points):
        if not (math.isfinite(x) and math.isfinite(y)):
            continue
        dominated = any(
            (x2 <= x and y2 <= y) and (x2 < x or y2 < y)
            for j, (x2, y2) in enumerate(points)
            if j != i and math.isfinite(x2) and math.isfinite(y2)
        )
        if not dominated:
            front.append(i)
    return sorted(front, key=lambda i: points[i])


def select(row: CompareRow, candidates: Sequence[Setting], rank: Ranking) -> Setting | None:
    """The comparison row's setting, or None when no eligible setting meets its bounds."""
    if row.judged_on:
        rank = rank.restrict(row.judged_on)
    best: tuple[float, int] | None = None
    for index, s in enumerate(candidates):
        if s.study != row.study or (row.setting is not None and s.label != row.setting):
            continue
        if not rank.eligible(s) or not rank.meets(s, row.subject_to):
            continue
        value = rank.value(s, row.minimise)
        if math.isnan(value):
            continue
        if best is None or value < best[0]:
            best = (value, index)
    return candidates[best[1]] if best is not None else None


def _fmt(value: float, digits: int) -> str:
    if math.isnan(value):
        return "—"
    if math.isinf(value):
        return "never" if value > 0 else "-inf"
    if digits == -3:
        return f"{value * 1e3:.1f}"
    if digits == -2:
        return f"{value * 1e2:.1f}"
    return f"{value:.{digits}f}"


def _table(header: Sequence[str], lines: Iterable[Sequence[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join(" --- " for _ in header) + "|"]
    out += ["| " + " | ".join(cells) + " |" for cells in lines]
    return out


def _worker_time(result: CampaignRun, unique: Sequence[RunSpec]) -> float:
    """The wall time the workers spent on the campaign's runs, whichever session ran them."""
    return math.fsum(
        v
        for v in (_float(result.rows.get(s.key, {}).get("elapsed_s")) for s in unique)
        if math.isfinite(v)
    )


def fault_lines(campaign: Campaign, result: CampaignRun) -> list[str]:
    """The faults section: per scenario with SITL faults and setting, the failsafes its runs
    latched, how long after the fault's onset, and whether and when they were at the surface
    (in truth: shallower than FS_SURF_DEPTH), over the seeds."""
    groups: dict[tuple[str, str, str], list[Mapping[str, Any]]] = defaultdict(list)
    for spec in campaign.unique_runs:
        row = result.rows.get(spec.key)
        if spec.faults and row is not None and row.get("status") != STATUS_ERROR:
            groups[(spec.condition, spec.study, spec.setting)].append(row)
    if not groups:
        return []
    cells = []
    for (condition, study, setting), rows in groups.items():
        kinds: dict[str, None] = {}
        for r in rows:
            kinds.update(dict.fromkeys(str(r.get("failsafe") or "").split(", ")))
        onset = [_float(r.get("fault_t_s")) for r in rows]
        latched = [_float(r.get("failsafe_t_s")) - t for r, t in zip(rows, onset, strict=True)]
        surfaced = [_float(r.get("surfaced_t_s")) - t for r, t in zip(rows, onset, strict=True)]
        up = [v for v in surfaced if math.isfinite(v)]
        cells.append(
            [
                condition,
                study,
                f"`{setting}`",
                ", ".join(k for k in kinds if k) or "none",
                _span(latched),
                f"{len(up)} of {len(rows)}",
                _span(up),
            ]
        )
    header = ["scenario", "study", "setting", "failsafes", "latched s", "surfaced", "surface s"]
    return [
        "",
        "## Faults",
        "",
        "Each scenario with SITL faults, per setting over its seeds: the failsafes latched, when "
        "the first latched after the fault's onset, and how many runs were at the surface in "
        "truth (shallower than FS_SURF_DEPTH) before the run ended, and when (min–max, s after "
        "the onset).",
        "",
        *_table(header, cells),
    ]


def _span(values: Sequence[float]) -> str:
    finite = [v for v in values if math.isfinite(v)]
    if not finite:
        return "—"
    low, high = min(finite), max(finite)
    return f"{low:.1f}" if high - low < 0.05 else f"{low:.1f}–{high:.1f}"


def summary_text(
    campaign: Campaign, result: CampaignRun, all_settings: Sequence[Setting], machine: str
) -> tuple[str, list[tuple[CompareRow, Setting | None]]]:
    """The markdown summary, and the comparison rows' selected settings."""
    rank = ranking(campaign)
    report = campaign.spec.report
    unique = campaign.unique_runs
    statuses = [result.rows.get(s.key, {}).get("status") for s in unique]
    complete = "completed those missions and " if rank.require_complete else ""
    lines = [
        f"# Campaign {campaign.path.name}",
        "",
        f"{len(unique)} runs: {statuses.count('ok')} completed the mission, "
        f"{statuses.count('incomplete')} did not, {statuses.count(STATUS_ERROR)} failed; "
        f"{_worker_time(result, unique):.0f} s of worker time in all. This session ran "
        f"{result.ran} in {result.wall_s:.0f} s on {result.engine}.",
        f"Machine: {machine}.",
        "",
        "Each metric is the mean over seeds; a setting's value is its worst case: overshoot "
        f"and settling over {', '.join(rank.step)}; disturbance peak and recovery over "
        f"{', '.join(rank.disturbed) or 'no scenario'}; everything else over "
        f"{', '.join(rank.counted)}. Only settings that {complete}had no failed run take part.",
        "",
    ]
    picks = [(row, select(row, all_settings, rank)) for row in report.compare]
    if picks:
        lines += ["## Comparison", ""]
        for row, pick in picks:
            bounds = ", ".join(f"{m} ≤ {v:g}" for m, v in row.subject_to.items())
            rule = f"least {row.minimise}" + (f" with {bounds}" if bounds else "")
            if row.judged_on:
                rule += f", judged on {', '.join(row.judged_on)} only"
            found = pick.label if pick is not None else "no setting meets the bounds"
            lines.append(f"- **{row.label}** ({row.study}, {rule}): `{found}`")
        lines.append("")
        header = ["row", "scenario", *(h for _, h, _ in COMPARE_COLUMNS)]
        cells = []
        for row, pick in picks:
            if pick is None:
                continue
            for condition in rank.every:
                figures = pick.by_condition.get(condition)
                if figures is not None:
                    cells.append(
                        [row.label, condition]
                        + [_fmt(figures[m], d) for m, _, d in COMPARE_COLUMNS]
                    )
        lines += [*_table(header, cells), ""]
    eligible = [s for s in all_settings if rank.eligible(s)]
    lines += ["## Best setting per objective", ""]
    best_cells = []
    for objective in OBJECTIVES:
        values = [(rank.value(s, objective), s) for s in eligible]
        values = [(v, s) for v, s in values if not math.isnan(v)]
        if values:
            value, s = min(values, key=lambda pair: pair[0])
            best_cells.append([objective, _fmt(value, 3), s.study, f"`{s.label}`"])
    lines += [*_table(["objective (worst case)", "value", "study", "setting"], best_cells), ""]
    points = [(rank.value(s, PARETO_X), rank.value(s, PARETO_Y)) for s in eligible]
    front = pareto_front(points)
    lines += [
        "## Pareto front: overshoot against settling time",
        "",
        f"{len(front)} of {len(eligible)} eligible settings ({len(all_settings)} in all).",
        "",
    ]
    lines += _table(
        ["settle Σ s", "overshoot m", "study", "setting"],
        [
            [
                _fmt(points[i][0], 1),
                _fmt(points[i][1], 3),
                eligible[i].study,
                f"`{eligible[i].label}`",
            ]
            for i in front
        ],
    )
    lines += fault_lines(campaign, result)
    failed = [
        (s, result.rows[s.key])
        for s in unique
        if result.rows.get(s.key, {}).get("status") == STATUS_ERROR
    ]
    if failed:
        lines += ["", "## Failed runs", ""]
        lines += [
            f"- `{s.setting}` on {s.condition} (key {s.key}): {row['error']}"
            for s, row in failed[:20]
        ]
        if len(failed) > 20:
            lines.append(f"- … and {len(failed) - 20} more (see {RESULTS_NAME})")
    return "\n".join(lines) + "\n", picks
