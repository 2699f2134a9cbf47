"""Per-set-point figures of a run log, printed beside what the paper reports for its tank test.

Pure functions over a sequence of :class:`autopilot.runlog.Sample`, so the offline loop, the
service (which writes the same run log) and a demo all summarise the same way. A *segment* is a
run of consecutive samples with the same ``mission_seq`` (samples outside a mission, seq −1,
belong to none). Per segment, depth positive down:

* **overshoot** (m): how far the measured depth went beyond the set-point in the direction of
  travel, from the previous set-point (or the depth at the segment start) towards this one;
  NaN when the segment is no step (start already within the band);
* **in band after** (s): time from the segment start until the depth enters the ±band for
  good, that is the first sample after which it never leaves again; None if it ends outside;
* **peak u**, **min u** (N) over both thrusters; **peak |Δu|** (N per sample);
* **on limit**: the share of samples with any thruster on an amplitude limit (17) or a rate
  limit (18) of the given :class:`~autopilot.config.control.Limits`, to ``LIMIT_TOL_N``;
* **hold error** (m): the mean of (depth − set-point) over the last ``HOLD_WINDOW_S`` of the
  segment, of the measured depth and of the simulator's true depth (NaN on a real board).

The paper's figures (section 4, Figs. 4–6) are in ``PAPER_FIGURES``, keyed by the Table 2
tuning name and the step (from, to) of the tank test 1 → 3 → 2 m.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from autopilot.config.control import Limits, Tuning
from autopilot.core.vehicle.mission import DEFAULT_BAND_M
from autopilot.runlog import Sample

HOLD_WINDOW_S = 20.0
"""The end of each hold over which the steady depth error is averaged."""
LIMIT_TOL_N = 1e-6
"""A thrust or move within this of a limit counts as on it (OSQP's eps_abs in the config)."""
TIME_TOL_S = 1e-6
"""Sample times are k·h in floating point; window edges allow this much rounding."""
STEP_MATCH_TOL_M = 0.05
"""A segment matches a paper step when its from and to depths are this close."""


@dataclass(frozen=True)
class SegmentSummary:
    """The figures of one set-point (one ``mission_seq`` segment)."""

    seq: int
    setpoint_m: float
    from_m: float
    """The previous set-point, or for the first segment the measured depth at its start."""
    start_s: float
    duration_s: float
    """From the first to the last sample of the segment."""
    overshoot_m: float
    settle_s: float | None
    peak_u_n: float
    min_u_n: float
    peak_du_n: float
    on_limit_share: float
    hold_error_m: float
    hold_error_true_m: float
    samples: int

    @property
    def descending(self) -> bool:
        return self.setpoint_m > self.from_m


@dataclass(frozen=True)
class PaperFigure:
    """One thing section 4 reports about a step of the tank test; ``tuning`` None: all of them."""

    tuning: str | None
    from_m: float
    to_m: float
    says: str


PAPER_FIGURES = (
    PaperFigure("conservative", 0.0, 1.0, "overshoot 0.15 m, the smallest (r_w = 8)"),
    PaperFigure("conservative", 1.0, 3.0, "overshoot 0.382 m, the largest (r_w = 8)"),
    PaperFigure("aggressive", 1.0, 3.0, "reaches 10 N and 2 N/sample"),
    PaperFigure("aggressive", 1.0, 3.0, "settles in about 25 s, about half the others"),
    PaperFigure(None, 3.0, 2.0, "minimum thrust active while ascending"),
)


def segments(samples: Iterable[Sample]) -> list[list[Sample]]:
    """Split a run log into runs of consecutive samples with the same mission_seq (≥ 0).

    Samples outside a mission (seq −1) belong to no run and end the one before them.
    """
    runs: list[list[Sample]] = []
    previous: int | None = None
    for sample in samples:
        if sample.mission_seq >= 0:
            if sample.mission_seq == previous:
                runs[-1].append(sample)
            else:
                runs.append([sample])
        previous = sample.mission_seq
    return runs


def _metres(value_m: float) -> str:
    """A depth to the centimetre, never "-0.00" (a start a millimetre above the surface)."""
    return f"{value_m:.2f}" if round(value_m, 2) != 0.0 else "0.00"


def overshoot_m(depth_m: Sequence[float], setpoint_m: float, from_m: float, band_m: float) -> float:
    """Largest excursion beyond the set-point in the direction of travel: ≥ 0, NaN if no step."""
    if abs(setpoint_m - from_m) <= band_m:
        return math.nan
    direction = 1.0 if setpoint_m > from_m else -1.0
    beyond = direction * (np.asarray(depth_m, dtype=float) - setpoint_m)
    return max(0.0, float(np.max(beyond)))


def settle_time_s(
    t_s: Sequence[float], depth_m: Sequence[float], setpoint_m: float, band_m: float
) -> float | None:
    """Time from t_s[0] until the depth enters ±band_m of the set-point and never leaves."""
    outside = np.nonzero(np.abs(np.asarray(depth_m, dtype=float) - setpoint_m) > band_m)[0]
    if len(outside) == 0:
        return 0.0
    last_out = int(outside[-1])
    if last_out == len(t_s) - 1:
        return None
    return t_s[last_out + 1] - t_s[0]


def limit_share(samples: Sequence[Sample], limits: Limits, tol_n: float = LIMIT_TOL_N) -> float:
    """Share of samples with a thruster on an amplitude (17) or rate (18) limit."""
    u = np.array([(s.u_front_n, s.u_rear_n) for s in samples], dtype=float)
    du = np.array([(s.du_front_n, s.du_rear_n) for s in samples], dtype=float)
    on = (
        (np.abs(u - np.array(limits.u_min_n)) <= tol_n)
        | (np.abs(u - np.array(limits.u_max_n)) <= tol_n)
        | (np.abs(du - np.array(limits.du_min_n)) <= tol_n)
        | (np.abs(du - np.array(limits.du_max_n)) <= tol_n)
    )
    return float(np.mean(on.any(axis=1)))


def hold_error_m(samples: Sequence[Sample], window_s: float = HOLD_WINDOW_S) -> tuple[float, float]:
    """Mean (depth − set-point) over the last window_s of the samples: (measured, true)."""
    end_s = samples[-1].t_s
    tail = [s for s in samples if s.t_s > end_s - window_s + TIME_TOL_S]
    measured = float(np.mean([s.depth_m - s.depth_ref_m for s in tail]))
    true = [s.true_depth_m - s.depth_ref_m for s in tail if not math.isnan(s.true_depth_m)]
    return measured, float(np.mean(true)) if true else math.nan


def summarise_segment(
    samples: Sequence[Sample],
    from_m: float,
    limits: Limits,
    band_m: float = DEFAULT_BAND_M,
    window_s: float = HOLD_WINDOW_S,
) -> SegmentSummary:
    """The figures of one segment (all samples with one mission_seq, in time order)."""
    if not samples:
        raise ValueError("a segment needs at least one sample")
    t = [s.t_s for s in samples]
    depth = [s.depth_m for s in samples]
    setpoint = samples[0].depth_ref_m
    u = [v for s in samples for v in (s.u_front_n, s.u_rear_n)]
    du = [abs(v) for s in samples for v in (s.du_front_n, s.du_rear_n)]
    measured, true = hold_error_m(samples, window_s)
    return SegmentSummary(
        seq=samples[0].mission_seq,
        setpoint_m=setpoint,
        from_m=from_m,
        start_s=t[0],
        duration_s=t[-1] - t[0],
        overshoot_m=overshoot_m(depth, setpoint, from_m, band_m),
        settle_s=settle_time_s(t, depth, setpoint, band_m),
        peak_u_n=max(u),
        min_u_n=min(u),
        peak_du_n=max(du),
        on_limit_share=limit_share(samples, limits),
        hold_error_m=measured,
        hold_error_true_m=true,
        samples=len(samples),
    )


def summarise(
    samples: Iterable[Sample],
    limits: Limits,
    bands_m: Mapping[int, float] | None = None,
    window_s: float = HOLD_WINDOW_S,
) -> tuple[SegmentSummary, ...]:
    """Every segment of a run log; ``bands_m`` maps mission_seq to its band (default 0.2 m)."""
    bands = bands_m or {}
    result: list[SegmentSummary] = []
    for run in segments(samples):
        from_m = result[-1].setpoint_m if result else run[0].depth_m
        band = bands.get(run[0].mission_seq, DEFAULT_BAND_M)
        result.append(summarise_segment(run, from_m, limits, band, window_s))
    return tuple(result)


def paper_says(tuning: str | None, segment: SegmentSummary) -> list[str]:
    """What section 4 reports for this tuning on this step of the tank test."""
    return [
        f.says
        for f in PAPER_FIGURES
        if (f.tuning is None or f.tuning == tuning)
        and abs(f.from_m - segment.from_m) <= STEP_MATCH_TOL_M
        and abs(f.to_m - segment.setpoint_m) <= STEP_MATCH_TOL_M
    ]


def _num(value: float | None, width: int, digits: int, sign: bool = False) -> str:
    if value is None or math.isnan(value):
        return f"{'—':>{width}}"
    return f"{value:>{'+' if sign else ''}{width}.{digits}f}"


HEADER = (
    f"{'seq':>3} {'step m':>11} {'overshoot':>9} {'in band':>8} {'peak u':>7} {'min u':>6}"
    f" {'peak|Δu|':>8} {'on limit':>8} {'err 20 s meas/true':>19}  paper (section 4)\n"
    f"{'':>3} {'':>11} {'m':>9} {'after s':>8} {'N':>7} {'N':>6}"
    f" {'N/sample':>8} {'%':>8} {'mm':>19}"
)


def format_summary(
    summary: Sequence[SegmentSummary], tuning: str | None = None, params: Tuning | None = None
) -> str:
    """A table of the segments, each beside what the paper reports for it."""
    lines = []
    if tuning is not None:
        detail = f" (Np = {params.np}, Nc = {params.nc}, r_w = {params.r_w:g})" if params else ""
        lines.append(f"tuning {tuning}{detail}")
    lines.append(HEADER)
    for s in summary:
        step = f"{_metres(s.from_m)} → {_metres(s.setpoint_m)}"
        error = (
            f"{_num(s.hold_error_m * 1e3, 6, 1, sign=True)} /"
            f"{_num(s.hold_error_true_m * 1e3, 6, 1, sign=True)}"
        )
        lines.append(
            f"{s.seq:>3} {step:>11} {_num(s.overshoot_m, 9, 3)} {_num(s.settle_s, 8, 1)}"
            f" {_num(s.peak_u_n, 7, 2)} {_num(s.min_u_n, 6, 2)} {_num(s.peak_du_n, 8, 2)}"
            f" {_num(100.0 * s.on_limit_share, 8, 1)} {error:>19}  "
            + "; ".join(paper_says(tuning, s))
        )
    return "\n".join(line.rstrip() for line in lines)


def format_comparison(runs: Mapping[str, Sequence[SegmentSummary]]) -> str:
    """Overshoot and time into the band per step, one column per tuning, for the trends."""
    names = list(runs)
    steps = max((len(v) for v in runs.values()), default=0)
    lines = [f"{'step m':>11} {'':>18}" + "".join(f"{n:>14}" for n in names)]
    for i in range(steps):
        first = next(v[i] for v in runs.values() if len(v) > i)
        step = f"{_metres(first.from_m)} → {_metres(first.setpoint_m)}"
        for label, field in (("overshoot m", "overshoot_m"), ("in band after s", "settle_s")):
            cells = "".join(
                _num(getattr(v[i], field), 14, 3 if field == "overshoot_m" else 1)
                if len(v) > i
                else f"{'':>14}"
                for v in runs.values()
            )
            lines.append(f"{step:>11} {label:>18}{cells}")
            step = ""
    return "\n".join(lines)
