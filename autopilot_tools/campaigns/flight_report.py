"""The summary of a flight campaign (:mod:`autopilot_tools.campaigns.flight`): two markdown
tables of its rows, by speed and by mismatch set, each cell over every seed.

Every factor of a mismatch set scales a term that is zero at rest (the sternplanes' and the
hull's lift and moment go with u|u|, the surge drag with |u|u, the thrusters' loss with |u|), so
the runs at 0 m/s are the same flight whatever the set, and the table by mismatch set leaves
them out."""

from __future__ import annotations

import math
import statistics
from collections.abc import Mapping, Sequence
from typing import Any

from autopilot_tools.campaigns.flight import STATUS_ERROR, STATUS_OK, FlightCampaign


def _f(row: Mapping[str, Any], name: str) -> float:
    value = row.get(name, "")
    return math.nan if value in ("", None) else float(value)


def summary(campaign: FlightCampaign, rows: Mapping[str, Mapping[str, Any]]) -> str:
    """Two markdown tables: per controller and speed over every mismatch set and seed, and per
    controller and mismatch set over every speed but 0 (at rest no mismatched term acts) and
    every seed."""
    flown = [(run, rows[run.key]) for run in campaign.runs if run.key in rows]
    header = (
        "| depth RMS m (mean) | depth RMS m (worst run) | worst depth error from the acceleration "
        "on, m | worst depth error, the first dive too, m | worst pitch ° | samples beyond a "
        "limit | failed solves | complete | top speed m/s |"
    )
    rule = "| --- " * 11 + "|"

    def cells(group: Sequence[Mapping[str, Any]]) -> str:
        done = [r for r in group if r["status"] != STATUS_ERROR]
        if not done:
            return "| — " * 9 + "|"
        rms = [_f(r, "rms_error_m") for r in done]
        return (
            f"| {statistics.mean(rms):.3f} | {max(rms):.3f} "
            f"| {max(_f(r, 'worst_error_flight_m') for r in done):.3f} "
            f"| {max(_f(r, 'worst_error_m') for r in done):.3f} "
            f"| {max(_f(r, 'peak_pitch_deg') for r in done):.1f} "
            f"| {sum(int(_f(r, 'beyond_limits')) for r in done)} "
            f"| {sum(int(_f(r, 'failed_solves')) for r in done)} "
            f"| {sum(r['status'] == STATUS_OK for r in done)}/{len(group)} "
            f"| {max(_f(r, 'top_surge_m_s') for r in done):.2f} |"
        )

    spec = campaign.spec
    lines = [
        f"{len(flown)} of {len(campaign.runs)} runs: controllers {', '.join(spec.controllers)} × "
        f"speeds {', '.join(f'{s:g}' for s in spec.speeds_m_s)} m/s × {len(spec.mismatch)} "
        f"mismatch sets × seeds {', '.join(map(str, spec.seeds))}; depth noise "
        f"{spec.depth_noise_m:g} m.",
        "",
        "By speed (every mismatch set and seed):",
        "",
        "| controller | speed m/s " + header,
        rule,
    ]
    for controller in spec.controllers:
        for speed in spec.speeds_m_s:
            group = [
                r for run, r in flown if run.controller == controller and run.speed_m_s == speed
            ]
            lines.append(f"| {controller} | {speed:g} " + cells(group))
    lines += [
        "",
        "By mismatch set (every speed above 0, every seed):",
        "",
        "| controller | mismatch " + header,
    ]
    lines.append(rule)
    for controller in spec.controllers:
        for name, factors in spec.mismatch.items():
            group = [
                r
                for run, r in flown
                if run.controller == controller and run.mismatch == name and run.speed_m_s > 0.0
            ]
            scales = ", ".join(f"{k} ×{v:g}" for k, v in factors.changed().items()) or "nominal"
            lines.append(f"| {controller} | {name} ({scales}) " + cells(group))
    errors = [(run, r) for run, r in flown if r["status"] == STATUS_ERROR]
    for run, r in errors:
        lines.append(
            f"- error: {run.controller} {run.speed_m_s:g} m/s {run.mismatch} seed "
            f"{run.seed}: {r['error']}"
        )
    return "\n".join(lines) + "\n"
