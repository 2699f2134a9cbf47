"""The board's rate and clock against a mission in flight, through the real daemon and the lockstep
SITL: a faster board flies at the control rate, a slower one is refused, and a hold lasts its
time on the vehicle's own clock whatever the board's clock does."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest

from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.mission_items import MAV_MISSION_ACCEPTED, waypoint
from autopilot.runlog import Sample
from tests.support.flight import Flight, flight

SAMPLE_S = 0.1
"""The control sample time h (the paper's 0.1 s)."""
HOLD_S = 60.0
FAULT_AT_S = 30.0
"""Of simulated time: inside the first hold (the dive to it takes under 15 s)."""
BAND_M = 0.2
FIRST_M, SECOND_M = 1.0, 1.5
STAMP_TOL_S = 1e-6


def _two_holds(f: Flight) -> None:
    """Upload and start: hold FIRST_M for HOLD_S within BAND_M, then go on to SECOND_M."""
    gcs = f.gcs
    items = (waypoint(0, FIRST_M, HOLD_S, BAND_M), waypoint(1, SECOND_M, HOLD_S, BAND_M))
    assert gcs.upload(items) == MAV_MISSION_ACCEPTED
    assert gcs.arm(True) == mavlink2.MAV_RESULT_ACCEPTED
    assert gcs.mission_start() == mavlink2.MAV_RESULT_ACCEPTED


def _first_hold_s(rows: list[Sample]) -> float:
    """Vehicle time from the first in-band sample of the first hold to the first sample of the
    next item: how long the hold lasted."""
    first = [i for i, s in enumerate(rows) if s.depth_ref_m == pytest.approx(FIRST_M)]
    start = next(i for i in first if abs(rows[i].depth_m - FIRST_M) <= BAND_M)
    return rows[first[-1] + 1].t_s - rows[start].t_s


def test_a_board_at_twice_the_rate_is_flown_at_the_control_rate(tmp_path: Path) -> None:
    """20 Hz from the board: one control sample per 0.1 s of board time, not per reading, and
    the hold lasts its time (a hold counted in readings would end in half of it)."""
    with flight(tmp_path, sitl_extra=("--rate-hz", "20")) as f:
        f.wait_text("board at 20.0 Hz")
        _two_holds(f)
        f.wait_complete(120.0)
        f.stop()
    rows = f.run_log()
    steps = {round(b.t_s - a.t_s, 6) for a, b in itertools.pairwise(rows)}
    assert steps == {SAMPLE_S}, f"control samples {sorted(steps)} s apart"
    assert _first_hold_s(rows) >= HOLD_S - STAMP_TOL_S


def test_a_board_slower_than_the_model_allows_is_refused(tmp_path: Path) -> None:
    """5 Hz: the sensor failsafe says why and the vehicle will not arm on it."""
    with flight(tmp_path, sitl_extra=("--rate-hz", "5"), ready=False) as f:
        text = f.wait_text("board at 5.0 Hz", 30.0)
        assert "slower" in text or "refused" in text or "FAILSAFE" in text, text
        assert f.gcs.arm(True) != mavlink2.MAV_RESULT_ACCEPTED
        f.stop()


@pytest.mark.parametrize(
    ("fault", "words"),
    [
        ("clock-jump", "board clock jumped"),
        ("clock-back", "board clock went back"),
        ("reboot", "board restarted"),
    ],
)
def test_a_hold_lasts_its_time_whatever_the_board_clock_does(
    tmp_path: Path, fault: str, words: str
) -> None:
    """The board's clock jumps three hours, steps back or restarts in the middle of a hold: it
    is reported, and the hold neither ends early nor stalls; the mission goes on."""
    with flight(tmp_path, sitl_extra=("--fault", f"{fault}@{FAULT_AT_S:g}")) as f:
        _two_holds(f)
        assert words in f.wait_text(words, 60.0)
        f.wait_complete(120.0)
        f.stop()
    rows = f.run_log()
    held = _first_hold_s(rows)
    assert held >= HOLD_S - STAMP_TOL_S, f"the hold ended after {held:.1f} s"
    assert held <= HOLD_S + 10.0, f"the hold stalled: {held:.1f} s"
    assert not any(s.mode == "SURFACE" for s in rows), "a clock fault is no reason to surface"
