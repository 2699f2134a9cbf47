"""Log retention over a long lockstep run of the real processes (the SITL and the daemon)
under a small size limit."""

from __future__ import annotations

import os
import re
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from autopilot.config.service import MAX_LOG_MB, MB
from autopilot.runlog import read_run_log
from autopilot.service.retention import DAY_S
from tests.e2e.test_service import tlog_frames
from tests.support import CONFIG_PATH
from tests.support.flight import flight

HOUR_S = 3600.0

LIMIT_MB = 4.0
CHECK_INTERVAL_S = 0.2
OLD_STARTS = 24
OLD_RUN_BYTES = 25_000
OLD_TLOG_BYTES = 100_000
"""24 earlier starts of 125 kB: 3 MB of the 4 MB limit."""
GROWN_BYTES = 3_000_000
"""Run until this start's two files hold this much: about 11 minutes of vehicle time at the
service's 16 MB an hour, in lockstep, and at least 16 of the earlier starts must go for it."""
GROW_TIMEOUT_S = 240.0

REMOVED = re.compile(
    r"log retention: removed .* \((\d+) bytes, oldest first\); (\d+) bytes kept, "
    r"(\d+) of them being written"
)


@dataclass(frozen=True)
class Snapshot:
    written_bytes: int
    """The files being written, as the last removal the daemon had logged measured them."""
    files: dict[str, tuple[int, int]]
    """name → (size, inode)"""


def _retention_config(tmp_path: Path, min_free_mb: float) -> Path:
    text = CONFIG_PATH.read_text()
    start = text.index("  log_retention:")
    end = text.index("\n\n", start)
    block = (
        "  log_retention:             # a small limit, checked often, for the test\n"
        f"    max_total_mb: {LIMIT_MB}\n"
        "    max_age_days: 30.0\n"
        f"    min_free_mb: {min_free_mb}\n"
        f"    check_interval_s: {CHECK_INTERVAL_S}\n"
    )
    path = tmp_path / "retention.yaml"
    path.write_text(text[:start] + block + text[end + 1 :])
    return path


def _earlier_starts(logs: Path) -> list[str]:
    """Earlier runs' files, oldest first; the oldest is past the age limit, and named as if newest
    (its clock was wrong): age is by when a file was last written, not by its name."""
    logs.mkdir()
    now = time.time()
    stamps = ["29991231-000000"] + [f"20260101-{i:06d}" for i in range(OLD_STARTS)]
    ages_s = [100 * DAY_S] + [(OLD_STARTS - i) * HOUR_S for i in range(OLD_STARTS)]
    for stamp, age_s in zip(stamps, ages_s, strict=True):
        for name, size in (
            (f"run-{stamp}.csv", OLD_RUN_BYTES),
            (f"flight-{stamp}.tlog", OLD_TLOG_BYTES),
        ):
            path = logs / name
            path.write_bytes(os.urandom(size))
            os.utime(path, (now - age_s, now - age_s))
    (logs / "notes.txt").write_bytes(b"kept: not the service's own\n" * 40_000)
    return stamps


def _check_every_snapshot(
    snapshots: list[Snapshot], old_names: list[list[str]], limit: float
) -> list[str]:
    """This start's files there and growing, the earlier ones gone oldest first, the limit held;
    returns this start's file names (tlog, run log)."""
    first = snapshots[0].files
    current = sorted(n for n in first if n != "notes.txt" and not any(n in p for p in old_names))
    assert [n.split("-")[0] for n in current] == ["flight", "run"], current
    sizes = dict.fromkeys(current, 0)
    for snap in snapshots:
        for name in current:  # the same files (inodes), only growing
            size, inode = snap.files[name]
            assert inode == first[name][1] and size >= sizes[name], name
            sizes[name] = size
        # Oldest first: the earlier starts still there are the newest ones. A start's two files
        # go one after the other, so one start, the oldest left, may be seen with one of them.
        whole = [all(n in snap.files for n in pair) for pair in old_names]
        some = [any(n in snap.files for n in pair) for pair in old_names]
        assert whole == sorted(whole) and some == sorted(some), "removed before an older one"
        assert 0 <= sum(some) - sum(whole) <= 1, "more than one start half removed"
        # The limit held. Once the daemon has logged a check that found this start's files at
        # written_bytes, every later check kept the earlier files within limit - written_bytes
        # or less (this start's files only grow), and between checks earlier files only go.
        kept_old = sum(snap.files[n][0] for pair in old_names for n in pair if n in snap.files)
        assert kept_old + snap.written_bytes <= limit, (kept_old, snap.written_bytes)
    return current


