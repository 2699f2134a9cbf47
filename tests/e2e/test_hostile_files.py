"""Hostile files against every command that reads one: exit 2, naming the file, in seconds.

Deeply nested YAML or JSON can end a naive loader in a RecursionError traceback, and a nine-line
YAML alias bomb can grow to gigabytes and never exit. Each file below is given to the real command
as a subprocess, with a memory cap, and must be refused with exit status 2, the file's name
and no traceback, well inside the timeout.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from autopilot.config import load_config
from autopilot.errors import ConfigError
from autopilot_tools.ground.missionfile import load_mission
from autopilot_tools.ground.missionfile.checks import MissionFileError
from autopilot_tools.processes import capped
from tests.support import CONFIG_PATH, ROOT

TANK_TEST_YAML = ROOT / "configs" / "missions" / "tank_test.yaml"
COMMAND_TIMEOUT_S = 60.0

ALIAS_BOMB = """\
a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]
b: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a]
c: &c [*b,*b,*b,*b,*b,*b,*b,*b,*b]
d: &d [*c,*c,*c,*c,*c,*c,*c,*c,*c]
e: &e [*d,*d,*d,*d,*d,*d,*d,*d,*d]
f: &f [*e,*e,*e,*e,*e,*e,*e,*e,*e]
g: &g [*f,*f,*f,*f,*f,*f,*f,*f,*f]
h: &h [*g,*g,*g,*g,*g,*g,*g,*g,*g]
i: &i [*h,*h,*h,*h,*h,*h,*h,*h,*h]
"""


def _hostile(tmp_path: Path, kind: str) -> Path:
    """A file of one hostile kind; YAML unless the kind says otherwise."""
    path = tmp_path / f"{kind}.yaml"
    good = CONFIG_PATH.read_text()
    if kind == "nested":
        path.write_text("[" * 5000 + "]" * 5000 + "\n")
    elif kind == "nested_json":
        path = tmp_path / "nested.plan"
        path.write_text('{"mission": ' + "[" * 100_000 + "]" * 100_000 + "}")
    elif kind == "alias_bomb":
        path.write_text(ALIAS_BOMB)
    elif kind == "device":
        return Path("/dev/zero")
    elif kind == "fifo":
        os.mkfifo(path)
    elif kind == "nul":
        path.write_text("vehicle:\x00\n")
    elif kind == "python_tag":
        path.write_text(f"!!python/object/apply:os.system ['touch {tmp_path}/pwned']\n")
    elif kind == "huge_int":
        path.write_text(good.replace("  weight_n: 540.0 ", "  weight_n: " + "9" * 5000 + " ", 1))
    elif kind == "unreadable":
        return Path("/proc/self/mem")  # a regular file whose read fails, even for root
    elif kind == "symlink_loop":
        path.symlink_to(tmp_path / "other.yaml")
        (tmp_path / "other.yaml").symlink_to(path)
    elif kind == "binary":
        path.write_bytes(bytes(range(256)) * 16)
    else:
        raise AssertionError(kind)
    return path


def autopilot(path: Path, tmp_path: Path) -> list[str]:
    return [
        "-m",
        "autopilot",
        "--config",
        str(path),
        "--state-dir",
        str(tmp_path / "state"),
        "--log-dir",
        str(tmp_path / "logs"),
        "--vehicle",
        "udpout:127.0.0.1:9",
    ]


def sitl(path: Path, tmp_path: Path) -> list[str]:
    return ["-m", "sitl", "run", "--config", str(path), "--link", "udpin:127.0.0.1:0"]


def simulate_config(path: Path, tmp_path: Path) -> list[str]:
    return [
        "-m",
        "autopilot_tools.sitl_cli",
        "simulate",
        "--config",
        str(path),
        "--mission",
        str(TANK_TEST_YAML),
        "--out",
        str(tmp_path / "run.csv"),
    ]


def simulate_mission(path: Path, tmp_path: Path) -> list[str]:
    return [
        "-m",
        "autopilot_tools.sitl_cli",
        "simulate",
        "--mission",
        str(path),
        "--out",
        str(tmp_path / "run.csv"),
    ]


def mission_upload(path: Path, tmp_path: Path) -> list[str]:
    return [
        "-m",
        "autopilot_tools.ground.mission_tool",
        "--link",
        "udpin:127.0.0.1:0",
        "--timeout",
        "1",
        "upload",
        str(path),
    ]


def sweep(path: Path, tmp_path: Path) -> list[str]:
    return ["-m", "autopilot_tools.sitl_cli", "sweep", str(path), "--out", str(tmp_path / "out")]


def campaign_with_config(path: Path, tmp_path: Path) -> list[str]:
    """A good campaign file whose vehicle config is the hostile file."""
    campaign = tmp_path / "campaign.yaml"
    campaign.write_text(_campaign(config=path, mission=TANK_TEST_YAML))
    return sweep(campaign, tmp_path)


def campaign_with_mission(path: Path, tmp_path: Path) -> list[str]:
    campaign = tmp_path / "campaign.yaml"
    campaign.write_text(_campaign(config=CONFIG_PATH, mission=path))
    return sweep(campaign, tmp_path)


def plot_log(path: Path, tmp_path: Path) -> list[str]:
    return ["-m", "autopilot_tools.sitl_cli", "plot", str(path), "--out", str(tmp_path / "p.png")]


def identify_log(path: Path, tmp_path: Path) -> list[str]:
    return [
        "-m",
        "autopilot_tools.sitl_cli",
        "identify",
        str(path),
        "--out",
        str(tmp_path / "fitted.yaml"),
    ]


def _campaign(config: Path, mission: Path) -> str:
    return f"""\
