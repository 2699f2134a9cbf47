"""The run-log summary against hand-built samples whose figures are known, and the plot."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from autopilot.config import VehicleConfig
from autopilot.config.control import Limits
from autopilot.runlog import Sample
from autopilot_tools.analysis.plot import figure, write_png
from autopilot_tools.analysis.summary import (
    HOLD_WINDOW_S,
    LIMIT_TOL_N,
    format_comparison,
    format_summary,
    hold_error_m,
    limit_share,
    overshoot_m,
    paper_says,
    segments,
    settle_time_s,
    summarise,
)

EXACT = 1e-12
"""The figures are sums and maxima of the numbers below: exact up to rounding."""
BAND_M = 0.2
LIMITS = Limits(
    u_min_n=(0.7, 0.7), u_max_n=(10.0, 10.0), du_min_n=(-2.0, -2.0), du_max_n=(2.0, 2.0)
)
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
SMALLEST_PNG_BYTES = 20_000
"""Four panels with text and lines are far larger; an empty canvas is a few kB."""


def sample(t_s: float, depth_m: float, ref_m: float, seq: int = 0, **changes: object) -> Sample:
    values: dict[str, object] = {
        "t_s": t_s,
        "depth_m": depth_m,
        "pitch_rad": 0.0,
        "depth_ref_m": ref_m,
        "pitch_ref_rad": 0.0,
        "u_front_n": 2.0,
        "u_rear_n": 2.0,
        "du_front_n": 0.0,
        "du_rear_n": 0.0,
        "rpm_front": 650.0,
        "rpm_rear": 650.0,
        "solve_us": 20.0,
        "solver_status": "solved",
        "mission_seq": seq,
    }
    values.update(changes)
    return Sample(**values)  # type: ignore[arg-type]


def test_segments_are_runs_of_one_mission_seq_and_gaps_end_them() -> None:
    seqs = [0, 0, 1, 1, -1, -1, 1, 2]
    runs = segments(sample(float(i), 1.0, 1.0, seq) for i, seq in enumerate(seqs))
    assert [[s.t_s for s in run] for run in runs] == [[0, 1], [2, 3], [6], [7]]


def test_overshoot_is_measured_beyond_the_set_point_in_the_direction_of_travel() -> None:
    descent = [0.0, 0.5, 1.1, 1.25, 1.05, 1.0]
    assert overshoot_m(descent, 1.0, 0.0, BAND_M) == pytest.approx(0.25, abs=EXACT)
    ascent = [3.0, 2.5, 1.9, 1.8, 2.05, 2.0]
    assert overshoot_m(ascent, 2.0, 3.0, BAND_M) == pytest.approx(0.2, abs=EXACT)
    # Going the other way past the start is not overshoot.
    assert overshoot_m([1.0, 0.9, 1.5, 2.0], 2.0, 1.0, BAND_M) == 0.0
    assert math.isnan(overshoot_m([1.0, 1.3], 1.1, 1.0, BAND_M)), "no step within the band"


def test_settle_time_is_the_entry_into_the_band_for_good() -> None:
    t = [10.0, 11.0, 12.0, 13.0, 14.0, 15.0, 16.0]
    # In at 12 s, out at 13 s (1.25), in for good from 14 s.
    depth = [0.0, 0.5, 0.85, 1.25, 1.15, 1.0, 1.0]
    assert settle_time_s(t, depth, 1.0, BAND_M) == pytest.approx(4.0)
    assert settle_time_s(t, [*depth[:-1], 1.3], 1.0, BAND_M) is None
    assert settle_time_s(t, [1.0] * len(t), 1.0, BAND_M) == 0.0
    assert settle_time_s(t, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.9], 1.0, BAND_M) == pytest.approx(6.0)


def test_limit_share_counts_samples_with_any_thruster_on_a_limit() -> None:
    on = [
        {"u_front_n": 0.7},
        {"u_rear_n": 10.0},
        {"du_front_n": -2.0},
        {"du_rear_n": 2.0},
        {"u_front_n": 0.7 + LIMIT_TOL_N / 2},
    ]
    off = [{"u_front_n": 0.7 + 10 * LIMIT_TOL_N}, {"du_rear_n": 1.999}, {}]
    samples = [sample(float(i), 1.0, 1.0, **c) for i, c in enumerate(on + off)]
    assert limit_share(samples, LIMITS) == pytest.approx(len(on) / len(samples), abs=EXACT)


def test_hold_error_is_the_mean_over_the_last_20_s_of_measured_and_true_depth() -> None:
    window = round(HOLD_WINDOW_S)
    earlier = [sample(float(i), 0.0, 1.0, true_depth_m=0.0) for i in range(10)]
    last = [sample(float(10 + i), 1.03, 1.0, true_depth_m=1.01) for i in range(window)]
    measured, true = hold_error_m(earlier + last)
    assert measured == pytest.approx(0.03, abs=EXACT)
    assert true == pytest.approx(0.01, abs=EXACT)
    measured, true = hold_error_m([sample(float(i), 2.1, 2.0) for i in range(5)])
    assert measured == pytest.approx(0.1, abs=EXACT)
    assert math.isnan(true), "a real board has no truth"


def _two_step_log() -> list[Sample]:
    """0 → 1 m at 1 s per sample: overshoot 0.3 m, into the band at 3 s; then 1 → 0.5 m."""
    first = [0.02, 0.6, 1.3, 1.1, 1.0, 1.0]
    second = [1.0, 0.6, 0.5, 0.5]
    log = [
        sample(float(i), d, 1.0, 0, u_front_n=0.7 if i == 2 else 3.0, du_rear_n=1.5)
        for i, d in enumerate(first)
    ]
    log += [
        sample(float(6 + i), d, 0.5, 1, u_rear_n=10.0, du_front_n=-2.0)
        for i, d in enumerate(second)
    ]
    return log


def test_summarise_gives_every_figure_of_each_segment() -> None:
    first, second = summarise(_two_step_log(), LIMITS)
    assert (first.seq, first.setpoint_m, first.from_m) == (0, 1.0, 0.02)
    assert first.descending and not second.descending
    assert first.overshoot_m == pytest.approx(0.3, abs=EXACT)
    assert first.settle_s == 3.0
    assert (first.peak_u_n, first.min_u_n, first.peak_du_n) == (3.0, 0.7, 1.5)
    assert first.on_limit_share == pytest.approx(1 / 6, abs=EXACT)
    assert first.hold_error_m == pytest.approx((-0.98 - 0.4 + 0.3 + 0.1) / 6, abs=EXACT)
    assert (first.start_s, first.duration_s, first.samples) == (0.0, 5.0, 6)
    assert second.from_m == 1.0, "the previous set-point, not the depth"
    assert second.overshoot_m == 0.0
    assert second.settle_s == 1.0
    assert (second.peak_u_n, second.peak_du_n, second.on_limit_share) == (10.0, 2.0, 1.0)


def test_paper_figures_are_matched_by_tuning_and_step() -> None:
    log = [sample(0.0, 0.0, 1.0, 0), sample(1.0, 1.0, 3.0, 1), sample(2.0, 3.0, 2.0, 2)]
    to_1, to_3, to_2 = summarise(log, LIMITS)
    assert paper_says("conservative", to_1) == ["overshoot 0.15 m, the smallest (r_w = 8)"]
    assert paper_says("conservative", to_3) == ["overshoot 0.382 m, the largest (r_w = 8)"]
    assert "settles in about 25 s, about half the others" in paper_says("aggressive", to_3)
    assert paper_says("balanced", to_3) == []
    for name in ("aggressive", "balanced", "conservative", None):
        assert paper_says(name, to_2) == ["minimum thrust active while ascending"]


def test_formatters_print_the_figures_beside_the_paper(config: VehicleConfig) -> None:
    summary = summarise(_two_step_log(), LIMITS)
    table = format_summary(summary, "aggressive", config.controller.tunings["aggressive"])
    assert "tuning aggressive (Np = 60, Nc = 8, r_w = 0.5)" in table
    assert "0.02 → 1.00" in table and "0.300" in table and "3.0" in table
    comparison = format_comparison({"aggressive": summary, "balanced": summary[:1]})
    assert "aggressive" in comparison and "balanced" in comparison
    assert comparison.count("0.300") == 2


def test_plot_writes_a_png_with_and_without_limits_and_truth(tmp_path: Path) -> None:
    log = _two_step_log()
    with_truth = [
        sample(s.t_s, s.depth_m, s.depth_ref_m, s.mission_seq, true_depth_m=s.depth_m) for s in log
    ]
    for name, samples, limits in (("real", log, None), ("sim", with_truth, LIMITS)):
        path = write_png(samples, tmp_path / f"{name}.png", limits, title=f"tuning {name}")
        data = path.read_bytes()
        assert data.startswith(PNG_SIGNATURE)
        assert len(data) > SMALLEST_PNG_BYTES
    assert figure(log, LIMITS).axes[0].yaxis_inverted(), "depth increases downward"
    with pytest.raises(ValueError, match="no samples"):
        figure([])
