"""The state directory's files against hostile and impossible content: refused, set aside, safe.

Each store is given every kind of file that is not one it wrote (a FIFO, a directory, a symlink
to /dev/zero, a sparse file of gigabytes, an unreadable file, binary junk) and every value it
cannot have written (a surface pressure that is not air, signing timestamps beyond 48 bits or a
day ahead of the clock, a parameter of the wrong type or out of its range). Each must come back
at once with its safe default, one note saying what and why, and the file renamed aside — never
a hang, a MemoryError or a crash (which systemd would restart for ever). Then the same against
the real daemon, under a memory cap, and the key's mode checked before a byte of it is read.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from autopilot.config import VehicleConfig
from autopilot.core.vehicle.params import ParamTable
from autopilot.errors import LinkError
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.mission_items import MAX_ITEMS, MissionItem, mission_id, waypoint
from autopilot.mavlink.signing import (
    MAX_STREAMS,
    TIMESTAMP_MAX,
    UNITS_PER_S,
    SigningState,
    Verdict,
)
from autopilot.service.stores import (
    KEY_FILE,
    KEY_MAX_BYTES,
    MISSION_FILE,
    MISSION_MAX_BYTES,
    PARAMS_FILE,
    PARAMS_MAX_BYTES,
    SURFACE_FILE,
    SURFACE_MAX_BYTES,
    TIMESTAMP_AHEAD_MAX_S,
    TIMESTAMP_FILE,
    TIMESTAMPS_MAX_BYTES,
    MissionStore,
    ParamStore,
    SigningStore,
    SurfaceStore,
    _encode,
    load_key,
    write_key,
)
from autopilot_tools.processes import capped, child_env
from tests.support import CONFIG_PATH, ROOT
from tests.support.flight import flight
from tests.support.signing import KEY, arm_message, now_stamp, signed_frame

MAX_DEPTH_M = 4.0
LOAD_TIMEOUT_S = 10.0
"""A load takes milliseconds; one still running after this would hang a start."""
HUGE_BYTES = 8 << 30
"""A sparse file this large costs no disk, and reading it whole exhausts any vehicle computer."""
MEMORY_HEADROOM_BYTES = 1 << 30
"""What the in-process loads may allocate beyond this process's size before MemoryError."""
COMMAND_TIMEOUT_S = 60.0
KINDS = ("fifo", "directory", "dev_zero", "huge", "unreadable", "binary")
SIGNED = ("--gcs-signing", "required")


# ---- helpers -------------------------------------------------------------------------------
def make_hostile(path: Path, kind: str) -> None:
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "directory":
        path.mkdir()
    elif kind == "dev_zero":
        path.symlink_to("/dev/zero")
    elif kind == "huge":
        with open(path, "wb") as stream:
            stream.truncate(HUGE_BYTES)
    elif kind == "unreadable":
        path.symlink_to("/proc/self/mem")  # a regular file whose read fails, even for root
    elif kind == "binary":
        path.write_bytes(bytes(range(256)) * 4)
    else:
        raise AssertionError(kind)


def within(timeout_s: float, call: Callable[[], Any], unblock: Callable[[], None]) -> Any:
    """``call()`` in a thread, bounded: a load that blocks fails the test instead of hanging it
    (``unblock`` then releases the thread)."""
    outcome: list[Any] = []

    def run() -> None:
        try:
            outcome.append((True, call()))
        except BaseException as exc:  # re-raised below, in the test's thread
            outcome.append((False, exc))

    worker = threading.Thread(target=run, daemon=True)
    worker.start()
    worker.join(timeout_s)
    if worker.is_alive():
        unblock()
        worker.join(timeout_s)
        raise AssertionError(f"the load did not return in {timeout_s} s: a start hangs here")
    ok, value = outcome[0]
    if not ok:
        raise value
    return value


def release_fifo(path: Path) -> Callable[[], None]:
    def unblock() -> None:
        if path.is_fifo():  # a writer that opens and closes ends a blocked reader with EOF
            os.close(os.open(path, os.O_WRONLY | os.O_NONBLOCK))

    return unblock


