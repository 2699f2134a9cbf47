"""Measured against re-simulated depth and pitch, one column per run, like the paper's figures.

Rows: depth (axis increasing downward, z positive down), pitch (degrees, nose-up positive), the
logged thrust that drove the re-simulation, and the residuals. Each segment is re-simulated from
its fitted initial state (dots); stretches left out of the fit (near the surface, gaps) show the
measurement only. Drawn on matplotlib's Agg canvas (no pyplot, no display).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from autopilot_tools.identify.model import INDEX
from autopilot_tools.identify.results import FitResult

COLUMN_WIDTH_IN = 7.0
HEIGHT_IN = 10.0
DPI = 80
MEASURED = "tab:blue"
MODEL = "tab:red"
FRONT = "tab:blue"
REAR = "tab:orange"


def figure(result: FitResult, title: str | None = None) -> Figure:
    runs = result.runs
    fig = Figure(figsize=(COLUMN_WIDTH_IN * len(runs), HEIGHT_IN), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(4, len(runs), sharex="col", squeeze=False)
    s = result.segments
    offset = float(result.parameters[INDEX["pitch_offset_rad"]])
    for r, run in enumerate(runs):
        depth_ax, pitch_ax, thrust_ax, residual_ax = axes[:, r]
        depth_ax.plot(run.t_s, run.depth_m, color=MEASURED, lw=0.6, alpha=0.7, label="measured")
        pitch_ax.plot(
            run.t_s, np.degrees(run.pitch_rad), color=MEASURED, lw=0.6, alpha=0.7, label="measured"
        )
        pitch_residual_ax = residual_ax.twinx()
        first = True
        for k in np.nonzero(s.run_index == r)[0]:
            n = int(s.length[k])
            t = s.t_s[k, :n]
            z = result.states[k, :n, 0]
            theta = result.states[k, :n, 2] + offset
            label = "re-simulated" if first else None
            depth_ax.plot(t, z, color=MODEL, lw=1.1, label=label)
            depth_ax.plot(t[:1], z[:1], "o", color=MODEL, ms=2.5)
            pitch_ax.plot(t, np.degrees(theta), color=MODEL, lw=1.1, label=label)
            thrust = s.thrust_n[k, : n - 1].mean(axis=1)
            thrust_ax.plot(
                t[:-1], thrust[:, 1], color=REAR, lw=0.8, label="rear" if first else None
            )
            thrust_ax.plot(
                t[:-1], thrust[:, 0], color=FRONT, lw=0.8, label="front" if first else None
            )
            residual_ax.plot(
                t,
                100.0 * (s.measured[k, :n, 0] - z),
                color=MEASURED,
                lw=0.5,
                label="depth (cm)" if first else None,
            )
            pitch_residual_ax.plot(
                t,
                np.degrees(s.measured[k, :n, 1] - theta),
                color=MODEL,
                lw=0.5,
                alpha=0.7,
                label="pitch (°)" if first else None,
            )
            first = False
        depth_ax.invert_yaxis()
        depth_ax.set_title(Path(run.name).name, fontsize="medium")
        depth_ax.set_ylabel("depth (m, down +)")
        pitch_ax.set_ylabel("pitch (°, nose-up +)")
        thrust_ax.set_ylabel("thrust (N, down +)")
        residual_ax.set_ylabel("depth residual (cm)", color=MEASURED)
        pitch_residual_ax.set_ylabel("pitch residual (°)", color=MODEL)
        residual_ax.set_xlabel("time (s)")
        for ax in (depth_ax, pitch_ax, thrust_ax):
            ax.legend(loc="upper right", fontsize="small", ncols=2)
            ax.grid(True, color="0.9")
        residual_ax.grid(True, color="0.9")
        residual_ax.set_xlim(run.t_s[0], run.t_s[-1])
    if title:
        fig.suptitle(title)
    return fig


def write_png(result: FitResult, path: str | Path, title: str | None = None) -> Path:
    out = Path(path)
    figure(result, title).savefig(out, format="png")
    return out
