"""A smoke test of the benchmark code path: a few samples, structure only, never timings."""

from __future__ import annotations

import math
import re
import shlex
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from autopilot.config import load_config
from autopilot.config.control import Tuning
from autopilot.core.control.drag_aware import kernels
from autopilot_tools.bench import cli as bench
from autopilot_tools.bench import machine
from autopilot_tools.bench.envelope import ENVELOPE
from autopilot_tools.bench.goals import goal_lines
from autopilot_tools.bench.rows import Row
from tests.support import CONFIG_PATH

ACCURACY_N = 1e-3
SMALL_NP = 12
"""A short horizon keeps do-mpc's CasADi setup in the smoke test to a fraction of a second."""
FIELD = re.compile(r"(\w+)=(\S+)")
CALIBRATION_ROW = re.compile(
    r"^\| (python_loop|numpy) \| [^|]+ \| ([\d.]+) \| ([\d.]+) \| \d+ \|$", re.M
)
PAGE_ROUNDING_S = 5e-4
"""The page gives the calibration to a millisecond (±0.5 ms)."""


def _line_rounding_s(value_s: float) -> float:
    """The BENCH line gives four significant digits (``.4g``): ± half its last digit."""
    return 0.5 * 10.0 ** (math.floor(math.log10(abs(value_s))) - 3) if value_s else 0.0


def small_config(tmp_path: Path) -> Path:
    """A short horizon, and no 20 ms cap: a solve preempted on a loaded machine would count as
    failed, and these tests check what the bench reports, not how fast this machine is."""
    text = CONFIG_PATH.read_text().replace("      np: 60\n", f"      np: {SMALL_NP}\n")
    text = text.replace("time_limit_s: 0.02 ", "time_limit_s: 1.0 ")
    path = tmp_path / "small.yaml"
    path.write_text(text)
    return path


def bench_lines(output: str) -> list[tuple[str, dict[str, str]]]:
    lines = []
    for line in output.splitlines():
        if line.startswith("BENCH "):
            kind = line.split()[1]
            lines.append((kind, dict(FIELD.findall(line))))
    return lines