config: {config}
max_duration_s: 10.0
solver_time_limit_s: 1.0
scenarios:
  tank: {{mission: {mission}}}
studies:
  - {{name: paper, controller: mpc, tunings: [aggressive], scenarios: [tank]}}
report:
  scenarios: [tank]
"""


Command = Callable[[Path, Path], list[str]]
COMMANDS: tuple[Command, ...] = (
    autopilot,
    sitl,
    simulate_config,
    simulate_mission,
    mission_upload,
    sweep,
    campaign_with_config,
    campaign_with_mission,
)
CASES: list[tuple[Command, str]] = [
    *[(command, kind) for command in COMMANDS for kind in ("nested", "alias_bomb")],
    (mission_upload, "nested_json"),
    (autopilot, "device"),
    (mission_upload, "fifo"),
    *[(command, kind) for command in (plot_log, identify_log) for kind in ("device", "fifo")],
]
"""Every command with the two hostile files; each loader with every kind is tested in-process
below (the exit status is decided per command, the refusal per loader)."""
EVERY_KIND = (
    "nested",
    "alias_bomb",
    "device",
    "fifo",
    "nul",
    "python_tag",
    "huge_int",
    "unreadable",
    "symlink_loop",
    "binary",
)


@pytest.mark.parametrize(("command", "kind"), CASES, ids=[f"{c.__name__}-{k}" for c, k in CASES])
def test_a_hostile_file_exits_2_naming_it(tmp_path: Path, command: Command, kind: str) -> None:
    path = _hostile(tmp_path, kind)
    done = subprocess.run(
        capped([sys.executable, *command(path, tmp_path)]),
        capture_output=True,
        text=True,
        timeout=COMMAND_TIMEOUT_S,
        cwd=ROOT,
        check=False,
    )
    assert done.returncode == 2, done.stderr[-2000:]
    assert str(path) in done.stderr
    assert "Traceback" not in done.stderr, done.stderr[-2000:]
    assert not (tmp_path / "pwned").exists(), "a YAML tag ran code"


@pytest.mark.parametrize("kind", EVERY_KIND)
def test_the_config_loader_refuses_every_kind(tmp_path: Path, kind: str) -> None:
    path = _hostile(tmp_path, kind)
    with pytest.raises(ConfigError) as caught:
        load_config(path)
    assert caught.value.file == str(path)
    assert not (tmp_path / "pwned").exists()


@pytest.mark.parametrize("kind", (*EVERY_KIND, "nested_json"))
def test_the_mission_loader_refuses_every_kind(tmp_path: Path, kind: str) -> None:
    path = _hostile(tmp_path, kind)
    with pytest.raises(MissionFileError) as caught:
        load_mission(path)
    assert caught.value.file == str(path)
    assert not (tmp_path / "pwned").exists()
