"""The paper's Figs. 4–6 drawn from a run log: depth, pitch, thrust u and its moves Δu, as PNG,
with the forward speed beside them.

Panels over time, sharing the time axis:

1. depth with its set-point (the depth axis increases downward, z positive down), and the
   simulator's true depth when the log has it;
2. pitch (degrees, positive nose-up) with its set-point;
3. thrust u of the front and rear thrusters (N) with the amplitude limits (17) dashed;
4. the moves Δu (N per sample) with the rate limits (18) dashed;
5. when the vehicle moved or was asked to, the forward speed through the water: its set-point
   (``speed_ref_m_s``) and the surge speed estimate (``surge_m_s``); a hovering run has none;
6. only when the run log has them (:data:`FIN_COLUMN`, :data:`PROPELLER_COLUMN`): the
   sternplanes' angle (degrees) and the propeller's thrust (N, right axis).

Set-point changes (a new ``mission_seq``) are marked by thin vertical lines. Drawn with
matplotlib's Agg canvas directly (no pyplot, no display, no global backend switch).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from autopilot.config.control import Limits
from autopilot.runlog import Sample

FIGURE_SIZE_IN = (10.0, 10.0)
PANEL_HEIGHT_IN = 2.5
"""Each panel past the paper's four adds this much height."""
FIN_COLUMN = "fin_angle_rad"
"""The run log's sternplane angle, rad (positive as the vehicle model defines it)."""
PROPELLER_COLUMN = "propeller_thrust_n"
"""The run log's propeller thrust, N (positive ahead)."""
FIN_COLOUR = "tab:green"
PROPELLER_COLOUR = "tab:purple"
DPI = 120
MEASURED_COLOUR = "tab:blue"
TRUE_COLOUR = "tab:red"
FRONT_COLOUR = "tab:blue"
REAR_COLOUR = "tab:orange"
LIMIT_COLOUR = "0.35"
SETPOINT_COLOUR = "black"


def _column(samples: Sequence[Sample], name: str) -> np.ndarray:
    return np.array([getattr(s, name) for s in samples], dtype=float)


def _optional(samples: Sequence[Sample], name: str) -> np.ndarray | None:
    """A column the run log may lack (a vehicle without that actuator): None when it does, or
    when it holds no value."""
    if not hasattr(samples[0], name):
        return None
    values = _column(samples, name)
    return None if np.all(np.isnan(values)) else values


def _tracking(
    ax: Axes, t: np.ndarray, measured: np.ndarray, true: np.ndarray, setpoint: np.ndarray
) -> None:
    """One output: measured (thin, it carries the sensor noise), true if known, set-point."""
    ax.plot(t, measured, color=MEASURED_COLOUR, lw=0.7, alpha=0.8, label="measured")
    if not np.all(np.isnan(true)):
        ax.plot(t, true, color=TRUE_COLOUR, lw=1.1, label="true (simulator)")
    ax.step(t, setpoint, where="post", color=SETPOINT_COLOUR, ls="--", lw=1.2, label="set-point")


