"""Campaign files: grid expansion, seeded random samples, run keys, and errors with lines.

Also the tiny campaign the other campaign tests fly (``TINY``, ``write_campaign``).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from autopilot.errors import ConfigError
from autopilot_tools import sitl_cli as cli
from autopilot_tools.campaigns.schema import KNOBS, MAX_RUNS
from autopilot_tools.campaigns.spec import load_campaign
from autopilot_tools.ground.missionfile import load_mission
from tests.support import CONFIG_PATH, ROOT
from tests.support.campaigns import TINY, TINY_RUNS, write_campaign

MPC_STUDY = "  - {name: s, controller: mpc, tunings: [aggressive], scenarios: [a],"
HEAD = f"""\
config: {CONFIG_PATH}
max_duration_s: 40.0
solver_time_limit_s: 1.0
scenarios:
  a: {{mission: short.yaml}}
  b: {{mission: short.yaml, buoyancy_steps: [{{time_s: 10.0, change_n: 2.0}}]}}
report: {{scenarios: [a]}}
studies:
"""


def _load(tmp_path: Path, studies: str) -> object:
    return load_campaign(write_campaign(tmp_path, HEAD + studies))


def test_a_grid_is_the_cross_product_of_tunings_knobs_and_scenarios(tmp_path: Path) -> None:
    campaign = load_campaign(
        write_campaign(
            tmp_path,
            HEAD
            + """\
  - name: s
    controller: mpc
    tunings: [aggressive, conservative]
    scenarios: [a, b]
    grid: {r_w: [1.0, 2.0, 3.0], seed: [1, 2]}
""",
        )
    )
    runs = campaign.runs
    assert len(runs) == 2 * 3 * 2 * 2
    assert len({r.key for r in runs}) == len(runs)
    # Seeds are scenario knobs: 2 tunings × 3 weights are the settings.
    assert len({r.setting for r in runs}) == 6
    assert {r.condition for r in runs} == {"a", "b"}
    first = runs[0]
    assert first.setting == "aggressive r_w=1" and first.scenario == "a"
    assert first.tuning is not None and first.tuning.r_w == 1.0 and first.tuning.np == 60
    assert first.plant.simulator.sensors.seed == 1
    assert dict(first.knobs)["np"] == 60, "the results row names every knob as flown"
    lighter = next(r for r in runs if r.scenario == "b")
    assert [s.change_n for s in lighter.plant.simulator.buoyancy_steps] == [2.0]
    assert lighter.design.simulator.buoyancy_steps == (), "the controller does not know"


def test_random_points_are_seeded_within_their_ranges_and_crossed_with_the_grid(
    tmp_path: Path,
) -> None:
    study = """\
  - name: r
    controller: mpc
    tunings: [aggressive]
    scenarios: [a]
    grid: {{seed: [1, 2]}}
    random:
      count: 5
      seed: {seed}
      ranges: {{np: {{low: 20, high: 150}}, r_w: {{low: 0.1, high: 10.0, log: true}}}}
