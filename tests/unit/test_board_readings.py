"""The board's readings gathered into control instants (autopilot/core/vehicle/board.py): a faster
board decimated to h on its own time, a slower one measured, and a board clock that jumps, steps
back, restarts or stamps one sample wrong never moves the vehicle's own time by more than it
should."""

from __future__ import annotations

import itertools
import math

import pytest

from autopilot.core.vehicle.board import (
    CLOCK_JUMP_MS,
    BoardReadings,
    BoardSample,
    slow_board,
)
from autopilot.core.vehicle.events import Severity

H_S = 0.1
H_MS = 100


def feed(readings: BoardReadings, stamps: list[int]) -> list[BoardSample]:
    """Attitude then pressure for each stamp, as the board sends them; the instants made."""
    made = []
    for t in stamps:
        readings.attitude(t, 0.01, 0.0)
        sample = readings.pressure(t, 1013.25 + 0.001 * (t % 7))
        if sample is not None:
            made.append(sample)
    return made


def spacing(samples: list[BoardSample]) -> set[int]:
    return {b.t_ms - a.t_ms for a, b in itertools.pairwise(samples)}


def test_a_board_at_the_control_rate_gives_every_reading() -> None:
    readings = BoardReadings(H_S)
    stamps = list(range(0, 5000, H_MS))
    made = feed(readings, stamps)
    assert [s.t_ms for s in made] == stamps
    assert [s.time_ms for s in made] == stamps, "the vehicle's time is the board's"
    assert made[-1].period_ms == H_MS
    assert slow_board(made[-1], H_S) is None
    assert readings.dropped == readings.discontinuities == 0


@pytest.mark.parametrize("hz", [20, 40, 50])
def test_a_faster_board_is_decimated_to_the_sample_time(hz: int) -> None:
    readings = BoardReadings(H_S)
    period = 1000 // hz
    made = feed(readings, list(range(0, 6000, period)))
    assert spacing(made) == {H_MS}, "one instant every h of board time, never the board's rate"
    assert len(made) == 60
    said = [n.text for n in readings.notes]
    assert any(f"one sample in {H_MS // period} controlled" in t for t in said), said


def test_a_board_of_no_whole_multiple_is_flown_on_the_nearest_readings_and_said_so() -> None:
    readings = BoardReadings(H_S)
    stamps = [round(k * 1000 / 15) for k in range(150)]
    made = feed(readings, stamps)
    gaps = spacing(made)
    assert min(gaps) >= H_MS - 40 and max(gaps) <= H_MS + 40
    assert abs((made[-1].t_ms - made[0].t_ms) / (len(made) - 1) - H_MS) < 2, "h on average"
    assert any("no whole multiple" in n.text for n in readings.notes)


@pytest.mark.parametrize("hz", [5, 6])
def test_a_board_slower_than_the_model_allows_is_refused(hz: int) -> None:
    readings = BoardReadings(H_S)
    made = feed(readings, list(range(0, 5000, 1000 // hz)))
    reason = slow_board(made[-1], H_S)
    assert reason is not None and "slower than the 0.10 s" in reason
    assert any(n.severity is Severity.CRITICAL for n in readings.notes)


def test_reordered_readings_are_dropped_and_reported() -> None:
    readings = BoardReadings(H_S)
    stamps = list(range(0, 1000, H_MS))
    for k in range(10, 40, 2):  # every pair after the first second swapped
        stamps += [(k + 1) * H_MS, k * H_MS]
    made = feed(readings, stamps)
    assert readings.dropped == 15
    assert any("older than the last: dropped" in n.text for n in readings.notes)
    assert spacing(made[10:]) == {2 * H_MS}, "the older of each pair is never controlled on"
    assert slow_board(made[-1], H_S) is not None, "and the rate that is left is too slow"


def test_a_forward_jump_of_the_clock_does_not_move_the_vehicles_time() -> None:
    readings = BoardReadings(H_S)
    jump = 3 * 3600 * 1000
    stamps = [*range(0, 3000, H_MS), *(t + jump for t in range(3000, 6000, H_MS))]
    made = feed(readings, stamps)
    times = [s.time_ms for s in made if s.time_ms is not None]
    assert all(0 < b - a <= 2 * H_MS for a, b in itertools.pairwise(times))
    assert times[-1] == pytest.approx(5900, abs=H_MS)
    assert readings.discontinuities == 1
    assert any("jumped +10800.0 s" in n.text for n in readings.notes)
    assert all(s.attitude_ms is not None and abs(s.t_ms - s.attitude_ms) == 0 for s in made)


def test_one_sample_stamped_an_hour_off_is_ignored() -> None:
    readings = BoardReadings(H_S)
    stamps = [*range(0, 2000, H_MS), 2000 + 3_600_000, *range(2100, 4000, H_MS)]
    made = feed(readings, stamps)
    assert [s.t_ms for s in made] == [t for t in stamps if t < 3_600_000]
    assert spacing(made) <= {H_MS, 2 * H_MS}
    assert any("stamped +3600.0 s off: ignored" in n.text for n in readings.notes)


def test_a_board_restart_keeps_the_vehicles_time_running() -> None:
    readings = BoardReadings(H_S)
    stamps = [*range(600_000, 620_000, H_MS), *range(100, 30_000, H_MS)]
    made = feed(readings, stamps)
    times = [s.time_ms for s in made if s.time_ms is not None]
    assert all(0 < b - a <= 2 * H_MS for a, b in itertools.pairwise(times))
    assert any("(board restarted)" in n.text for n in readings.notes)
    assert len(made) >= len(stamps) - 2, "at most the reading that broke with the old base"


@pytest.mark.parametrize("back_ms", [900, 1000, 1100])
def test_a_step_back_loses_one_reading_not_a_second(back_ms: int) -> None:
    readings = BoardReadings(H_S)
    before = list(range(0, 5000, H_MS))
    after = list(range(5000 - back_ms, 8000, H_MS))
    made = feed(readings, [*before, *after])
    assert len(made) >= len(before) + len(after) - 1
    assert any("went back" in n.text for n in readings.notes)
    times = [s.time_ms for s in made if s.time_ms is not None]
    assert all(0 < b - a <= 2 * H_MS for a, b in itertools.pairwise(times))


def test_a_late_reading_inside_the_jump_bound_is_lost_samples_not_a_jump() -> None:
    readings = BoardReadings(H_S)
    made = feed(readings, [0, 100, 200, 700, 800, 900])
    assert [s.t_ms for s in made] == [0, 100, 200, 700, 800, 900]
    assert [s.time_ms for s in made] == [0, 100, 200, 700, 800, 900]
    assert readings.discontinuities == 0


def test_an_attitude_stamped_far_off_once_is_kept_out() -> None:
    readings = BoardReadings(H_S)
    feed(readings, list(range(0, 1000, H_MS)))
    readings.attitude(1000 + 10 * CLOCK_JUMP_MS, 0.5, 0.0)
    sample = readings.pressure(1000, 1013.0)
    assert sample is not None and sample.attitude_ms == 900 and sample.pitch_rad == 0.01
    assert math.isnan(BoardSample(0, 1.0, 0, 0.0, 0.0).period_ms)
