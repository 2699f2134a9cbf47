"""The mission store: survives a restart, writes atomically, never crashes on a bad file.

The store is the state directory's file only; the mission in force is the mission server's.
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import replace
from pathlib import Path

import pytest

from autopilot.config import load_config
from autopilot.core.vehicle.params import ParamTable
from autopilot.errors import MissionError
from autopilot.mavlink.mission_items import as_transmitted, mission_id, waypoint
from autopilot.service.stores import MISSION_FILE, MissionStore, ParamStore, SurfaceStore
from autopilot_tools.ground.missionfile import load_mission
from tests.support import CONFIG_PATH, ROOT

MAX_DEPTH_M = 4.0
TANK_TEST = load_mission(ROOT / "configs" / "missions" / "tank_test.waypoints")
OTHER = tuple(as_transmitted(waypoint(i, 0.5 + i, 10.0)) for i in range(2))


def test_a_fresh_directory_gives_an_empty_mission_and_a_warning(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    with caplog.at_level(logging.WARNING, logger="autopilot.service.stores"):
        items = MissionStore(tmp_path / "state").load(MAX_DEPTH_M)
    assert items == ()
    assert "empty mission" in caplog.text
    assert (tmp_path / "state").is_dir()


def test_the_mission_survives_a_restart_field_for_field(tmp_path: Path) -> None:
    nan_yaw = (*TANK_TEST[:2], replace(TANK_TEST[2], param4=math.nan), *TANK_TEST[3:])
    store = MissionStore(tmp_path)
    ident = store.replace(nan_yaw, MAX_DEPTH_M)
    assert ident == mission_id(nan_yaw) != 0
    again = MissionStore(tmp_path).load(MAX_DEPTH_M)
    assert mission_id(again) == ident
    assert again[:2] == nan_yaw[:2]
    assert math.isnan(again[2].param4)
    assert again[3:] == nan_yaw[3:]


def test_clear_persists_an_empty_mission(tmp_path: Path) -> None:
    store = MissionStore(tmp_path)
    store.replace(TANK_TEST, MAX_DEPTH_M)
    assert store.replace((), MAX_DEPTH_M) == 0
    assert MissionStore(tmp_path).load(MAX_DEPTH_M) == ()


def test_a_write_follows_temp_fsync_replace_fsync_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    store = MissionStore(tmp_path)
    calls: list[str] = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd: int) -> None:
        calls.append("fsync dir" if os.path.isdir(f"/proc/self/fd/{fd}") else "fsync file")
        real_fsync(fd)

    def replace_(src: str, dst: str) -> None:
        assert Path(src).parent == tmp_path and Path(src).name.endswith(".tmp")
        calls.append("replace")
        real_replace(src, dst)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace_)
    store.replace(TANK_TEST, MAX_DEPTH_M)
    assert calls == ["fsync file", "replace", "fsync dir"]


def test_a_write_interrupted_before_the_rename_leaves_the_old_mission(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    store = MissionStore(tmp_path)
    store.replace(TANK_TEST, MAX_DEPTH_M)

    def crash(src: str, dst: str) -> None:
        raise OSError("power lost")

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(OSError, match="power lost"):
        store.replace(OTHER, MAX_DEPTH_M)
    assert [p.name for p in tmp_path.iterdir()] == [MISSION_FILE]
    monkeypatch.undo()
    assert MissionStore(tmp_path).load(MAX_DEPTH_M) == TANK_TEST


def test_a_temporary_left_by_a_killed_writer_is_ignored_and_removed(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    MissionStore(tmp_path).replace(TANK_TEST, MAX_DEPTH_M)
    half_written = tmp_path / f".{MISSION_FILE}.abc123.tmp"
    half_written.write_text('{"format": "delphin-autopilot mission", "items": [{"se')
    with caplog.at_level(logging.INFO, logger="autopilot.service.stores"):
        items = MissionStore(tmp_path).load(MAX_DEPTH_M)
    assert items == TANK_TEST
    assert not half_written.exists()
    assert "interrupted" in caplog.text


@pytest.mark.parametrize(
    ("content", "words"),
    [
        ("{not json", "not valid JSON"),
        ('{"format": "something else", "version": 1, "items": []}', "is not a"),
        ('{"format": "delphin-autopilot mission", "version": 9, "items": []}', "version"),
        ('{"format": "delphin-autopilot mission", "version": 1, "mission_id": 0}', "no list"),
        (None, "does not match"),
        ("", "not valid JSON"),
    ],
)
def test_a_corrupt_file_gives_an_empty_mission_and_is_kept_aside(
    tmp_path: Path, caplog: pytest.LogCaptureFixture, content: str | None, words: str
) -> None:
    MissionStore(tmp_path).replace(TANK_TEST, MAX_DEPTH_M)
    path = tmp_path / MISSION_FILE
    if content is None:  # a hand edit that leaves the JSON valid but changes an item
        content = path.read_text().replace('"z": -3.0', '"z": -2.5')
    path.write_text(content)
    with caplog.at_level(logging.WARNING, logger="autopilot.service.stores"):
        again = MissionStore(tmp_path).load(MAX_DEPTH_M)
    assert again == ()
    assert words in caplog.text
    kept = tmp_path / f"{MISSION_FILE}.corrupt-1"
    assert kept.read_text() == content
    assert not path.exists()
    MissionStore(tmp_path).load(MAX_DEPTH_M)  # a second start is quiet and finds no file
    assert not (tmp_path / f"{MISSION_FILE}.corrupt-2").exists()


def test_a_mission_deeper_than_a_new_maximum_is_not_flown_after_restart(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    MissionStore(tmp_path).replace(TANK_TEST, MAX_DEPTH_M)
    with caplog.at_level(logging.WARNING, logger="autopilot.service.stores"):
        items = MissionStore(tmp_path).load(max_depth_m=2.5)
    assert items == ()
    assert "maximum depth 2.5" in caplog.text


def test_replace_refuses_an_invalid_mission_and_keeps_the_old(tmp_path: Path) -> None:
    store = MissionStore(tmp_path)
    store.replace(TANK_TEST, MAX_DEPTH_M)
    with pytest.raises(MissionError):
        store.replace((replace(OTHER[0], z=-9.0),), MAX_DEPTH_M)
    assert MissionStore(tmp_path).load(MAX_DEPTH_M) == TANK_TEST


def test_state_files_nested_beyond_the_stack_are_corrupt_not_fatal(tmp_path: Path) -> None:
    """A hand-made or hostile mission.json, params.json or surface.json must not crash a start
    (a RecursionError exits 1, and systemd restarts a crash for ever)."""
    nested = "[" * 2000 + "]" * 2000  # within every file's bound, beyond the recursion limit
    for name in (MISSION_FILE, "surface.json", "params.json"):
        (tmp_path / name).write_text(nested, encoding="utf-8")
    assert MissionStore(tmp_path).load(MAX_DEPTH_M) == ()
    assert (tmp_path / f"{MISSION_FILE}.corrupt-1").exists()
    config = load_config(CONFIG_PATH)
    assert SurfaceStore(tmp_path).load(config.service.atmospheric_hpa) is None
    table = ParamTable(config)
    params = ParamStore(tmp_path)
    assert params.load(table) == table.defaults()
    assert any("RecursionError" in note for note in params.notes)
    assert (tmp_path / "params.json.corrupt-1").exists()