"""

    def points(seed: int, directory: Path) -> list[tuple[int, float]]:
        directory.mkdir()
        campaign = load_campaign(write_campaign(directory, HEAD + study.format(seed=seed)))
        assert len(campaign.runs) == 5 * 2
        return [(r.tuning.np, r.tuning.r_w) for r in campaign.runs if r.tuning is not None]

    first, again = points(7, tmp_path / "one"), points(7, tmp_path / "two")
    assert first == again
    assert points(8, tmp_path / "three") != first
    assert all(isinstance(n, int) and 20 <= n <= 150 for n, _ in first)
    assert all(0.1 <= r_w <= 10.0 for _, r_w in first)
    assert len({p for p in first}) == 5, "each random point flies with both seeds"


def test_keys_hash_what_decides_a_run_and_not_what_names_it(tmp_path: Path) -> None:
    one = tmp_path / "one"
    one.mkdir()
    campaign = load_campaign(write_campaign(one))
    renamed = tmp_path / "two"
    renamed.mkdir()
    other = load_campaign(write_campaign(renamed, TINY.replace("paper", "tables")))
    assert [r.key for r in campaign.runs] == [r.key for r in other.runs]
    assert len(campaign.unique_runs) == TINY_RUNS
    changed = tmp_path / "three"
    changed.mkdir()
    longer = load_campaign(
        write_campaign(changed, TINY.replace("max_duration_s: 40.0", "max_duration_s: 41.0"))
    )
    assert not {r.key for r in campaign.runs} & {r.key for r in longer.runs}


@pytest.mark.parametrize(
    ("study", "key", "reason"),
    [
        (
            f"{MPC_STUDY} grid: {{kp: [1]}}}}\n",
            "studies.0.grid.kp",
            "unknown knob",
        ),
        (
            "  - {name: s, controller: pid, scenarios: [a], grid: {r_w: [1.0]}}\n",
            "studies.0.grid.r_w",
            "r_w is a mpc knob, this is a pid study",
        ),
        (
            "  - {name: s, controller: pid, scenarios: [a], grid: {kp_depth: [1.0]}}\n",
            "studies.0.grid",
            "a pid study must set ki_depth",
        ),
        (
            "  - {name: s, controller: mpc, tunings: [aggressive], scenarios: [a, c]}\n",
            "studies.0.scenarios.1",
            "unknown name 'c'",
        ),
        (
            "  - {name: s, controller: mpc, tunings: [agressive], scenarios: [a]}\n",
            "studies.0.tunings.0",
            "unknown tuning 'agressive'",
        ),
        (
            f"{MPC_STUDY} grid: {{np: [2.5]}}}}\n",
            "studies.0.grid.np.0",
            "np must be an integer",
        ),
        (
            "  - {name: s, controller: lqr, scenarios: [a]}\n",
            "studies.0.controller",
            "'lqr' is not one of mpc, pid",
        ),
    ],
)
def test_a_bad_campaign_names_file_line_key_and_reason(
    tmp_path: Path, study: str, key: str, reason: str
) -> None:
    path = write_campaign(tmp_path, HEAD + study)
    line = HEAD.count("\n") + 1
    with pytest.raises(ConfigError) as raised:
        load_campaign(path)
    assert f"{path}:{line}: {key}: " in str(raised.value)
    assert reason in str(raised.value)


def test_an_overlay_must_name_comparison_rows(tmp_path: Path) -> None:
    path = write_campaign(
        tmp_path, TINY.replace("[[conservative, aggressive]]", "[[x, aggressive]]")
    )
    with pytest.raises(
        ConfigError,
        match=re.escape("report.overlays.0.pairs.0.0: no comparison row is labelled 'x'"),
    ):
        load_campaign(path)


def test_a_missing_mission_is_named_and_the_cli_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write_campaign(tmp_path, TINY.replace("mission: short.yaml", "mission: nowhere.yaml", 1))
    out = tmp_path / "out"
    assert cli.main(["sweep", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{path}:6: scenarios.dive.mission: the mission is bad" in err
    assert "nowhere.yaml" in err and "Traceback" not in err
    assert not out.exists(), "nothing runs on a bad campaign"


def test_every_knob_is_documented() -> None:
    docs = (ROOT / "docs" / "campaigns.md").read_text("utf-8")
    assert all(f"`{name}`" in docs for name in KNOBS)


@pytest.mark.parametrize(
    ("grid", "key", "reason"),
    [
        ("{np: [5000]}", "studies.0.grid.np.0", "np must be at most 300"),
        ("{nc: [31]}", "studies.0.grid.nc.0", "nc must be at most 30"),
        ("{r_w: [20000.0]}", "studies.0.grid.r_w.0", "r_w must be at most 10000"),
        ("{u_max_n: [500.0]}", "studies.0.grid.u_max_n.0", "eq. (3)"),
        ("{du_max_n: [50.0]}", "studies.0.grid.du_max_n.0", "eq. (3)"),
    ],
)
def test_a_knob_has_the_range_the_vehicle_config_declares(
    tmp_path: Path, grid: str, key: str, reason: str
) -> None:
    """A campaign cannot fly a tuning or a limit the vehicle itself would refuse (before, Np
    5000 or a 500 N limit were flown: slow, and of no use to the vehicle)."""
    path = write_campaign(tmp_path, HEAD + f"{MPC_STUDY} grid: {grid}}}\n")
    with pytest.raises(ConfigError) as raised:
        load_campaign(path)
    assert f"{path}:{HEAD.count(chr(10)) + 1}: {key}: " in str(raised.value)
    assert reason in str(raised.value)


def test_a_random_limit_range_is_checked_at_both_ends(tmp_path: Path) -> None:
    study = (
        f"{MPC_STUDY}\n     random: {{count: 2, seed: 1, "
        "ranges: {u_max_n: {low: 5.0, high: 80.0}}}}\n"
    )
    with pytest.raises(
        ConfigError, match=r"studies\.0\.random\.ranges\.u_max_n\.high: .*eq\. \(3\)"
    ):
        load_campaign(write_campaign(tmp_path, HEAD + study))


def test_a_campaign_that_expands_past_the_cap_is_refused_before_expanding(tmp_path: Path) -> None:
    """A grid of 100 × 100 × 100 values used to be expanded (a million runs, minutes of CPU and
    gigabytes) before anything was said."""
    values = ", ".join(str(float(v)) for v in range(1, 101))
    grid = f"{{r_w: [{values}], r_o: [{values}], w_pitch: [{values}]}}"
    path = write_campaign(tmp_path, HEAD + f"{MPC_STUDY} grid: {grid}}}\n")
    with pytest.raises(ConfigError) as raised:
        load_campaign(path)
    assert "studies.0: " in str(raised.value) and str(MAX_RUNS) in str(raised.value)
    assert "1000000" in str(raised.value)


def test_a_scenario_may_fly_a_mission_in_any_format(tmp_path: Path) -> None:
    waypoints = ROOT / "configs" / "missions" / "tank_test.waypoints"
    text = HEAD.replace("a: {mission: short.yaml}", f"a: {{mission: {waypoints}}}", 1)
    campaign = load_campaign(write_campaign(tmp_path, text + f"{MPC_STUDY}}}\n"))
    assert campaign.missions["a"] == load_mission(waypoints)
    broken = tmp_path / "broken.waypoints"
    broken.write_text("1\t0\t3\t16\t60\t0.2\t0\t0\t0\t0\t-1\t1\n")
    text = HEAD.replace("a: {mission: short.yaml}", f"a: {{mission: {broken}}}", 1)
    with pytest.raises(ConfigError, match="header line 'QGC WPL 110' is missing"):
        load_campaign(write_campaign(tmp_path, text + f"{MPC_STUDY}}}\n"))


@pytest.mark.parametrize(
    ("scenario", "key", "reason"),
    [
        ("{mission: short.yaml, faults: [leak@soon]}", "faults.0", "KIND one of"),
        ("{mission: short.yaml, faults: [leak@SIGUSR1]}", "faults.0", "give the time"),
        ("{mission: short.yaml, faults: [slow-rate@5]}", "faults.0", "a fault of the link"),
        ("{mission: short.yaml, fault_sizes: {heavy: 4.0}}", "fault_sizes.heavy", "not a fault"),
        ("{mission: short.yaml, fault_sizes: {heavy_n: 0.0}}", "fault_sizes.heavy_n", "positive"),
    ],
)
def test_a_scenarios_faults_are_the_sitls_with_a_time_and_known_sizes(
    tmp_path: Path, scenario: str, key: str, reason: str
) -> None:
    head = HEAD.replace("  a: {mission: short.yaml}", f"  a: {scenario}")
    path = write_campaign(tmp_path, head + f"{MPC_STUDY} grid: {{}}}}\n")
    with pytest.raises(ConfigError) as raised:
        load_campaign(path)
    assert f"scenarios.a.{key}: " in str(raised.value) and reason in str(raised.value)


def test_a_scenarios_faults_reach_its_runs_and_their_keys(tmp_path: Path) -> None:
    faulty = "{mission: short.yaml, faults: [heavy@5], fault_sizes: {heavy_n: 4.0}}"
    head = HEAD.replace("  a: {mission: short.yaml}", f"  a: {faulty}")
    plain = load_campaign(write_campaign(tmp_path, HEAD + f"{MPC_STUDY} grid: {{}}}}\n"))
    (run,) = load_campaign(write_campaign(tmp_path, head + f"{MPC_STUDY} grid: {{}}}}\n")).runs
    assert [(f.kind, f.time_s) for f in run.faults] == [("heavy", 5.0)]
    assert run.plant.simulator.faults.heavy_n == 4.0
    assert run.design.simulator.faults.heavy_n != 4.0, "the controller's config is the vehicle's"
    assert run.key != plain.runs[0].key
