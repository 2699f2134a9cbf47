"""The offline closed loop: the run log, the paper's tank test per tuning, the real CLI."""

from __future__ import annotations

import math
from dataclasses import astuple
from pathlib import Path

import numpy as np

from autopilot.runlog import Sample, read_run_log, write_run_log


def _sample(**changes: object) -> Sample:
    values: dict[str, object] = {
        "t_s": 0.1,
        "depth_m": 1.0,
        "pitch_rad": 0.0,
        "depth_ref_m": 1.0,
        "pitch_ref_rad": 0.0,
        "u_front_n": 1.0,
        "u_rear_n": 1.0,
        "du_front_n": 0.0,
        "du_rear_n": 0.0,
        "rpm_front": 500.0,
        "rpm_rear": 500.0,
        "solve_us": 20.0,
        "solver_status": "solved",
        "mission_seq": 0,
    }
    values.update(changes)
    return Sample(**values)  # type: ignore[arg-type]


def test_run_log_round_trips_numpy_floats_and_missing_truth(tmp_path: Path) -> None:
    # A numpy float64 is a float; numpy ≥ 2 writes its repr as "np.float64(…)".
    written = [
        _sample(depth_m=np.float64(0.123456789012345), true_depth_m=np.float64(0.12)),
        _sample(t_s=0.2, step_us=math.nan),
    ]
    path = tmp_path / "run.csv"
    assert write_run_log(path, written) == 2
    assert "np.float64" not in path.read_text()
    read = list(read_run_log(path))
    np.testing.assert_equal(astuple(read[0]), astuple(written[0]))  # NaN equals NaN here
    assert read[0].depth_m == 0.123456789012345
    assert math.isnan(read[1].step_us) and math.isnan(read[1].true_depth_m)
