"""A campaign's report on disk: ``summary.md`` (its text from :mod:`.report`) and the figures, the
Pareto plot, each comparison row's traces and the before/after overlays (:func:`write_report`).

Drawn with matplotlib's Agg canvas directly (no pyplot, no display), like
:mod:`autopilot_tools.analysis.plot`.
Traces and overlays fly their runs again in-process (first seed): runs are deterministic but for
their wall-clock timings.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from autopilot.files import write_atomic
from autopilot.mavlink.mission_items import setpoints
from autopilot.runlog import Sample
from autopilot_tools.campaigns.report import (
    PARETO_X,
    PARETO_Y,
    Ranking,
    Setting,
    pareto_front,
    ranking,
    settings,
    summary_text,
)
from autopilot_tools.campaigns.results import CampaignRun
from autopilot_tools.campaigns.runner import fly
from autopilot_tools.campaigns.schema import CompareRow, Overlay
from autopilot_tools.campaigns.spec import Campaign, RunSpec

FIGURE_DPI = 120


LABEL_OFFSETS = ((6, 6), (6, -12), (-8, 10), (6, -24), (-8, -14))
"""Where successive comparison labels go (points), so that close ones do not overprint."""


def pareto_figure(
    all_settings: Sequence[Setting],
    rank: Ranking,
    picks: Sequence[tuple[CompareRow, Setting | None]],
    path: Path,
) -> None:
    """Overshoot against settling of every eligible setting, each study with its own front, the
    overall front in black, and the comparison rows ringed (also when not eligible)."""
    eligible = [s for s in all_settings if rank.eligible(s)]
    points = [(rank.value(s, PARETO_X), rank.value(s, PARETO_Y)) for s in eligible]
    fig = Figure(figsize=(9.0, 6.0), dpi=FIGURE_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    for colour, study in enumerate(dict.fromkeys(s.study for s in eligible)):
        mine = [p for p, s in zip(points, eligible, strict=True) if s.study == study]
        xy = np.array([p for p in mine if all(map(math.isfinite, p))])
        if len(xy):
            ax.scatter(xy[:, 0], xy[:, 1], s=18, alpha=0.6, color=f"C{colour}", label=study)
            own = np.array([mine[i] for i in pareto_front(mine)])
            ax.step(own[:, 0], own[:, 1], where="post", color=f"C{colour}", lw=0.8, alpha=0.8)
    front = pareto_front(points)
    if front:
        xy = np.array([points[i] for i in front])
        ax.step(xy[:, 0], xy[:, 1], where="post", color="black", lw=1.4, label="Pareto front")
    for n, (row, pick) in enumerate(picks):
        if pick is None:
            continue
        x, y = rank.value(pick, PARETO_X), rank.value(pick, PARETO_Y)
        if math.isfinite(x) and math.isfinite(y):
            offset = LABEL_OFFSETS[n % len(LABEL_OFFSETS)]
            ax.annotate(row.label, (x, y), xytext=offset, textcoords="offset points", fontsize=8)
            ax.scatter([x], [y], s=70, facecolors="none", edgecolors="black")
    where = ", ".join(rank.step)
    ax.set_xlabel(f"settling time, sum over set-points, worst of {where} (s)")
    ax.set_ylabel(f"overshoot, largest over set-points, worst of {where} (m)")
    ax.set_title("eligible settings; thin lines: each study's front; rings: comparison rows")
    ax.grid(True, color="0.9")
    ax.legend(fontsize="small")
    fig.savefig(path, format="png")


def traces_figure(
    picks: Sequence[tuple[CompareRow, Setting | None]], scenario: str, path: Path
) -> None:
    """Each comparison row flying one scenario (first seed), one row of panels each, side by
    side: true depth and set-point; front and rear thrust with the limits (17); the moves with
    the limits (18)."""
    flown: list[tuple[str, list[Sample], RunSpec]] = []
    for row, pick in picks:
        if pick is not None and pick.runs.get(scenario):
            spec = pick.runs[scenario][0]
            flown.append((row.label, fly(spec)[0], spec))
    if not flown:
        return
    fig = Figure(figsize=(15.0, 1.9 * len(flown) + 0.8), dpi=FIGURE_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(flown), 3, sharex=True, squeeze=False)
    for (label, samples, spec), (depth_ax, u_ax, du_ax) in zip(flown, axes, strict=True):
        t = np.array([s.t_s for s in samples])
        depth_ax.plot(t, [s.true_depth_m for s in samples], color="tab:red", lw=1.0)
        depth_ax.step(
            t, [s.depth_ref_m for s in samples], where="post", color="black", ls="--", lw=0.9
        )
        depth_ax.invert_yaxis()
        depth_ax.set_ylabel(f"{label}\ndepth (m)")
        for ax, prefix in ((u_ax, "u"), (du_ax, "du")):
            ax.plot(t, [getattr(s, f"{prefix}_rear_n") for s in samples], lw=0.6, label="rear")
            ax.plot(t, [getattr(s, f"{prefix}_front_n") for s in samples], lw=0.6, label="front")
        lim = spec.design.limits
        for value in {*lim.u_min_n, *lim.u_max_n}:
            u_ax.axhline(value, color="0.35", ls="--", lw=0.9)
        for value in {*lim.du_min_n, *lim.du_max_n}:
            du_ax.axhline(value, color="0.35", ls="--", lw=0.9)
        u_ax.set_ylabel("u (N)")
        du_ax.set_ylabel("Δu (N/sample)")
        for step in spec.plant.simulator.buoyancy_steps:
            for ax in (depth_ax, u_ax, du_ax):
                ax.axvline(step.time_s, color="tab:red", lw=0.8, alpha=0.5)
        for ax in (depth_ax, u_ax, du_ax):
            ax.grid(True, color="0.9")
    axes[0][1].legend(fontsize="small", ncols=2, loc="upper right")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.suptitle(
        f"{scenario}: each comparison row, first seed (red vertical lines: buoyancy steps; "
        "dashed: set-point and limits)"
    )
    fig.savefig(path, format="png")


def overlay_figure(
    overlay: Overlay, picks: Sequence[tuple[CompareRow, Setting | None]], path: Path
) -> None:
    """Before (dashed) and after (solid) of each pair on one scenario, first seed: true depth
    with the set-point's band, and the total thrust T_f + T_r."""
    chosen = {row.label: pick for row, pick in picks}
    fig = Figure(figsize=(10.0, 6.5), dpi=FIGURE_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    depth_ax, thrust_ax = fig.subplots(2, 1, sharex=True)
    drawn = None
    for colour, pair in enumerate(overlay.pairs):
        for style, label in zip(("--", "-"), pair, strict=True):
            pick = chosen.get(label)
            if pick is None or not pick.runs.get(overlay.scenario):
                continue
            spec = pick.runs[overlay.scenario][0]
            samples = [s for s in fly(spec)[0] if overlay.start_s <= s.t_s <= overlay.end_s]
            if not samples:
                continue
            if drawn is None or len(samples) > len(drawn[0]):
                drawn = (samples, spec)  # the longest run draws the band
            times = [s.t_s for s in samples]
            kwargs = {"color": f"C{colour}", "ls": style, "lw": 1.1, "label": label}
            depth_ax.plot(times, [s.true_depth_m for s in samples], **kwargs)
            thrust_ax.plot(times, [s.u_front_n + s.u_rear_n for s in samples], **kwargs)
    if drawn is None:
        return
    samples, spec = drawn
    t = np.array([s.t_s for s in samples])
    ref = np.array([s.depth_ref_m for s in samples])
    band = next((sp.band_m for sp in setpoints(spec.mission)), 0.2)
    depth_ax.fill_between(t, ref - band, ref + band, color="0.9", label=f"±{band:g} m band")
    depth_ax.step(t, ref, where="post", color="black", ls=":", lw=1.0)
    lim = spec.design.limits
    for value in {sum(lim.u_min_n), sum(lim.u_max_n)}:
        thrust_ax.axhline(value, color="0.35", ls="--", lw=0.9)
    for step in spec.plant.simulator.buoyancy_steps:
        if overlay.start_s <= step.time_s <= overlay.end_s:
            for ax in (depth_ax, thrust_ax):
                ax.axvline(step.time_s, color="tab:red", lw=0.8, alpha=0.6)
    depth_ax.invert_yaxis()
    depth_ax.set_ylabel("true depth (m, down +)")
    thrust_ax.set_ylabel("T_f + T_r (N)")
    thrust_ax.set_xlabel("time (s)")
    depth_ax.legend(fontsize="small", ncols=2)
    for ax in (depth_ax, thrust_ax):
        ax.grid(True, color="0.9")
    fig.suptitle(f"{overlay.scenario}: before (dashed) and after (solid), first seed")
    fig.savefig(path, format="png")


def write_report(
    campaign: Campaign, result: CampaignRun, out_dir: Path, machine: str
) -> tuple[str, list[Path]]:
    """Write summary.md, pareto.png and the trace figures; returns the summary text and the
    files written."""
    all_settings = settings(campaign, result.rows)
    text, picks = summary_text(campaign, result, all_settings, machine)
    written = [out_dir / "summary.md", out_dir / "pareto.png"]
    write_atomic(written[0], text.encode("utf-8"))
    pareto_figure(all_settings, ranking(campaign), picks, written[1])
    drawn = campaign.spec.report.trace_rows
    by_label = {row.label: (row, pick) for row, pick in picks}
    traced = [by_label[label] for label in drawn] if drawn else list(picks)
    for scenario in campaign.spec.report.traces:
        written.append(out_dir / f"traces_{scenario}.png")
        traces_figure(traced, scenario, written[-1])
    for overlay in campaign.spec.report.overlays:
        written.append(out_dir / f"overlay_{overlay.name}.png")
        overlay_figure(overlay, picks, written[-1])
    return text, written
