"""The offline closed loop: the run log, the paper's tank test per tuning, the real CLI."""

from __future__ import annotations

import csv
import math
import subprocess
import sys
from dataclasses import astuple
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from autopilot.config import VehicleConfig
from autopilot.core.control.thrusters import ThrustMap
from autopilot.runlog import COLUMNS, Sample, read_run_log, write_run_log
from autopilot_tools import sitl_cli as cli
from autopilot_tools.analysis.summary import HOLD_WINDOW_S, TIME_TOL_S
from autopilot_tools.ground.missionfile.yamlfile import load_yaml_mission
from autopilot_tools.offline import with_overrides
from sitl.closed_loop import RunOutcome, closed_loop
from tests.support import CONFIG_PATH, ROOT

TANK_TEST = ROOT / "configs" / "missions" / "tank_test.yaml"
H_S = 0.1
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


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


# --- the paper's tank test (section 4), in-process, per tuning --------------------------------

BOUND_TOL_N = 1e-9
"""Float tolerance on the limits (17) and (18): the QP meets them to rounding."""
ACTIVE_TOL_N = 1e-6
"""A limit counts as reached within OSQP's eps_abs (1e-6 in the config)."""
HOLD_ERROR_TOL_M = 0.05
"""The mean of (depth − set-point) over the last 20 s of each hold."""
TUNINGS = ("aggressive", "balanced", "conservative")
SETPOINTS_M = (1.0, 3.0, 2.0)


@pytest.fixture(scope="module")
def tank_runs(config: VehicleConfig) -> dict[str, tuple[list[Sample], RunOutcome]]:
    mission = load_yaml_mission(TANK_TEST)
    runs = {}
    for name in TUNINGS:
        outcome: list[RunOutcome] = []
        run = closed_loop(config, mission, config.controller.tunings[name], outcome=outcome)
        # The mission's rows: the first sample comes before the operator armed (mode DISARMED).
        samples = [s for s in run if s.mission_seq >= 0]
        runs[name] = (samples, outcome[0])
    return runs


def _holds(samples: list[Sample]) -> dict[int, list[Sample]]:
    by_seq: dict[int, list[Sample]] = {}
    for s in samples:
        by_seq.setdefault(s.mission_seq, []).append(s)
    return by_seq


@pytest.mark.parametrize("name", TUNINGS)
def test_tank_test_completes_within_the_limits_at_every_sample(
    tank_runs: dict[str, tuple[list[Sample], RunOutcome]], config: VehicleConfig, name: str
) -> None:
    samples, outcome = tank_runs[name]
    assert outcome.complete
    assert [s.mission_seq for s in samples] == sorted(s.mission_seq for s in samples)
    holds = _holds(samples)
    assert sorted(holds) == [0, 1, 2]
    assert [holds[i][0].depth_ref_m for i in range(3)] == list(SETPOINTS_M)
    assert all(s.solver_status == "solved" for s in samples)
    u = np.array([(s.u_front_n, s.u_rear_n) for s in samples])
    du = np.array([(s.du_front_n, s.du_rear_n) for s in samples])
    lim = config.limits
    assert np.all(u >= np.array(lim.u_min_n) - BOUND_TOL_N)
    assert np.all(u <= np.array(lim.u_max_n) + BOUND_TOL_N)
    assert np.all(du >= np.array(lim.du_min_n) - BOUND_TOL_N)
    assert np.all(du <= np.array(lim.du_max_n) + BOUND_TOL_N)
    # The paper's numbers (Section 4).
    assert np.all((u >= 0.7 - BOUND_TOL_N) & (u <= 10.0 + BOUND_TOL_N))
    assert np.all(np.abs(du) <= 2.0 + BOUND_TOL_N)


@pytest.mark.parametrize("name", TUNINGS)
def test_tank_test_holds_each_depth_without_bias_over_the_last_20_s(
    tank_runs: dict[str, tuple[list[Sample], RunOutcome]], name: str
) -> None:
    samples, _ = tank_runs[name]
    for seq, hold in _holds(samples).items():
        end_s = hold[-1].t_s
        tail = [s for s in hold if s.t_s > end_s - HOLD_WINDOW_S + TIME_TOL_S]
        assert len(tail) == round(HOLD_WINDOW_S / H_S)
        measured = np.mean([s.depth_m - s.depth_ref_m for s in tail])
        true = np.mean([s.true_depth_m - s.depth_ref_m for s in tail])
        assert abs(measured) <= HOLD_ERROR_TOL_M, (seq, measured)
        assert abs(true) <= HOLD_ERROR_TOL_M, (seq, true)


