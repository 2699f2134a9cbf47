"""pymavlink's own mavlogdump.py reads the demo's tlog whole, as the README tells a user to.

The demo (the lockstep SITL, the daemon and its ground station as real processes) flies the
tank test and the daemon writes the tlog. mavlogdump.py then runs exactly as installed, with
``MDEF`` naming the dialect's generated definitions and ``--dialect delphin``: pymavlink finds
no such module among its dialects, so it generates one from ``$MDEF/v1.0/delphin.xml`` into
its own dialects folder. That folder belongs to a private image of the installed pymavlink
package (its files linked, the generator copied, so that pymavlink writes into the image),
so the test sees that generation happen every time and leaves the real install untouched.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pymavlink
import pytest

from autopilot.mavlink.dialect import NAME, definitions_dir
from autopilot.mavlink.mission_items import mission_id
from autopilot_tools.ground.missionfile import load_mission
from tests.support import ROOT

TANK_TEST = ROOT / "configs" / "missions" / "tank_test.yaml"
DEMO_TIMEOUT_S = 240.0
DUMP_TIMEOUT_S = 120.0
ESC_STATUS = re.compile(r": ESC_STATUS \{index : 0, time_usec : \d+, rpm : \[-?\d+, -?\d+, 0, 0\]")
MISSION_ACK = re.compile(r": MISSION_ACK \{.*type : 0, mission_type : 0, opaque_id : (\d+)\}")
MISSION_CURRENT = re.compile(r": MISSION_CURRENT \{seq : \d+, .*, mission_id : (\d+),")


def mavlogdump() -> Path:
    found = Path(sys.executable).with_name("mavlogdump.py")
    if not found.exists():
        pytest.skip("mavlogdump.py is not installed beside this Python")
    return found


@pytest.fixture(scope="module")
def demo_tlog(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("demo")
    proc = subprocess.run(
        [sys.executable, "-m", "autopilot_tools.demo", "--out-dir", str(out)],
        capture_output=True,
        text=True,
        timeout=DEMO_TIMEOUT_S,
        cwd=ROOT,
        check=False,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    (tlog,) = sorted((out / "logs").glob("flight-*.tlog"))
    return tlog


def pymavlink_image(site: Path) -> Path:
    """``site/pymavlink``: the installed package's files linked, its generator copied."""
    installed = Path(pymavlink.__file__).resolve().parent
    image = site / "pymavlink"
    shutil.copytree(installed, image, copy_function=os.symlink)
    # mavgen finds the dialects folder to write into from its own path, resolved.
    generator = image / "generator"
    shutil.rmtree(generator)
    shutil.copytree(installed / "generator", generator)
    return image


def dump(tlog: Path, site: Path, *args: str) -> str:
    env = dict(os.environ, PYTHONPATH=str(site), MDEF=str(definitions_dir()))
    proc = subprocess.run(
        [sys.executable, str(mavlogdump()), *args, str(tlog)],
        capture_output=True,
        text=True,
        timeout=DUMP_TIMEOUT_S,
        env=env,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout


def test_mavlogdump_prints_esc_status_and_the_plan_ids_by_name(
    demo_tlog: Path, tmp_path: Path
) -> None:
    image = pymavlink_image(tmp_path)
    generated = image / "dialects" / "v20" / f"{NAME}.py"
    installed = Path(pymavlink.__file__).resolve().parent / "dialects" / "v20" / f"{NAME}.py"
    before = installed.exists() and installed.stat().st_mtime_ns
    assert not generated.exists()
    out = dump(demo_tlog, tmp_path, "--dialect", NAME)
    assert generated.is_file(), "pymavlink generated the dialect from MDEF, in the image"
    after = installed.exists() and installed.stat().st_mtime_ns
    assert after == before, "the installed pymavlink is left as it was"
    assert "UNKNOWN" not in out
    assert len(ESC_STATUS.findall(out)) > 1000, out[:2000]
    plan = mission_id(load_mission(TANK_TEST))
    assert plan in {int(ident) for ident in MISSION_ACK.findall(out)}
    assert {int(ident) for ident in MISSION_CURRENT.findall(out)} >= {plan}


def test_pymavlinks_own_dialects_cannot_name_esc_status(demo_tlog: Path, tmp_path: Path) -> None:
    """Why the dialect exists: pymavlink 2.4.50's common set reads 291 as an unknown message."""
    out = dump(demo_tlog, tmp_path, "--dialect", "common", "--types", "UNKNOWN_291,ESC_STATUS")
    assert "UNKNOWN_291" in out
    assert "ESC_STATUS" not in out