def figure(
    samples: Sequence[Sample], limits: Limits | None = None, title: str | None = None
) -> Figure:
    """The four panels of Figs. 4–6 for one run, the speed's when the vehicle moved or was asked
    to, and the fins' and propeller's when logged; ``limits`` adds the dashed limit lines."""
    if not samples:
        raise ValueError("a run log with no samples has nothing to plot")
    t = _column(samples, "t_s")
    fins, propeller = _optional(samples, FIN_COLUMN), _optional(samples, PROPELLER_COLUMN)
    moving = any(
        np.nanmax(np.abs(_column(samples, name)), initial=0.0) > 0.0
        for name in ("speed_ref_m_s", "surge_m_s")
    )  # a hovering run's speed panel would be a flat zero
    extra = int(moving or fins is not None or propeller is not None)
    extra += int(fins is not None or propeller is not None)
    count = 4 + extra
    width, height = FIGURE_SIZE_IN
    size = (width, height + PANEL_HEIGHT_IN * (count - 4))
    fig = Figure(figsize=size, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(count, 1, sharex=True)
    depth_ax, pitch_ax, u_ax, du_ax = axes[:4]

    _tracking(
        depth_ax,
        t,
        _column(samples, "depth_m"),
        _column(samples, "true_depth_m"),
        _column(samples, "depth_ref_m"),
    )
    depth_ax.invert_yaxis()
    depth_ax.set_ylabel("depth (m, down +)")
    depth_ax.legend(loc="lower right", fontsize="small")
    _tracking(
        pitch_ax,
        t,
        np.degrees(_column(samples, "pitch_rad")),
        np.degrees(_column(samples, "true_pitch_rad")),
        np.degrees(_column(samples, "pitch_ref_rad")),
    )
    pitch_ax.set_ylabel("pitch (°, nose-up +)")
    pitch_ax.legend(loc="upper right", fontsize="small", ncols=3)

    for ax, prefix, unit in ((u_ax, "u", "u (N)"), (du_ax, "du", "Δu (N per sample)")):
        # Rear first, so the front thruster (which needs less thrust at hover) stays visible.
        ax.plot(t, _column(samples, f"{prefix}_rear_n"), color=REAR_COLOUR, lw=0.9, label="rear")
        ax.plot(t, _column(samples, f"{prefix}_front_n"), color=FRONT_COLOUR, lw=0.9, label="front")
        ax.set_ylabel(unit)
    if limits is not None:
        _limit_lines(u_ax, (*limits.u_min_n, *limits.u_max_n), "limits (17)")
        _limit_lines(du_ax, (*limits.du_min_n, *limits.du_max_n), "limits (18)")
        # Room around the limits, so a signal running along one stays visible.
        u_ax.set_ylim(min(0.0, *limits.u_min_n) - 0.5, max(limits.u_max_n) + 1.5)
        du_ax.set_ylim(min(limits.du_min_n) - 0.5, max(limits.du_max_n) + 1.0)
    u_ax.legend(loc="upper right", fontsize="small", ncols=3)
    du_ax.legend(loc="upper right", fontsize="small", ncols=3)
    if count >= 5:
        _speed(axes[4], t, samples)
    if count == 6:
        _actuators(axes[5], t, fins, propeller)
    axes[-1].set_xlabel("time (s)")

    changes = t[1:][np.diff(_column(samples, "mission_seq")) != 0]
    for ax in axes:
        for change in changes:
            ax.axvline(change, color="0.75", lw=0.8, zorder=0)
        ax.grid(True, color="0.9")
        ax.set_xlim(t[0], t[-1])
    if title:
        fig.suptitle(title)
    return fig


def _speed(ax: Axes, t: np.ndarray, samples: Sequence[Sample]) -> None:
    ax.plot(t, _column(samples, "surge_m_s"), color=MEASURED_COLOUR, lw=0.9, label="surge")
    reference = _column(samples, "speed_ref_m_s")
    ax.step(t, reference, where="post", color=SETPOINT_COLOUR, ls="--", lw=1.2, label="set-point")
    ax.set_ylabel("speed (m/s)")
    ax.legend(loc="upper right", fontsize="small", ncols=2)


def _actuators(
    ax: Axes, t: np.ndarray, fins: np.ndarray | None, propeller: np.ndarray | None
) -> None:
    """The sternplanes' angle, and the propeller's thrust on its own axis."""
    if fins is not None:
        ax.plot(t, np.degrees(fins), color=FIN_COLOUR, lw=0.9, label="sternplanes")
        ax.set_ylabel("sternplanes (°)")
        ax.legend(loc="upper left", fontsize="small")
    if propeller is not None:
        right = ax.twinx() if fins is not None else ax
        right.plot(t, propeller, color=PROPELLER_COLOUR, lw=0.9, label="propeller")
        right.set_ylabel("propeller (N)")
        right.legend(loc="upper right", fontsize="small")


def _limit_lines(ax: Axes, values: tuple[float, ...], label: str) -> None:
    distinct = sorted({v for v in values if math.isfinite(v)})
    for i, value in enumerate(distinct):
        ax.axhline(value, color=LIMIT_COLOUR, ls="--", lw=1.0, label=label if i == 0 else None)


def write_png(
    samples: Sequence[Sample],
    path: str | Path,
    limits: Limits | None = None,
    title: str | None = None,
) -> Path:
    """Draw the run and save it as PNG at ``path``; returns the path."""
    out = Path(path)
    figure(samples, limits, title).savefig(out, format="png")
    return out
