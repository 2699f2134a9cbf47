"""The logs cut into the segments the fit re-simulates: submerged stretches of regular samples, each
with the initial state it starts from."""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from autopilot.config import VehicleConfig
from autopilot_tools.identify import FitOptions, IdentifyError
from autopilot_tools.identify.logs import Run
from autopilot_tools.identify.model import (
    Segments,
    coarsen,
    substep_thrust,
)

Array = npt.NDArray[np.float64]
DT_TOL = 0.05
"""Sample intervals within this fraction of the nominal one are regular."""


def make_segments(
    runs: Sequence[Run], config: VehicleConfig, options: FitOptions
) -> tuple[Segments, dict[str, str]]:
    """Cut the runs into segments the fit can use; also say which runs gave none and why."""
    steps = {float(np.median(np.diff(r.t_s))) for r in runs if len(r.t_s) > 1}
    if not steps:
        raise IdentifyError("no run has two samples")
    h = min(steps)
    if any(abs(s - h) > DT_TOL * h for s in steps):
        raise IdentifyError(
            "the runs have different sample periods "
            f"({', '.join(f'{s:g}' for s in sorted(steps))} s); fit them separately"
        )
    longest = max(2, round(options.segment_s / h) + 1)
    shortest = max(2, round(options.min_segment_s / h) + 1)
    max_depth = config.failsafe.max_depth_m
    pieces: list[tuple[int, int, int]] = []
    thrusts: list[Array] = []
    excluded: dict[str, str] = {}
    for index, run in enumerate(runs):
        measured = _use_measured(run, options.thrust)
        thrust = substep_thrust(run, config, measured)
        thrusts.append(thrust)
        depth = run.depth_m
        good_row = (
            np.isfinite(depth)
            & np.isfinite(run.pitch_rad)
            & (depth > options.surface_margin_m)
            & (depth < max_depth)
        )
        regular = np.abs(np.diff(run.t_s) - h) <= DT_TOL * h
        good_interval = good_row[:-1] & good_row[1:] & regular
        good_interval &= np.all(np.isfinite(thrust), axis=(1, 2))
        found = 0
        for first, last in _stretches(good_interval):
            rows = last - first + 1  # intervals first..last-1 → rows first..last
            count = math.ceil((rows - 1) / (longest - 1))
            bounds = np.linspace(first, last, count + 1).round().astype(int)
            for a, b in itertools.pairwise(bounds):
                if b - a + 1 >= shortest:
                    pieces.append((index, int(a), int(b - a + 1)))
                    found += 1
        if not found:
            excluded[run.name] = (
                f"no stretch of {options.min_segment_s:g} s below "
                f"{options.surface_margin_m:g} m with regular samples and known thrust"
            )
    if not pieces:
        raise IdentifyError(
            "no run has a segment to fit: " + "; ".join(f"{k}: {v}" for k, v in excluded.items())
        )
    length = max(n for _, _, n in pieces)
    n_sub = options.substeps or config.simulator.substeps
    thrusts = [coarsen(t, n_sub) for t in thrusts]
    n_sub = thrusts[0].shape[1]
    count = len(pieces)
    t = np.full((count, length), math.nan)
    thrust_n = np.zeros((count, length - 1, n_sub, 2))
    measured_out = np.full((count, length, 3), math.nan)
    for s, (index, start, n) in enumerate(pieces):
        run = runs[index]
        span = slice(start, start + n)
        t[s, :n] = run.t_s[span]
        thrust_n[s, : n - 1] = thrusts[index][start : start + n - 1]
        measured_out[s, :n, 0] = run.depth_m[span]
        measured_out[s, :n, 1] = run.pitch_rad[span]
        measured_out[s, :n, 2] = run.pitch_rate_rad_s[span]
    segments = Segments(
        run_index=np.array([p[0] for p in pieces]),
        start=np.array([p[1] for p in pieces]),
        length=np.array([p[2] for p in pieces]),
        t_s=t,
        thrust_n=thrust_n,
        measured=measured_out,
        rows=np.isfinite(measured_out),
        ballast_n=np.array([runs[p[0]].ballast_n for p in pieces]),
        dt_s=h,
    )
    return segments, excluded


def _use_measured(run: Run, choice: str) -> bool:
    if choice == "commanded":
        return False
    if choice == "measured":
        if run.measured_rpm is None:
            raise IdentifyError(f"{run.name}: --thrust measured, but the log has no ESC rpm")
        return True
    return run.measured_rpm is not None


def _stretches(good: npt.NDArray[np.bool_]) -> list[tuple[int, int]]:
    """(first row, last row) of each run of consecutive good intervals."""
    out = []
    k, n = 0, len(good)
    while k < n:
        if not good[k]:
            k += 1
            continue
        j = k
        while j < n and good[j]:
            j += 1
        out.append((k, j))  # intervals k..j-1 join rows k..j
        k = j
    return out


def initial_states(segments: Segments) -> Array:
    """Each segment's (z, w, θ, q) from a straight line through its first second of data."""
    x0 = np.zeros((segments.count, 4))
    window = min(11, int(segments.length.min()))
    t = np.arange(window) * segments.dt_s
    for s in range(segments.count):
        depth = segments.measured[s, :window, 0]
        pitch = segments.measured[s, :window, 1]
        w, z = np.polyfit(t, depth, 1)
        q, theta = np.polyfit(t, pitch, 1)
        rate = segments.measured[s, :3, 2]
        if np.all(np.isfinite(rate)):
            q = float(np.mean(rate))
        x0[s] = (z, w, theta, q)
    return x0