def test_the_bench_prints_a_table_and_one_line_per_figure(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = [
        "--config",
        str(small_config(tmp_path)),
        "--tuning",
        "aggressive",
        "--section",
        "controller",
    ]
    assert bench.main([*argv, "--steps", "60", "--peer-steps", "8"]) == 0
    out = capsys.readouterr().out
    lines = bench_lines(out)
    assert lines[0][0] == "machine" and {"cpu", "cores", "osqp", "daqp"} <= set(lines[0][1])
    assert lines[0][1]["kernels"] == kernels.IMPLEMENTATION
    for key in ("calib_python_loop_best_s", "calib_numpy_best_s", "loadavg_1m_start"):
        assert float(lines[0][1][key]) >= 0.0, key
    assert "median µs" in out and "× ours" in out
    figures = {(kind, f["solver"]): f for kind, f in lines if kind != "machine"}
    assert set(figures) == {
        ("controller_step", "osqp"),
        ("controller_step", "daqp"),
        ("qp_replay", "osqp"),
        ("qp_replay", "osqp-public"),
        ("qp_replay", "daqp"),
        ("qp_replay", "cvxpy+osqp"),
        ("qp_replay", "do-mpc+ipopt"),
    }
    for (kind, _), f in figures.items():
        assert f["np"] == str(SMALL_NP) and f["nc"] == "8"
        assert int(f["steps"]) == (8 if f["solver"] == "do-mpc+ipopt" else 60)
        for key in ("median_us", "p99_us", "max_us", "own_median_us", "ratio_vs_ours"):
            assert float(f[key]) > 0.0, (kind, key)
        assert f["failed"] == "0"
        # Accuracy is behaviour, not speed: every solver's first move is the exact optimum's.
        assert float(f["max_first_move_error_n"]) <= ACCURACY_N, (kind, f["solver"])
    assert figures[("qp_replay", "osqp")]["replay_identical"] == "yes"
    # The public OSQP API and the bound solver solve the same QPs to the same first moves.
    assert float(figures[("qp_replay", "osqp-public")]["max_first_move_error_n"]) <= ACCURACY_N
    assert figures[("controller_step", "osqp")]["ratio_vs_ours"] == "1"
    assert not [kind for kind, _ in lines if kind == "goal"], "goals are stated at Np = 100 only"


def test_the_page_carries_the_machine_its_load_the_calibration_and_every_figure(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    page = tmp_path / "benchmarks.md"
    argv = ["--config", str(small_config(tmp_path)), "--tuning", "aggressive", "--peers", "cvxpy"]
    argv += ["--section", "controller", "--quick", "--steps", "40", "--markdown", str(page)]
    assert bench.main(argv) == 0
    out = capsys.readouterr().out
    text = page.read_text()
    assert shlex.join(["autopilot-bench", *argv]) in text and "never edited by hand" in text
    assert "a quick run (`--quick`)" in text
    for heading in ("The run", "The machine", "Its load", "Calibration", "Controller step"):
        assert f"\n## {heading}\n" in text, heading
    assert f"- CPU: {machine.cpu_model()}\n" in text
    assert f"- drag-aware kernels: {kernels.IMPLEMENTATION}\n" in text
    assert "| load average (1, 5, 15 min) |" in text and "CPUs were busy" in text
    lines = bench_lines(out)
    host = lines[0][1]
    assert f"- Code: `{host['commit']}`" in text
    calibration = {name: float(best) for name, best, _ in CALIBRATION_ROW.findall(text)}
    assert set(calibration) == {"python_loop", "numpy"}
    for name, best_s in calibration.items():
        line_s = float(host[f"calib_{name}_best_s"])  # two roundings of one figure
        assert abs(best_s - line_s) <= PAGE_ROUNDING_S + _line_rounding_s(line_s), name
    # Every BENCH line as printed, and each timed call's median, p99 and max in its table row.
    for line in out.splitlines():
        if line.startswith("BENCH "):
            assert f"\n{line}\n" in text, line.split()[:2]
    rows = [row for row in text.splitlines() if row.startswith("| aggressive |")]
    for kind, f in lines[1:]:
        figures = f"| {f['median_us']} | {f['p99_us']} | {f['max_us']} |"
        assert any(f"| {f['solver']} | {f['timed']} |" in r and figures in r for r in rows), kind
    assert len(rows) == len(lines) - 1


def test_a_drag_aware_tuning_gets_its_step_and_goal_lines(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    page = tmp_path / "benchmarks.md"
    argv = ["--config", str(CONFIG_PATH), "--tuning", "drag_aware", "--peers", ""]
    argv += ["--section", "controller", "--steps", "80", "--markdown", str(page)]
    assert bench.main(argv) == 0
    lines = bench_lines(capsys.readouterr().out)
    steps = [f for kind, f in lines if kind == "controller_step"]
    assert len(steps) == 1 and steps[0]["formulation"] == "drag_aware"
    assert steps[0]["solver"] == "daqp" and steps[0]["failed"] == "0"
    for key in ("median_us", "p99_us", "max_us"):
        assert float(steps[0][key]) > 0.0
    assert float(steps[0]["max_first_move_error_n"]) <= 1e-6
    goals = {f["name"]: f for kind, f in lines if kind == "goal"}
    assert set(goals) == {"drag_aware_step_p99_us", "drag_aware_first_move_error_n"}
    assert goals["drag_aware_first_move_error_n"]["met"] == "yes"
    text = page.read_text()
    assert "a run of chosen length" in text, "80 samples is not a full run"
    for goal in goals.values():
        at = f"Np = {goal['np']} (drag_aware)"
        assert f"| {at} | {goal['value']} | <= {goal['target']} | {goal['met']} |" in text


def test_without_peers_only_our_backends_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["--config", str(small_config(tmp_path)), "--tuning", "aggressive", "--peers", ""]
    argv += ["--section", "controller"]
    assert bench.main([*argv, "--steps", "30"]) == 0
    solvers = {f["solver"] for kind, f in bench_lines(capsys.readouterr().out) if kind != "machine"}
    assert solvers == {"osqp", "osqp-public", "daqp"}


@pytest.mark.parametrize(
    "argv",
    [
        ["--tuning", "nonesuch"],
        ["--peers", "matlab"],
        ["--steps", "0"],
        ["--markdown", "/nonexistent/docs/benchmarks.md"],
    ],
)
def test_bad_arguments_stop_the_bench(argv: list[str]) -> None:
    assert bench.main(argv) == 2


def test_the_envelope_tunings_are_benched_once_as_the_envelope() -> None:
    config = load_config(CONFIG_PATH)
    tunings = config.controller.tunings
    hover = [n for n, t in tunings.items() if t.formulation != "envelope"]
    assert any(t.formulation == "envelope" for t in tunings.values())
    assert bench.benched(config, None) == (*hover, ENVELOPE)
    assert bench.benched(config, [ENVELOPE, hover[0], ENVELOPE]) == (ENVELOPE, hover[0])
    assert bench.benched(config, [hover[0], "nonesuch"]) == "nonesuch"
    assert bench.benched(replace(config, vertical_plane=None), [ENVELOPE]) == ENVELOPE


def test_an_envelope_flight_cut_short_by_a_failsafe_stops_the_bench(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Its step is not timed on fewer samples than asked: the 1 → 2 m steps at speed go past
    a 1.5 m depth limit, the DEPTH failsafe ends the flight, and the bench says so."""
    text = CONFIG_PATH.read_text()
    assert "  max_depth_m: 3.8 " in text
    shallow = tmp_path / "shallow.yaml"
    shallow.write_text(text.replace("  max_depth_m: 3.8 ", "  max_depth_m: 1.5 "))
    argv = ["--config", str(shallow), "--tuning", ENVELOPE, "--peers", ""]
    argv += ["--section", "controller", "--steps", "600"]
    assert bench.main(argv) == 1
    assert "a failsafe latched" in capsys.readouterr().err


def _row(solver: str, kind: str, median_us: float, ratio: float, error_n: float) -> Row:
    tuning = Tuning(np=100, nc=8, r_w=8.0, r_o=50.0, output_weights=(1.0, 1.0))
    wall = np.full(10, median_us)
    return Row(kind, tuning, "conservative", solver, "t", wall, wall, wall, error_n, 0.2, ratio, 0)


def test_goals_are_judged_at_np_100() -> None:
    rows = [
        _row("osqp", "controller_step", 40.0, 1.0, 1e-6),
        _row("cvxpy+osqp", "qp_replay", 1000.0, 25.0, 1e-6),
        _row("do-mpc+ipopt", "qp_replay", 20000.0, 500.0, 1e-6),
    ]
    met = {g["name"]: g["met"] for g in goal_lines(rows)}
    assert met == {
        "step_median_us": "yes",
        "step_p99_us": "yes",
        "first_move_error_n": "yes",
        "dompc_ratio": "yes",
        "cvxpy_ratio": "no",
    }
    assert {g["met"] for g in goal_lines(rows[:1]) if "ratio" in str(g["name"])} == {"not_run"}


def test_the_envelope_gets_a_step_and_a_goal_line_at_each_speed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    page = tmp_path / "benchmarks.md"
    argv = ["--config", str(CONFIG_PATH), "--tuning", "envelope", "--peers", ""]
    argv += ["--section", "controller", "--steps", "40", "--markdown", str(page)]
    assert bench.main(argv) == 0
    lines = bench_lines(capsys.readouterr().out)
    steps = [f for kind, f in lines if kind == "controller_step"]
    assert [f["speed_demand_m_s"] for f in steps] == ["0", "0.5", "1"]
    for f in steps:
        assert f["formulation"] == "envelope" and f["timed"] == "EnvelopeController.step"
        assert f["steps"] == "40" and f["failed"] == "0" and float(f["p99_us"]) > 0.0
    goals = [f for kind, f in lines if kind == "goal"]
    assert [g["name"] for g in goals] == ["envelope_step_p99_us"] * 3
    assert {g["target"] for g in goals} == {"2e+04"}, "the config's 0.02 s solve budget"
    tuning = load_config(CONFIG_PATH).controller.envelope_tuning()
    assert tuning is not None
    text = page.read_text()
    for f, g in zip(steps, goals, strict=True):
        row = f"| {f['tuning']} | {tuning.np} | {tuning.nc} | {tuning.r_w:g} | daqp |"
        assert f"{row} EnvelopeController.step | 40 |" in text
        assert f"| Np = {tuning.np} ({g['tuning'].replace('_', ' ')}) | {g['value']} |" in text