def test_aggressive_tuning_reaches_the_limits_the_paper_reports(
    tank_runs: dict[str, tuple[list[Sample], RunOutcome]],
) -> None:
    holds = _holds(tank_runs["aggressive"][0])
    descent, ascent = holds[1], holds[2]  # 1 → 3 m and 3 → 2 m
    u_descent = [u for s in descent for u in (s.u_front_n, s.u_rear_n)]
    du_descent = [du for s in descent for du in (s.du_front_n, s.du_rear_n)]
    u_ascent = [u for s in ascent for u in (s.u_front_n, s.u_rear_n)]
    assert max(u_descent) >= 10.0 - ACTIVE_TOL_N
    assert max(du_descent) >= 2.0 - ACTIVE_TOL_N
    assert min(u_ascent) <= 0.7 + ACTIVE_TOL_N


def test_closed_loop_reproduces_with_its_seed_and_differs_with_another(
    config: VehicleConfig,
) -> None:
    mission = load_yaml_mission(TANK_TEST)

    def depths(cfg: VehicleConfig) -> list[float]:
        return [s.depth_m for s in closed_loop(cfg, mission, max_duration_s=20.0)]

    assert depths(config) == depths(config)
    assert depths(config) != depths(with_overrides(config, seed=12, steps=[]))


# --- the command line ------------------------------------------------------------------------

CLI_TIMEOUT_S = 120.0


def _python_m_sitl(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "autopilot_tools.sitl_cli", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=CLI_TIMEOUT_S,
        check=False,
    )


def test_cli_simulate_writes_the_run_log_and_prints_the_summary(tmp_path: Path) -> None:
    out, png = tmp_path / "runs" / "aggressive.csv", tmp_path / "aggressive.png"
    done = _python_m_sitl(
        "simulate",
        "--tuning",
        "aggressive",
        "--mission",
        str(TANK_TEST),
        "--out",
        str(out),
        "--plot",
        str(png),
    )
    assert done.returncode == 0, done.stderr
    assert "mission complete" in done.stdout
    assert "reaches 10 N and 2 N/sample" in done.stdout, "the summary beside the paper"
    with open(out, encoding="utf-8", newline="") as stream:
        assert next(csv.reader(stream)) == list(COLUMNS)
    samples = list(read_run_log(out))
    assert [s.mission_seq for s in samples][-1] == 2
    assert {s.mission_seq for s in samples} == {-1, 0, 1, 2}, "-1: before the operator arms"
    assert np.allclose(np.diff([s.t_s for s in samples]), H_S)
    assert all(math.isfinite(s.step_us) and math.isfinite(s.true_depth_m) for s in samples)
    assert png.stat().st_size > 0


def test_cli_bad_config_exits_2_naming_file_line_and_key(tmp_path: Path) -> None:
    text = CONFIG_PATH.read_text(encoding="utf-8")
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("mass_heave_kg: 167.5", "mass_heave_kg: -167.5"), "utf-8")
    line = next(i for i, s in enumerate(text.splitlines(), 1) if "mass_heave_kg:" in s)
    out = tmp_path / "run.csv"
    done = _python_m_sitl(
        "simulate", "--config", str(bad), "--mission", str(TANK_TEST), "--out", str(out)
    )
    assert done.returncode == 2
    assert f"{bad}:{line}: vehicle.mass_heave_kg: must be at least 0.1" in done.stderr
    assert "Traceback" not in done.stderr
    assert not out.exists(), "no run starts on a bad config"


def _simulate(out: Path | str, *options: str, mission: Path = TANK_TEST) -> int:
    """``autopilot-sitl simulate`` in-process, through the same entry point as the console."""
    return cli.main(["simulate", "--mission", str(mission), "--out", str(out), *options])


def test_cli_exit_status_says_whether_the_mission_completed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "short.csv"
    status = _simulate(out, "--max-duration-s", "30")
    assert status == 1
    assert "NOT complete" in capsys.readouterr().out
    assert len(list(read_run_log(out))) == round(30.0 / H_S)


