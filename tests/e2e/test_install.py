"""The set-up: the lock agrees with pyproject.toml, and the package installs and flies without a C
compiler (its kernels then run in Python) with the figures of the compiled path."""

from __future__ import annotations

import csv
import math
import os
import re
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

from tests.support import ROOT

LOCKS = ROOT / "requirements"
SAME_FIGURES = 1e-9
"""The Python kernels give the compiled ones' floats bit for bit; this leaves room for nothing but
the CSV's own rounding."""
TIMED_COLUMNS = {"solve_us", "step_us", "iterations"}
"""Wall-clock figures (and OSQP's iteration count under its wall-clock cap) vary run to run."""

PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s\\;]+)")


def pins(lock: Path) -> dict[str, str]:
    """The versions a lock pins, by canonical name; every pin must carry hashes."""
    found: dict[str, str] = {}
    text = lock.read_text()
    for block in re.split(r"\n(?=[A-Za-z0-9])", text):
        match = PIN.match(block)
        if match is None:
            continue
        assert "--hash=sha256:" in block, f"{lock.name}: {match.group(1)} is pinned without hashes"
        found[canonicalize_name(match.group(1))] = match.group(2)
    return found


def declared() -> dict[str, list[Requirement]]:
    """pyproject.toml's requirements: the runtime set, each extra, and the build's."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    groups = {"runtime": project["project"]["dependencies"]}
    groups.update(project["project"]["optional-dependencies"])
    groups["build"] = project["build-system"]["requires"]
    return {name: [Requirement(text) for text in reqs] for name, reqs in groups.items()}


def unmet(requirements: list[Requirement], locked: dict[str, str]) -> list[str]:
    problems = []
    for req in requirements:
        if req.marker is not None and not req.marker.evaluate():
            continue
        version = locked.get(canonicalize_name(req.name))
        if version is None:
            problems.append(f"{req}: not in the lock")
        elif not req.specifier.contains(version, prereleases=True):
            problems.append(f"{req}: the lock has {version}")
    return problems


def test_the_test_lock_satisfies_every_requirement_of_pyproject() -> None:
    """Every declared requirement, of every extra and of the build, is pinned within its range:
    a change to pyproject.toml without `make lock` fails here."""
    locked = pins(LOCKS / "test.txt")
    problems = [p for reqs in declared().values() for p in unmet(reqs, locked)]
    assert not problems, "requirements/test.txt disagrees with pyproject.toml (make lock): " + (
        "; ".join(problems)
    )


def test_the_demo_lock_is_the_test_locks_subset_for_the_main_job() -> None:
    groups = declared()
    demo, test = pins(LOCKS / "demo.txt"), pins(LOCKS / "test.txt")
    problems = unmet(groups["runtime"] + groups["plot"] + groups["build"], demo)
    assert not problems, "requirements/demo.txt disagrees with pyproject.toml: " + "; ".join(
        problems
    )
    differ = {name: (v, test.get(name)) for name, v in demo.items() if test.get(name) != v}
    assert not differ, f"the demo lock pins other versions than the test lock: {differ}"


def test_the_lock_names_no_index_or_host() -> None:
    """A lock is portable: versions and hashes only, no index URL or find-links of this machine."""
    for lock in LOCKS.glob("*.txt"):
        text = lock.read_text()
        assert "--index-url" not in text and "--extra-index-url" not in text, lock.name
        assert "--find-links" not in text and "://" not in text, lock.name


def _run(argv: list[str], cwd: Path, env: dict[str, str] | None = None) -> str:
    done = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, check=False)
    assert done.returncode == 0, f"{' '.join(argv)} failed:\n{done.stdout}\n{done.stderr}"
    return done.stdout + done.stderr


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def _largest_difference(a: list[dict[str, str]], b: list[dict[str, str]]) -> float:
    assert len(a) == len(b), f"{len(a)} rows against {len(b)}"
    largest = 0.0
    for row_a, row_b in zip(a, b, strict=True):
        for key, text in row_a.items():
            if key in TIMED_COLUMNS:
                continue
            try:
                x, y = float(text), float(row_b[key])
            except ValueError:
                assert text == row_b[key], f"{key}: {text!r} against {row_b[key]!r}"
                continue
            if math.isnan(x) and math.isnan(y):
                continue
            largest = max(largest, abs(x - y))
    return largest


@pytest.mark.timeout(900)
def test_a_wheel_built_without_a_compiler_installs_and_flies_the_same(tmp_path: Path) -> None:
    """CC=false: the build says in one line that the kernels were left out, the wheel carries no
    compiled module, and installed into a fresh venv from the lock it flies the tank test with
    the paper's and the drag-aware tunings to the compiled path's figures."""
    env = {**os.environ, "CC": "false", "LDSHARED": "false"}
    dist = tmp_path / "dist"
    built = _run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "-v",
            "--no-deps",
            "--no-build-isolation",
            "--wheel-dir",
            str(dist),
            str(ROOT),
        ],
        tmp_path,
        env,
    )
    assert "compiled kernels not built" in built
    (wheel,) = dist.glob("*.whl")
    with zipfile.ZipFile(wheel) as archive:
        compiled = [name for name in archive.namelist() if name.endswith((".so", ".pyd"))]
    assert not compiled, compiled
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", str(venv)], tmp_path)
    python = venv / "bin" / "python"
    pip = [str(python), "-m", "pip", "install", "--quiet", "--disable-pip-version-check"]
    _run([*pip, "--require-hashes", "--no-deps", "-r", str(LOCKS / "demo.txt")], tmp_path)
    _run([*pip, "--no-deps", str(wheel)], tmp_path)
    away = tmp_path / "elsewhere"
    away.mkdir()
    which = _run(
        [
            str(python),
            "-c",
            "from autopilot.core.control.drag_aware import kernels as k; print(k.IMPLEMENTATION)",
        ],
        away,
    )
    assert which.strip() == "Python"
    _run([str(venv / "bin" / "autopilot"), "--help"], away)
    here = Path(sys.executable).parent
    for tuning in ("aggressive", "drag_aware"):
        runs = {}
        for name, sitl in (
            ("python", venv / "bin" / "autopilot-sitl"),
            ("compiled", here / "autopilot-sitl"),
        ):
            out = away / f"{tuning}-{name}.csv"
            argv = [str(sitl), "simulate", "--mission", "tank_test", "--tuning", tuning]
            _run([*argv, "--out", str(out)], away)
            runs[name] = _rows(out)
        difference = _largest_difference(runs["python"], runs["compiled"])
        assert difference <= SAME_FIGURES, f"{tuning}: the paths differ by {difference}"