def test_a_small_limit_holds_through_a_long_run_oldest_first_the_current_files_intact(
    tmp_path: Path,
) -> None:
    logs = tmp_path / "logs"
    stamps = _earlier_starts(logs)
    notes = (logs / "notes.txt").read_bytes()
    old_names = [[f"run-{s}.csv", f"flight-{s}.tlog"] for s in stamps]
    old_size = OLD_RUN_BYTES + OLD_TLOG_BYTES
    # Twice what is free now: the warning must come, whatever this machine's disk.
    min_free_mb = min(MAX_LOG_MB, 2 * shutil.disk_usage(logs).free / MB)
    config = _retention_config(tmp_path, min_free_mb)
    limit = LIMIT_MB * MB
    snapshots: list[Snapshot] = []
    reported: list[tuple[int, int, int]] = []

    with flight(tmp_path, config=config) as f:

        def look(_msg: object) -> bool:
            """Read the daemon's removals first, then the directory: see the invariant below."""
            reported[:] = [tuple(map(int, m.groups())) for m in REMOVED.finditer(f.daemon.log())]  # type: ignore[misc]
            written = reported[-1][2] if reported else 0
            files = {}
            for entry in os.scandir(logs):
                try:
                    st = entry.stat()
                except FileNotFoundError:
                    continue  # removed between the listing and now
                files[entry.name] = (st.st_size, st.st_ino)
            snapshots.append(Snapshot(written, files))
            current = [n for n in files if not any(n in pair for pair in old_names)]
            return sum(files[n][0] for n in current if n != "notes.txt") >= GROWN_BYTES

        grown = f.gcs.wait("ATTITUDE", GROW_TIMEOUT_S, look)
        assert grown is not None, f"this start's logs never reached {GROWN_BYTES} bytes"
        f.wait_text("log retention: removed")
        f.wait_text("log disk:")
        f.stop()
    daemon_log = f.daemon.log()
    assert "Traceback" not in daemon_log and "retention check failed" not in daemon_log

    current = _check_every_snapshot(snapshots, old_names, limit)
    assert sum(snapshots[-1].files[n][0] for n in current) >= GROWN_BYTES

    assert all(kept <= limit for _, kept, _ in reported), reported
    # The expired start went at the first check, alone; later checks removed for the size, and
    # no more than the limit needed by this start's size at the end.
    final = {p.name: p.stat().st_size for p in logs.iterdir()}
    written_bytes = sum(final[n] for n in current)
    left = [all(n in final for n in pair) for pair in old_names]
    assert left == [any(n in final for n in pair) for pair in old_names], "a start half removed"
    assert not left[0] and reported[0][0] == old_size, "the expired start, first and alone"
    assert len(reported) >= 2 and left.count(False) >= 2, "removals for the size followed"
    assert (sum(left) + 1) * old_size + written_bytes > limit, "removed more than the limit needed"
    assert (logs / "notes.txt").read_bytes() == notes

    # This start's logs are whole: a row per sample throughout, a tlog of whole frames.
    stamps_s = np.array([row.t_s for row in read_run_log(logs / current[1])])
    np.testing.assert_allclose(np.diff(stamps_s), 0.1, atol=1e-6, err_msg="no row missed")
    assert tlog_frames(logs / current[0]) > 1000
