"""The campaign runner: rows, a failed run, resume, the process pool, Dask, the report."""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from pathlib import Path

import pytest

from autopilot.config.control import Limits
from autopilot.config.simulator import BuoyancyStep
from autopilot.core.vehicle.mission import Setpoint
from autopilot.runlog import Sample
from autopilot_tools import sitl_cli as cli
from autopilot_tools.analysis.metrics import disturbance_metrics, limit_metrics, run_metrics
from autopilot_tools.campaigns.report import Ranking, Setting, pareto_front, select
from autopilot_tools.campaigns.runner import STATUS_ERROR, STATUS_OK, execute
from autopilot_tools.campaigns.schema import CompareRow
from autopilot_tools.campaigns.spec import load_campaign
from autopilot_tools.campaigns.sweep import (
    RESULTS_NAME,
    CampaignError,
    Engine,
    Progress,
    _exclusive,
    dask_engine,
    run_campaign,
)
from tests.support import CONFIG_PATH
from tests.support.campaigns import TINY_RUNS, Serial, write_campaign

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
SUMMARY_FIELDS = ("overshoot_max_m", "settle_total_s", "peak_u_n", "energy_n_rev", "violations")


def _run(tmp_path: Path, engine: Engine, resume: bool = False, **kwargs: bool) -> tuple:
    campaign = load_campaign(write_campaign(tmp_path))
    out = tmp_path / "out"
    result = run_campaign(campaign, out, engine, "test", resume, stream=io.StringIO(), **kwargs)
    return campaign, result, out


def _rows(out: Path) -> list[dict[str, str]]:
    with open(out / RESULTS_NAME, encoding="utf-8", newline="") as stream:
        return list(csv.DictReader(stream))


def test_every_run_gets_a_row_and_a_failing_run_is_recorded_not_fatal(tmp_path: Path) -> None:
    _, result, out = _run(tmp_path, Serial())
    rows = _rows(out)
    assert len(rows) == TINY_RUNS == result.ran
    by_study = {r["study"]: r for r in rows}
    broken = by_study["broken"]
    assert broken["status"] == STATUS_ERROR
    assert "Nc=8 exceeds prediction horizon Np=4" in broken["error"]
    assert broken["overshoot_max_m"] == ""
    good = [r for r in rows if r["study"] != "broken"]
    assert all(r["status"] == STATUS_OK and r["error"] == "" for r in good)
    assert all(float(r["violations"]) == 0.0 for r in good), "both controllers hold the limits"
    assert {r["controller"] for r in good} == {"mpc", "pid"}
    assert result.failed == 1
    lighter = next(r for r in rows if r["scenario"] == "dive_lighter")
    assert math.isfinite(float(lighter["dist_peak_m_0"])), "the step hit the 1 m hold"


def test_resume_runs_only_what_is_missing_and_drops_a_partial_line(tmp_path: Path) -> None:
    interrupted = Serial(stop_after=2)
    with pytest.raises(KeyboardInterrupt):
        _run(tmp_path, interrupted)
    assert len(_rows(tmp_path / "out")) == 2, "rows are appended as runs finish"
    with open(tmp_path / "out" / RESULTS_NAME, "a", encoding="utf-8") as stream:
        stream.write("deadbeefdeadbeef,paper,aggr")  # killed in the middle of a write
    with pytest.raises(CampaignError, match="--resume"):
        _run(tmp_path, Serial())
    with _exclusive(tmp_path / "out"), pytest.raises(CampaignError, match="another sweep"):
        _run(tmp_path, Serial(), resume=True)
    resumed = Serial()
    campaign, result, out = _run(tmp_path, resumed, resume=True)
    assert not set(resumed.keys) & set(interrupted.keys), "finished runs are not redone"
    assert len(resumed.keys) == TINY_RUNS - 2 == result.ran
    rows = _rows(out)
    assert sorted(r["key"] for r in rows) == sorted(s.key for s in campaign.unique_runs)
    again = Serial()
    _run(tmp_path, again, resume=True)
    assert again.keys == [], "a finished campaign resumes to nothing"
    retried = Serial()
    _run(tmp_path, retried, resume=True, retry_failed=True)
    assert len(retried.keys) == 1, "only the failed run"
    assert len(_rows(out)) == TINY_RUNS


