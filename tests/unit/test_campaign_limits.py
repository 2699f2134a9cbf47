"""Limits (17)–(18) hold on every sample of every run of a small campaign."""

from __future__ import annotations

import csv
import io
from pathlib import Path

from autopilot_tools.campaigns.runner import STATUS_INCOMPLETE, STATUS_OK, fly
from autopilot_tools.campaigns.spec import load_campaign
from autopilot_tools.campaigns.sweep import RESULTS_NAME, run_campaign
from tests.support import CONFIG_PATH
from tests.support.campaigns import Serial

BOUND_TOL_N = 1e-9
MISSION = """\
setpoints:
  - {depth_m: 1.0, hold_s: 10.0, band_m: 0.2}
  - {depth_m: 2.5, hold_s: 10.0, band_m: 0.2}
  - {depth_m: 1.5, hold_s: 10.0, band_m: 0.2}
"""
CAMPAIGN = f"""\
config: {CONFIG_PATH}
max_duration_s: 120.0
solver_time_limit_s: 1.0
scenarios:
  steps:
    mission: steps.yaml
  steps_lighter:
    mission: steps.yaml
    buoyancy_steps: [{{time_s: 15.0, change_n: 10.0}}]
  heavy_low_drag:
    mission: steps.yaml
    vehicle: {{mass_scale: 1.1, drag_scale: 0.7, noise_scale: 3.0}}
studies:
  - name: drag_aware
    controller: mpc
    tunings: [drag_aware]
    scenarios: [steps, steps_lighter, heavy_low_drag]
    grid: {{seed: [1, 2], da_overshoot_margin_m: [0.0, 0.05]}}
  - name: paper
    controller: mpc
    tunings: [aggressive]
    scenarios: [steps, heavy_low_drag]
  - name: pid
    controller: pid
    scenarios: [steps]
    grid:
      kp_depth: [40.0]
      ki_depth: [3.0]
      kd_depth: [100.0]
      zone_depth_m: [0.3]
      kp_pitch: [60.0]
      ki_pitch: [5.0]
      kd_pitch: [60.0]
      zone_pitch_rad: [0.05]
      d_filter_s: [1.0]
report:
  scenarios: [steps]
  compare:
    - {{label: drag-aware, study: drag_aware}}
"""


def test_every_sample_of_every_run_is_within_the_limits(tmp_path: Path) -> None:
    (tmp_path / "steps.yaml").write_text(MISSION, encoding="utf-8")
    path = tmp_path / "limits.yaml"
    path.write_text(CAMPAIGN, encoding="utf-8")
    campaign = load_campaign(path)
    out = tmp_path / "out"
    result = run_campaign(campaign, out, Serial(), "test", False, stream=io.StringIO())
    with open(out / RESULTS_NAME, encoding="utf-8", newline="") as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == result.ran == 12 + 2 + 1
    assert {r["status"] for r in rows} <= {STATUS_OK, STATUS_INCOMPLETE}, "no run failed"
    assert {r["status"] for r in rows if r["study"] == "drag_aware"} == {STATUS_OK}
    assert all(float(r["violations"]) == 0.0 for r in rows)
    assert {r["scenario"] for r in rows if r["study"] == "drag_aware"} == {
        "steps",
        "steps_lighter",
        "heavy_low_drag",
    }
    # The same, sample by sample, from the flights themselves, for the drag-aware runs.
    for spec in campaign.unique_runs:
        if spec.study != "drag_aware":
            continue
        limits = spec.design.limits
        for s in fly(spec)[0]:
            if s.mission_seq < 0:  # before the operator arms: no thrust, no controller
                continue
            for u, du, low, high, down, up in (
                (
                    s.u_front_n,
                    s.du_front_n,
                    limits.u_min_n[0],
                    limits.u_max_n[0],
                    limits.du_min_n[0],
                    limits.du_max_n[0],
                ),
                (
                    s.u_rear_n,
                    s.du_rear_n,
                    limits.u_min_n[1],
                    limits.u_max_n[1],
                    limits.du_min_n[1],
                    limits.du_max_n[1],
                ),
            ):
                assert low - BOUND_TOL_N <= u <= high + BOUND_TOL_N, (spec.scenario, s.t_s, u)
                assert down - BOUND_TOL_N <= du <= up + BOUND_TOL_N, (spec.scenario, s.t_s, du)