@pytest.fixture
def memory_capped() -> Iterator[None]:
    """The soft address-space limit at this process's size plus a headroom, for the test: an
    unbounded read fails with MemoryError instead of exhausting the machine."""
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    with open("/proc/self/status", encoding="ascii") as status:
        size_kib = next(int(line.split()[1]) for line in status if line.startswith("VmSize:"))
    cap = size_kib * 1024 + MEMORY_HEADROOM_BYTES
    resource.setrlimit(resource.RLIMIT_AS, (min(cap, hard) if hard > 0 else cap, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


@dataclass(frozen=True)
class Store:
    file: str
    load: Callable[[Path, VehicleConfig], tuple[Any, list[str]]]
    default: Callable[[VehicleConfig], Any]


def _mission(state: Path, config: VehicleConfig) -> tuple[Any, list[str]]:
    store = MissionStore(state)
    return store.load(MAX_DEPTH_M), store.notes


def _params(state: Path, config: VehicleConfig) -> tuple[Any, list[str]]:
    store = ParamStore(state)
    return store.load(ParamTable(config)), store.notes


def _surface(state: Path, config: VehicleConfig) -> tuple[Any, list[str]]:
    store = SurfaceStore(state)
    return store.load(config.service.atmospheric_hpa), store.notes


def _timestamps(state: Path, config: VehicleConfig) -> tuple[Any, list[str]]:
    write_key(state / KEY_FILE, KEY)
    store = SigningStore(state)
    signing = store.load(time.time())
    return (signing.streams, signing.floor), store.notes


STORES = {
    "mission": Store(MISSION_FILE, _mission, lambda config: ()),
    "params": Store(PARAMS_FILE, _params, lambda config: ParamTable(config).defaults()),
    "surface": Store(SURFACE_FILE, _surface, lambda config: None),
    "timestamps": Store(TIMESTAMP_FILE, _timestamps, lambda config: ({}, 0)),
}


def assert_refused(state: Path, name: str, notes: list[str], words: str) -> None:
    assert len(notes) == 1, notes
    assert name in notes[0] and "refused" in notes[0] and words in notes[0], notes[0]
    assert not os.path.lexists(state / name), "the refused file is out of the way"
    assert os.path.lexists(state / f"{name}.corrupt-1"), "and kept beside it"
    assert f"kept as {name}.corrupt-1" in notes[0]


# ---- every store against every kind of file ------------------------------------------------
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("store", sorted(STORES))
@pytest.mark.usefixtures("memory_capped")
def test_a_file_that_is_not_the_stores_is_refused_at_once_and_set_aside(
    tmp_path: Path, config: VehicleConfig, store: str, kind: str
) -> None:
    case = STORES[store]
    path = tmp_path / case.file
    make_hostile(path, kind)
    result, notes = within(LOAD_TIMEOUT_S, lambda: case.load(tmp_path, config), release_fifo(path))
    assert result == case.default(config)
    words = {
        "fifo": "not a regular file",
        "directory": "not a regular file",
        "dev_zero": "not a regular file",
        "huge": "larger than",
        "unreadable": "Input/output error",
        "binary": "not UTF-8",
    }[kind]
    assert_refused(tmp_path, case.file, notes, words)
    again, quiet = case.load(tmp_path, config)
    assert again == case.default(config) and quiet == [], "the next start finds nothing"


def test_the_bounds_hold_the_largest_files_the_service_writes(
    tmp_path: Path, config: VehicleConfig
) -> None:
    """Each bound is the store's own oracle: its largest legitimate file fits, with room."""
    wide = -1.2345678901234567e-300
    widest = MissionItem(
        seq=65535,
        frame=255,
        command=65535,
        current=255,
        autocontinue=255,
        param1=wide,
        param2=wide,
        param3=wide,
        param4=wide,
        x=-(2**31),
        y=-(2**31),
        z=wide,
        mission_type=255,
    )
    items = (widest,) * MAX_ITEMS
    assert 2 * len(_encode(items, mission_id(items))) < MISSION_MAX_BYTES
    long = 1 / 3
    flown = tuple(waypoint(i, 2.0 + long, 10.0 + long, 0.1 + long) for i in range(MAX_ITEMS))
    MissionStore(tmp_path).replace(flown, MAX_DEPTH_M)
    assert MissionStore(tmp_path).load(MAX_DEPTH_M) == flown
    table = ParamTable(config)
    ParamStore(tmp_path).save({name: value + long for name, value in table.defaults().items()})
    assert 8 * (tmp_path / PARAMS_FILE).stat().st_size < PARAMS_MAX_BYTES
    SurfaceStore(tmp_path).save(1013.25 + long)
    assert 8 * (tmp_path / SURFACE_FILE).stat().st_size < SURFACE_MAX_BYTES
    streams = {(255, 255, 255 - i): TIMESTAMP_MAX - i for i in range(MAX_STREAMS)}
    full = SigningState(KEY, timestamp=TIMESTAMP_MAX, streams=streams, floor=TIMESTAMP_MAX - 99)
    write_key(tmp_path / KEY_FILE, KEY)
    assert 2 * (tmp_path / KEY_FILE).stat().st_size < KEY_MAX_BYTES
    SigningStore(tmp_path).save(full)
    assert 8 * (tmp_path / TIMESTAMP_FILE).stat().st_size < TIMESTAMPS_MAX_BYTES
    clock_unset_s = 0.0  # a far-future stored timestamp is all there is without a clock
    assert SigningStore(tmp_path).load(clock_unset_s).streams == streams


# ---- values a store cannot have written ----------------------------------------------------
def _surface_file(state: Path, hpa_literal: str) -> None:
    text = f'{{"format": "delphin-autopilot surface", "hpa": {hpa_literal}, "calibrated": "x"}}'
    (state / SURFACE_FILE).write_text(text)


@pytest.mark.parametrize(
    "hpa", ["1100", "500", "1e-300", "-1013.25", "0", "1e400", "NaN", '"1013.25"', "true", "null"]
)
def test_a_stored_surface_that_is_not_air_pressure_is_not_trusted(
    tmp_path: Path, config: VehicleConfig, hpa: str
) -> None:
    """Trusted, 1100 hPa would make a restart at 2.40 m measure 1.51 m, and 500 hPa or 1e-300
    would keep the vehicle from ever being ready. The stored surface must be one it could have
    calibrated."""
    _surface_file(tmp_path, hpa)
    store = SurfaceStore(tmp_path)
    assert store.load(config.service.atmospheric_hpa) is None
    assert_refused(tmp_path, SURFACE_FILE, store.notes, "not an air pressure (870..1090 hPa)")


@pytest.mark.parametrize("hpa", ["870", "1013.25", "1090"])
def test_a_stored_surface_within_the_air_pressure_range_is_used(
    tmp_path: Path, config: VehicleConfig, hpa: str
) -> None:
    _surface_file(tmp_path, hpa)
    store = SurfaceStore(tmp_path)
    assert store.load(config.service.atmospheric_hpa) == float(hpa)
    assert store.notes == []


def _timestamp_cases() -> list[tuple[str, dict[str, Any], str]]:
    now = now_stamp()
    stream = [7, 255, 190]
    return [
        ("2^60", {"timestamp": 2**60, "floor": 0, "streams": []}, "not a 48-bit timestamp"),
        ("stream 2^60", {"timestamp": now, "streams": [[*stream, 2**60]]}, "48-bit"),
        ("floor 2^60", {"timestamp": now, "floor": 2**60, "streams": []}, "48-bit"),
        ("negative", {"timestamp": -1, "streams": []}, "48-bit"),
        ("text", {"timestamp": str(now), "streams": []}, "48-bit"),
        ("bool", {"timestamp": True, "streams": []}, "48-bit"),
        ("a day ahead", {"timestamp": now + 2 * 86_400 * UNITS_PER_S, "streams": []}, "ahead"),
        ("stream ahead", {"timestamp": now, "streams": [[*stream, now + 1]]}, "after its local"),
        ("too many", {"timestamp": now, "streams": [[1, 1, i, 1] for i in range(65)]}, "at most"),
        ("bad ids", {"timestamp": now, "streams": [[256, 1, 1, now]]}, "not [link"),
        ("no streams", {"timestamp": now}, "list of streams"),
    ]


@pytest.mark.parametrize(
    ("document", "words"),
    [case[1:] for case in _timestamp_cases()],
    ids=[case[0] for case in _timestamp_cases()],
)
def test_impossible_signing_timestamps_are_refused_and_the_clock_used(
    tmp_path: Path, document: dict[str, Any], words: str
) -> None:
    """Kept, 2^60 (or a day ahead) would refuse every new ground station's stream."""
    write_key(tmp_path / KEY_FILE, KEY)
    (tmp_path / TIMESTAMP_FILE).write_text(json.dumps(document))
    before = now_stamp()
    store = SigningStore(tmp_path)
    state = store.load(time.time())
    assert before <= state.timestamp <= now_stamp(), "from the clock"
    assert state.streams == {} and state.floor == 0
    assert_refused(tmp_path, TIMESTAMP_FILE, store.notes, words)
    keyed = signed_frame(arm_message(), KEY, now_stamp())
    assert state.verify(keyed, 76) is Verdict.ACCEPTED, "a keyed ground station is obeyed"


def test_stored_timestamps_ahead_of_an_unset_clock_are_all_there_is(tmp_path: Path) -> None:
    """A vehicle computer without a battery clock boots in 1970: the stored timestamps are what
    the spec stores them for, and they are kept however far ahead of that clock they are."""
    write_key(tmp_path / KEY_FILE, KEY)
    ahead = now_stamp() + int(2 * TIMESTAMP_AHEAD_MAX_S) * UNITS_PER_S
    stored = {"timestamp": ahead, "floor": 5, "streams": [[7, 255, 190, ahead]]}
    (tmp_path / TIMESTAMP_FILE).write_text(json.dumps(stored))
    booted_in_1970_s = 30.0
    state = SigningStore(tmp_path).load(booted_in_1970_s)
    assert state.timestamp == ahead and state.streams == {(7, 255, 190): ahead}


def _params_cases() -> list[tuple[str, str, str]]:
    return [
        ("text", '{"MPC_NP": "80"}', "MPC_NP is '80', not a number"),
        ("bool", '{"MPC_NP": true}', "not a number"),
        ("null", '{"MPC_NP": null}', "not a number"),
        ("list", '{"MPC_NP": [80]}', "not a number"),
        ("beyond a double", '{"MPC_NP": 1' + "0" * 400 + "}", "not a number"),
        ("infinite", '{"MPC_NP": 1e400}', "not a finite number"),
        ("out of range", '{"MPC_NP": 0}', "outside"),
        ("fractional", '{"MPC_NP": 80.5}', "whole number"),
        ("a rule between two", '{"MPC_NP": 5, "MPC_NC": 10}', "exceeds prediction horizon"),
        ("not an object", "[1, 2]", "not a JSON object"),
    ]


@pytest.mark.parametrize(
    ("text", "words"), [c[1:] for c in _params_cases()], ids=[c[0] for c in _params_cases()]
)
def test_a_stored_parameter_of_the_wrong_type_or_range_refuses_the_set(
    tmp_path: Path, config: VehicleConfig, text: str, words: str
) -> None:
    """Dropping a wrongly typed entry and flying the rest would fly a set the operator never
    had: the whole set is refused, said, and the config's flown."""
    (tmp_path / PARAMS_FILE).write_text(text)
    store = ParamStore(tmp_path)
    table = ParamTable(config)
    assert store.load(table) == table.defaults()
    assert_refused(tmp_path, PARAMS_FILE, store.notes, words)


def test_a_stored_parameter_the_table_does_not_have_is_said_and_skipped(
    tmp_path: Path, config: VehicleConfig
) -> None:
    (tmp_path / PARAMS_FILE).write_text('{"MPC_RW": 3.5, "MPC_GONE": 1}')
    store = ParamStore(tmp_path)
    assert store.load(ParamTable(config))["MPC_RW"] == 3.5
    (note,) = store.notes
    assert "no parameter 'MPC_GONE'" in note
    assert (tmp_path / PARAMS_FILE).exists(), "not refused: the set itself is good"


# ---- the key -------------------------------------------------------------------------------
@pytest.mark.usefixtures("memory_capped")
def test_a_world_readable_key_is_refused_before_a_byte_is_read(tmp_path: Path) -> None:
    """A sparse 8 GiB key readable by all: refused on its mode, from the open file's status."""
    path = tmp_path / KEY_FILE
    make_hostile(path, "huge")
    path.chmod(0o644)
    with pytest.raises(LinkError, match=r"mode 0644\): chmod 600 it"):
        within(LOAD_TIMEOUT_S, lambda: load_key(path), lambda: None)


@pytest.mark.parametrize("kind", ["fifo", "dev_zero", "huge", "directory"])
@pytest.mark.usefixtures("memory_capped")
def test_a_key_that_is_not_a_small_private_file_is_refused(tmp_path: Path, kind: str) -> None:
    path = tmp_path / KEY_FILE
    make_hostile(path, kind)
    if kind != "dev_zero":  # a symlink's own mode is not the point: /dev/zero is 0666
        path.chmod(0o600)
    words = "larger than" if kind == "huge" else "not a regular file"
    with pytest.raises(LinkError, match=words):
        within(LOAD_TIMEOUT_S, lambda: load_key(path), release_fifo(path))
    assert os.path.lexists(path), "the operator's key is never moved"


# ---- the real daemon -----------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["fifo", "directory", "dev_zero", "huge"])
def test_the_service_starts_past_hostile_state_files_and_says_so(tmp_path: Path, kind: str) -> None:
    """Every state file of one hostile kind, under a memory cap: the service comes up ready,
    says which files it refused, and flies; read without the guard, a FIFO would hang the start
    and /dev/zero or a huge file be a MemoryError on every start (a restart loop)."""
    state = tmp_path / "state"
    state.mkdir()
    write_key(state / KEY_FILE, KEY)
    files = (MISSION_FILE, PARAMS_FILE, SURFACE_FILE, TIMESTAMP_FILE)
    for name in files:
        make_hostile(state / name, kind)
    with flight(tmp_path, daemon_extra=SIGNED, memory_capped=True) as f:
        f.gcs.setup_signing(KEY)
        for name in files:
            assert "refused" in f.wait_text(f"{name} refused")
            assert os.path.lexists(state / f"{name}.corrupt-1")
        assert f.gcs.arm(True) == mavlink2.MAV_RESULT_ACCEPTED
        assert f.gcs.arm(False) == mavlink2.MAV_RESULT_ACCEPTED
        f.stop()
    assert "Traceback" not in f.daemon.log()


def test_impossible_stored_values_are_refused_said_and_replaced(
    tmp_path: Path, config: VehicleConfig
) -> None:
    """A mistyped parameter, timestamps of 2^60 and a surface of 500 hPa, at one start: each
    said, the config's parameters in force, ground stations obeyed, the surface calibrated."""
    state = tmp_path / "state"
    state.mkdir()
    write_key(state / KEY_FILE, KEY)
    (state / PARAMS_FILE).write_text('{"MPC_NP": "120", "MPC_RW": 3.5}')
    (state / TIMESTAMP_FILE).write_text(json.dumps({"timestamp": 2**60, "streams": []}))
    _surface_file(state, "500")
    defaults = ParamTable(config).defaults()
    with flight(tmp_path, daemon_extra=SIGNED) as f:
        f.gcs.setup_signing(KEY)
        assert "MPC_NP is '120', not a number" in f.wait_text(f"{PARAMS_FILE} refused")
        assert "48-bit" in f.wait_text(f"{TIMESTAMP_FILE} refused")
        assert "500 hPa" in f.wait_text(f"{SURFACE_FILE} refused")
        f.wait_text("surface pressure 101")
        params = f.gcs.params()
        assert params["MPC_NP"] == defaults["MPC_NP"] and params["MPC_RW"] == defaults["MPC_RW"]
        assert f.gcs.arm(True) == mavlink2.MAV_RESULT_ACCEPTED, "the keyed station is obeyed"
        assert f.gcs.arm(False) == mavlink2.MAV_RESULT_ACCEPTED
        f.stop()


def test_a_world_readable_huge_key_stops_the_service_with_exit_2_at_once(tmp_path: Path) -> None:
    """Under a memory cap: the key's mode is read from the open file before its bytes, so an
    8 GiB key readable by all is refused by name, not read until memory runs out."""
    state = tmp_path / "state"
    state.mkdir()
    make_hostile(state / KEY_FILE, "huge")
    (state / KEY_FILE).chmod(0o644)
    args = [
        sys.executable,
        "-m",
        "autopilot",
        "--config",
        str(CONFIG_PATH),
        "--state-dir",
        str(state),
        "--log-dir",
        str(tmp_path / "logs"),
        "--vehicle",
        "udpout:127.0.0.1:9",
        "--gcs",
        "udpout:127.0.0.1:9",
        *SIGNED,
    ]
    done = subprocess.run(
        capped(args),
        capture_output=True,
        text=True,
        timeout=COMMAND_TIMEOUT_S,
        cwd=ROOT,
        env=child_env(),
        check=False,
    )
    assert done.returncode == 2, done.stderr[-2000:]
    assert f"{state / KEY_FILE}: accessible by group or others (mode 0644)" in done.stderr
    assert "Traceback" not in done.stderr
