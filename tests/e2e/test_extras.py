"""Options that need an extra check it before any work starts, and name the extra to install.

Each command runs in an environment that really lacks the extra's package: this interpreter
without its site-packages (``-S``), on a copy of them made of links to every entry but that
package's, and the checkout. The import fails as it would after ``pip install
delphin-autopilot`` without the extra; nothing in the import machinery is replaced.
"""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from tests.support import ROOT

MATPLOTLIB = ("matplotlib", "mpl_toolkits", "pylab")
TIMEOUT_S = 120.0


def without(tmp_path: Path, hidden: tuple[str, ...]) -> dict[str, str]:
    """An environment whose packages are this one's but ``hidden`` (names, dist-info and all)."""
    site = Path(sysconfig.get_paths()["purelib"])
    links = tmp_path / "site-packages"
    links.mkdir()
    for entry in site.iterdir():
        if not entry.name.lower().startswith(hidden):
            (links / entry.name).symlink_to(entry)
    return {**os.environ, "PYTHONPATH": os.pathsep.join((str(ROOT), str(links)))}


def run(
    env: dict[str, str], cwd: Path, module: str, *args: str
) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-S", "-m", module, *args],
        env=env,
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
        check=False,
    )


def test_the_environment_really_lacks_the_package(tmp_path: Path) -> None:
    env = without(tmp_path, MATPLOTLIB)
    done = run(env, tmp_path, "autopilot_tools.sitl_cli", "--version")
    assert done.returncode == 0, done.stderr
    probe = subprocess.run(
        [sys.executable, "-S", "-c", "import matplotlib"],
        env=env,
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
        check=False,
    )
    assert "ModuleNotFoundError" in probe.stderr


MODULES = {
    "sitl": "autopilot_tools.sitl_cli",
    "demo": "autopilot_tools.demo",
    "bench": "autopilot_tools.bench.cli",
}
CASES = [
    (MATPLOTLIB, "sitl simulate --out run.csv --plot run.png", "plot"),
    (MATPLOTLIB, "sitl plot run.csv --out run.png", "plot"),
    (MATPLOTLIB, "sitl identify run.csv --out fit.yaml --plot fit.png", "plot"),
    (MATPLOTLIB, "sitl sweep campaign.yaml", "campaign"),
    (("distributed",), "sitl sweep campaign.yaml --scheduler tcp://127.0.0.1:1", "campaign"),
    (MATPLOTLIB, "demo --out-dir demo", "plot"),
    (("cvxpy",), "bench --quick", "bench"),
]
"""(what is missing, the command line, the extra it needs)."""


@pytest.mark.parametrize(("hidden", "command", "extra"), CASES)
def test_an_option_that_needs_an_extra_stops_before_the_work_and_names_it(
    tmp_path: Path, hidden: tuple[str, ...], command: str, extra: str
) -> None:
    """Nothing is flown, swept, started or written: before, ``simulate --plot`` flew the whole
    run and then died with a raw ModuleNotFoundError."""
    work = tmp_path / "work"
    work.mkdir()
    program, *args = command.split()
    done = run(without(tmp_path, hidden), work, MODULES[program], *args)
    assert done.returncode == 2, done.stdout + done.stderr
    assert f"pip install 'delphin-autopilot[{extra}]'" in done.stderr
    assert "Traceback" not in done.stderr
    assert list(work.iterdir()) == [], "nothing written"