def test_progress_says_done_of_total_failures_and_eta() -> None:
    now = [0.0]
    stream = io.StringIO()
    progress = Progress(10, 4, stream, clock=lambda: now[0])
    now[0] = 30.0
    progress.update({"status": STATUS_OK})
    now[0] = 60.0
    progress.update({"status": STATUS_ERROR})
    assert progress.line() == (
        "sweep: 6/10 runs (2 this session), 1 failed, 0 incomplete, elapsed 1:00, ETA 2:00"
    )
    assert "6/10" in stream.getvalue()


def test_the_cli_runs_a_campaign_on_a_local_process_pool(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write_campaign(tmp_path)
    out = tmp_path / "out"
    status = cli.main(["sweep", str(path), "--out", str(out), "--workers", "2"])
    assert status == 1, "one run failed, and the exit status says so"
    captured = capsys.readouterr()
    assert "Pareto front" in captured.out and "Failed runs" in captured.out
    assert f"{TINY_RUNS}/{TINY_RUNS} runs" in captured.err
    assert len(_rows(out)) == TINY_RUNS
    for png in ("pareto.png", "traces_dive_lighter.png", "overlay_step.png"):
        assert (out / png).read_bytes().startswith(PNG_SIGNATURE), png
    assert (out / "summary.md").read_text(encoding="utf-8") == captured.out
    assert f"wrote {out / 'results.csv'}, {out / 'summary.md'}, {out / 'pareto.png'}" in (
        captured.err
    )
    assert cli.main(["sweep", str(path), "--out", str(out)]) == 2, "exists: needs --resume"
    assert cli.main(["sweep", str(path), "--out", str(out), "--resume"]) == 1
    assert "(0 this session)" not in capsys.readouterr().err, "nothing left, no progress lines"


def test_a_dask_local_cluster_runs_the_campaign_end_to_end(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        _, result, out = _run(tmp_path, dask_engine(cluster.scheduler_address))
    assert result.ran == TINY_RUNS
    dask_rows = {r["key"]: r for r in _rows(out)}
    serial_dir = tmp_path / "serial"
    serial_dir.mkdir()
    _, _, serial_out = _run(serial_dir, Serial())
    for row in _rows(serial_out):
        for name in ("status", *SUMMARY_FIELDS):
            assert dask_rows[row["key"]][name] == row[name], name
    assert sum(r["status"] == STATUS_ERROR for r in dask_rows.values()) == 1


def test_pareto_front_keeps_the_points_nothing_beats_in_both() -> None:
    points = [(10.0, 0.5), (20.0, 0.2), (15.0, 0.6), (30.0, 0.2), (40.0, 0.1), (math.inf, 0.0)]
    assert pareto_front(points) == [0, 1, 4]


def test_a_comparison_row_takes_the_best_setting_within_its_bounds() -> None:
    def setting(label: str, settle: float, clip: float, clip_lighter: float) -> Setting:
        tank = {"settle_total_s": settle, "clip_max_share": clip, "completed": 1.0}
        lighter = {"settle_total_s": math.nan, "clip_max_share": clip_lighter, "completed": 1.0}
        return Setting("pid", label, {"tank": tank, "lighter": lighter}, {}, {})

    candidates = [
        setting("fast", 20.0, 0.1, 0.1),
        setting("gentle", 40.0, 0.0, 0.0),
        setting("clips when lighter", 30.0, 0.0, 0.2),
    ]
    scenario_of = {"tank": "tank", "lighter": "lighter"}
    both = ("tank", "lighter")
    rank = Ranking(both, both, True, scenario_of, frozenset({"lighter"}))
    assert select(CompareRow("any", "pid"), candidates, rank) is candidates[0]
    bounded = CompareRow("within", "pid", subject_to={"clip_max_share": 0.0})
    # clip_max_share is ranked over both scenarios, settling over the undisturbed one only.
    assert select(bounded, candidates, rank) is candidates[1]
    assert select(CompareRow("x", "mpc"), candidates, rank) is None
    on_tank = CompareRow(
        "tank only", "pid", subject_to={"clip_max_share": 0.0}, judged_on=("tank",)
    )
    assert select(on_tank, candidates, rank) is candidates[2], (
        "its clipping when lighter is ignored"
    )


def _samples(depths: Sequence[float], u: float = 2.0, rpm: float = 600.0) -> list[Sample]:
    return [
        Sample(
            t_s=0.1 * k,
            depth_m=z,
            pitch_rad=0.0,
            depth_ref_m=1.0,
            pitch_ref_rad=0.0,
            u_front_n=u,
            u_rear_n=u,
            du_front_n=0.0,
            du_rear_n=0.0,
            rpm_front=rpm,
            rpm_rear=rpm,
            solve_us=10.0,
            solver_status="solved",
            mission_seq=0,
            true_depth_m=z,
        )
        for k, z in enumerate(depths)
    ]


def test_disturbance_figures_are_peak_and_time_back_into_the_band_for_good() -> None:
    depths = [1.0] * 10 + [1.1, 1.3, 1.25, 1.1, 1.0, 1.3, 1.15, 1.0, 1.0]
    row = disturbance_metrics(_samples(depths), [BuoyancyStep(1.0, -5.0)], {0: 0.2})
    assert row["dist_peak_m_0"] == pytest.approx(0.3)
    assert row["dist_recovery_s_0"] == pytest.approx(0.6), "back at 1.6 s, the step at 1.0 s"
    assert row["dist_held_0"] == 1.0
    never = disturbance_metrics(_samples([1.0] * 10 + [1.5] * 5), [BuoyancyStep(1.0, -5.0)], {})
    assert never["dist_recovery_s_0"] == math.inf


def test_thrust_energy_is_the_integral_of_thrust_times_speed() -> None:
    limits = Limits((0.7, 0.7), (10.0, 10.0), (-2.0, -2.0), (2.0, 2.0))
    samples = _samples([1.0] * 101, u=3.0, rpm=1200.0)
    row = limit_metrics(samples, limits)
    # Two thrusters, 3 N at 20 rev/s, for 101 samples of 0.1 s.
    assert row["energy_n_rev"] == pytest.approx(2 * 3.0 * 20.0 * 101 * 0.1)
    assert row["violations"] == 0.0 and row["rms_u_n"] == pytest.approx(3.0)
    beyond = _samples([1.0] * 3, u=10.5)
    assert limit_metrics(beyond, limits)["violations"] == 3.0


def test_an_incomplete_run_never_settles_in_the_totals() -> None:
    limits = Limits((0.7, 0.7), (10.0, 10.0), (-2.0, -2.0), (2.0, 2.0))
    plan = [Setpoint(0, 1.0, 60.0, 0.2)]
    row = run_metrics(_samples([0.0] * 50 + [1.0] * 50), plan, limits, [], False, 10.0)
    assert row["settle_total_s"] == math.inf and row["completed"] == 0.0
    assert math.isnan(row["dist_peak_max_m"]), "no steps: does not apply"


SINKING = f"""\
config: {CONFIG_PATH}
max_duration_s: 120.0
solver_time_limit_s: 1.0
scenarios:
  sinking:
    mission: hold.yaml
    buoyancy_steps: [{{time_s: 20.0, change_n: -6.0}}]
studies:
  - name: paper
    controller: mpc
    tunings: [aggressive]
    scenarios: [sinking]
report:
  scenarios: [sinking]
  compare:
    - {{label: aggressive, study: paper, setting: aggressive}}
"""
HOLD_MISSION = "setpoints:\n  - {depth_m: 1.0, hold_s: 90.0, band_m: 0.2}\n"


def test_a_campaign_row_reports_the_failsafe_the_loop_itself_raised(tmp_path: Path) -> None:
    """6 N heavier: more than the thrust floor (1.4 N down) and the 4 N surplus can lift."""
    (tmp_path / "hold.yaml").write_text(HOLD_MISSION, encoding="utf-8")
    campaign = load_campaign(write_campaign(tmp_path, SINKING, "sinking.yaml"))
    (spec,) = campaign.unique_runs
    row = execute(spec)
    assert row["status"] == "incomplete", row["error"]
    # First the thrust held on its floor while it sank; later, still sinking, the maximum depth.
    assert row["failsafe"].split(", ")[0] == "disturbance"
    timeout_s = spec.design.failsafe.saturation_timeout_s
    assert 20.0 + timeout_s <= row["failsafe_t_s"] < 20.0 + 3 * timeout_s
    assert row["failsafe_latched"] == 1.0 and row["completed"] == 0.0
