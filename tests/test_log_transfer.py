"""The service's side of logs over the link: the directory as it is listed and erased.

What :class:`~autopilot.service.logs.FlightLogs` writes is what :func:`scan` lists (one owner of
the names, checked here), oldest first, and nothing else in the directory is listed or erased.
"""

from __future__ import annotations

import os
from pathlib import Path

from autopilot.service.log_transfer import read_range, remove, scan
from autopilot.service.logs import FlightLogs

STAMPS = ("20260101-120000", "20260101-120000-2", "20260101-120000-10", "20260102-090000")
"""Oldest first: a second and a tenth service start within the same second, then a day later."""


def touch(path: Path, size: int, mtime: int) -> None:
    path.write_bytes(b"x" * size)
    os.utime(path, (mtime, mtime))


def test_the_files_flight_logs_writes_are_the_ones_listed_and_marked_being_written(
    tmp_path: Path,
) -> None:
    logs = FlightLogs(tmp_path)
    logs.open()
    try:
        writing = frozenset(p.name for p in logs.writing())
        assert len(writing) == 2
        listing = scan(tmp_path, writing)
        assert {f.name for f in listing} == writing and all(f.writing for f in listing)
        assert listing[0].name.startswith("run-") and listing[1].name.startswith("flight-")
    finally:
        logs.close()


def test_logs_are_listed_oldest_first_with_size_and_time_and_nothing_else(tmp_path: Path) -> None:
    expected = []
    for i, stamp in enumerate(STAMPS):
        for kind, ext in (("run", "csv"), ("flight", "tlog")):
            name = f"{kind}-{stamp}.{ext}"
            touch(tmp_path / name, 100 * i + len(kind), 1_700_000_000 + i)
            expected.append((name, 100 * i + len(kind), 1_700_000_000 + i))
    for stray in ("run-20260101-120000.tlog", "flight-1.tlog", "notes.txt", "params.json"):
        touch(tmp_path / stray, 1, 0)
    (tmp_path / "run-20260103-000000.csv").mkdir()
    (tmp_path / "flight-20260103-000000.tlog").symlink_to(tmp_path / "notes.txt")
    listing = scan(tmp_path, frozenset({"run-20260102-090000.csv"}))
    assert [(f.name, f.size, f.time_utc) for f in listing] == expected
    assert [f.name for f in listing if f.writing] == ["run-20260102-090000.csv"]


def test_no_directory_lists_no_logs(tmp_path: Path) -> None:
    assert scan(None, frozenset()) == ()
    assert scan(tmp_path / "never-made", frozenset()) == ()


def test_remove_deletes_what_it_can_and_says_why_not(tmp_path: Path) -> None:
    touch(tmp_path / "a.csv", 1, 0)
    (tmp_path / "b.csv").mkdir()  # something unlink refuses, whoever runs the test
    removed, failed = remove(tmp_path, ("a.csv", "gone.csv", "b.csv"))
    assert removed == ("a.csv", "gone.csv"), "one already gone is gone"
    assert failed == (("b.csv", "Is a directory"),)
    assert not (tmp_path / "a.csv").exists()


def test_read_range_reads_from_an_offset_and_stops_at_the_end(tmp_path: Path) -> None:
    (tmp_path / "f").write_bytes(bytes(range(100)))
    assert read_range(tmp_path / "f", 95, 10) == bytes(range(95, 100))
    assert read_range(tmp_path / "f", 200, 10) == b""