def test_cli_rejects_bad_missions_and_options_with_status_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run.csv"
    deep = tmp_path / "deep.yaml"
    deep.write_text("setpoints:\n  - {depth_m: 5.0, hold_s: 60.0}\n", "utf-8")
    assert _simulate(out, mission=deep) == 2
    assert f"{deep}: setpoints.0: rejected" in capsys.readouterr().err
    typo = tmp_path / "typo.yaml"
    typo.write_text("setpoints:\n  - {depth: 1.0, hold_s: 60.0}\n", "utf-8")
    assert _simulate(out, mission=typo) == 2
    assert f"{typo}:2: setpoints.0.depth: unknown key" in capsys.readouterr().err
    assert _simulate(out, "--tuning", "x") == 2
    assert "unknown tuning 'x'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exited:
        _simulate(out, "--buoyancy-step", "100")
    assert exited.value.code == 2
    assert "TIME_S:CHANGE_N" in capsys.readouterr().err
    assert not out.exists(), "no run starts"


def test_cli_buoyancy_step_is_applied_and_the_controller_recovers(tmp_path: Path) -> None:
    # Lighter by 3 N at 100 s, during the 3 m hold: B − W = 7 N, still hoverable above the
    # 0.7 N floor. The surplus a row reports is the one its state was integrated with, so
    # the step at 100 s first shows in the row at 100.1 s.
    out = tmp_path / "step.csv"
    assert _simulate(out, "--tuning", "aggressive", "--buoyancy-step", "100:3") == 0
    samples = list(read_run_log(out))
    changed = next(s for s in samples if s.buoyancy_surplus_n != 4.0)
    assert changed.t_s == pytest.approx(100.0 + H_S)
    assert {s.buoyancy_surplus_n for s in samples if s.t_s > 100.0 + H_S / 2} == {7.0}
    hold = _holds(samples)[1]
    assert hold[0].t_s < 100.0 < hold[-1].t_s, "the step falls inside the 3 m segment"
    tail = [s for s in hold if s.t_s > hold[-1].t_s - HOLD_WINDOW_S + TIME_TOL_S]
    assert abs(np.mean([s.true_depth_m - s.depth_ref_m for s in tail])) <= HOLD_ERROR_TOL_M


def test_cli_flies_a_fault_to_the_surface_and_refuses_the_links(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "leak.csv"
    assert _simulate(out, "--fault", "leak@60") == 1, "the mission cannot complete"
    printed = capsys.readouterr().out
    assert "FAILSAFE leak latched at t = 60.0 s" in printed
    surfaced = float(printed.split("at the surface (true depth) at t = ")[1].split(" s")[0])
    samples = list(read_run_log(out))
    at = next(s for s in samples if s.t_s >= surfaced - TIME_TOL_S)
    assert at.true_depth_m <= 0.3 < samples[samples.index(at) - 1].true_depth_m
    assert _simulate(out, "--fault", "reorder@5") == 2
    assert "a fault of the link" in capsys.readouterr().err
    assert _simulate(out, "--fault", "leak@SIGUSR1") == 2
    assert "no SIGUSR1 offline" in capsys.readouterr().err


def test_cli_plot_draws_a_run_log(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log, png = tmp_path / "run.csv", tmp_path / "fig.png"
    assert _simulate(log, "--max-duration-s", "20") == 1
    assert cli.main(["plot", str(log), "--out", str(png), "--title", "aggressive"]) == 0
    assert png.read_bytes().startswith(PNG_SIGNATURE)
    assert cli.main(["plot", str(tmp_path / "missing.csv"), "--out", str(png)]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_eq_3_runs_once_per_control_sample(
    config: VehicleConfig, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The core turns each sample's thrust into rpm once (eq. (3)); the board link and the
    simulated ESC take that command as it is, and nothing else converts thrust to rpm."""
    calls = {"actuate": 0, "rpm": 0, "rpm_scalar": 0}
    for name in calls:
        original = getattr(ThrustMap, name)

        def counted(self: ThrustMap, *args: Any, _name: str = name, _f: Any = original) -> Any:
            calls[_name] += 1
            return _f(self, *args)

        monkeypatch.setattr(ThrustMap, name, counted)
    outcome: list[RunOutcome] = []
    samples = list(
        closed_loop(config, load_yaml_mission(TANK_TEST), max_duration_s=30.0, outcome=outcome)
    )
    assert len(samples) == outcome[0].samples > 200
    assert calls == {"actuate": len(samples), "rpm": 0, "rpm_scalar": 0}
