"""Log retention (:mod:`autopilot.service.retention`): its decision, pure; its removals on a
real directory; what the service's part says of them."""

from __future__ import annotations

import asyncio
import os
import shutil
from pathlib import Path

from autopilot.config.service import MB, LogRetention
from autopilot.core.vehicle.events import Severity
from autopilot.service.logs import FlightLogs
from autopilot.service.retention import DAY_S, LogFile, Retention, Start, enforce, plan

NOW_S = 1_800_000_000.0
HOUR_S = 3600.0
STAMPS = {
    tag: f"20260101-{i:06d}"
    for i, tag in enumerate(("a", "b", "c", "now", "old", "older", "new", "x", "1", "2", "3"))
}
"""The starts of these tests by tag, named as FlightLogs names them: a tag's place in this
list, not its age, orders the names."""


def _start(tag: str, age_s: float, run_bytes: int = 100, tlog_bytes: int = 400) -> list[LogFile]:
    return [
        LogFile(f"run-{STAMPS[tag]}.csv", run_bytes, NOW_S - age_s),
        LogFile(f"flight-{STAMPS[tag]}.tlog", tlog_bytes, NOW_S - age_s),
    ]


def _names(tag: str) -> set[str]:
    return {f"run-{STAMPS[tag]}.csv", f"flight-{STAMPS[tag]}.tlog"}


def _limits(
    total_mb: float | None = None, age_days: float | None = None, free_mb: float = 0.0
) -> LogRetention:
    return LogRetention(max_total_mb=total_mb, max_age_days=age_days, min_free_mb=free_mb)


def _tags(starts: tuple[Start, ...]) -> list[str]:
    tags = {stamp: tag for tag, stamp in STAMPS.items()}
    return [tags[s.stamp] for s in starts]


# --- the decision ----------------------------------------------------------------------------


def test_the_size_limit_removes_whole_starts_last_written_longest_ago_first() -> None:
    # Names sort in the other order: what counts is when each start was last written.
    files = _start("c", 3 * HOUR_S) + _start("b", 2 * HOUR_S) + _start("a", 1 * HOUR_S)
    files += _start("now", 0.0)
    decided = plan(files, _names("now"), _limits(total_mb=1000 / MB), NOW_S)
    assert _tags(decided.remove) == ["c", "b"]
    assert decided.kept_bytes == 1000 and decided.current_bytes == 500
    assert not decided.over_limit


def test_nothing_is_removed_within_the_limits_or_without_any() -> None:
    files = _start("b", 2 * HOUR_S) + _start("a", 1 * HOUR_S)
    assert plan(files, set(), _limits(total_mb=1000 / MB, age_days=1.0), NOW_S).remove == ()
    assert plan(files, set(), _limits(), NOW_S).remove == ()


def test_the_files_being_written_are_never_removed_even_when_they_alone_exceed_the_limit() -> None:
    # The current start is the oldest by its clock (set back since), and too big on its own.
    files = _start("now", 400 * DAY_S, run_bytes=5000) + _start("a", HOUR_S)
    writing = {f"run-{STAMPS['now']}.csv"}  # one of its files protects the start
    decided = plan(files, writing, _limits(total_mb=1000 / MB, age_days=30.0), NOW_S)
    assert _tags(decided.remove) == ["a"]
    assert decided.over_limit and decided.current_bytes == decided.kept_bytes == 5400


def test_the_age_limit_removes_what_was_last_written_before_it_whatever_the_size() -> None:
    files = _start("old", 31 * DAY_S) + _start("older", 40 * DAY_S) + _start("new", 29 * DAY_S)
    decided = plan(files, set(), _limits(total_mb=1.0, age_days=30.0), NOW_S)
    assert _tags(decided.remove) == ["older", "old"]
    # A start is as old as its newest file: a tlog written after midnight keeps its run log.
    x = STAMPS["x"]
    files = [LogFile(f"run-{x}.csv", 1, NOW_S - 31 * DAY_S), LogFile(f"flight-{x}.tlog", 1, NOW_S)]
    assert plan(files, set(), _limits(age_days=30.0), NOW_S).remove == ()


def test_a_second_start_within_the_same_second_is_a_start_of_its_own() -> None:
    a = STAMPS["a"]
    files = [*_start("a", 2 * HOUR_S), LogFile(f"run-{a}-2.csv", 100, NOW_S - HOUR_S)]
    files.append(LogFile(f"flight-{a}-2.tlog", 400, NOW_S - HOUR_S))
    decided = plan(files, set(), _limits(total_mb=500 / MB), NOW_S)
    assert [s.stamp for s in decided.remove] == [a]
    assert [f.name for f in decided.remove[0].files] == [f"flight-{a}.tlog", f"run-{a}.csv"]


def test_files_the_service_did_not_write_are_neither_counted_nor_removed() -> None:
    a = STAMPS["a"]
    files = [
        LogFile("notes.txt", 10**9, 0.0),
        LogFile(f"run-{a}.csv.gz", 10**9, 0.0),
        LogFile(f"run-{a}.tlog", 10**9, 0.0),
        LogFile("run-yesterday.csv", 10**9, 0.0),
        LogFile("daemon.log", 10**9, 0.0),
        *_start("b", HOUR_S),
    ]
    decided = plan(files, set(), _limits(total_mb=1000 / MB, age_days=1.0), NOW_S)
    assert decided.remove == () and decided.kept_bytes == 500


def test_removals_on_a_directory_leave_everything_else(tmp_path: Path) -> None:
    one, two, three = STAMPS["1"], STAMPS["2"], STAMPS["3"]
    for name, size, age_s in [
        (f"run-{one}.csv", 300, 3 * HOUR_S),
        (f"flight-{one}.tlog", 700, 3 * HOUR_S),
        (f"run-{two}.csv", 300, 2 * HOUR_S),
        (f"flight-{two}.tlog", 700, 2 * HOUR_S),
        (f"run-{three}.csv", 300, HOUR_S),
        ("notes.txt", 5000, 9 * DAY_S),
    ]:
        path = tmp_path / name
        path.write_bytes(b"x" * size)
        os.utime(path, (NOW_S - age_s, NOW_S - age_s))
    (tmp_path / f"run-{STAMPS['a']}.csv").mkdir()  # not a file: not the service's
    outcome = enforce(tmp_path, {f"run-{three}.csv"}, _limits(total_mb=1500 / MB), NOW_S)
    assert _tags(outcome.removed) == ["1"] and outcome.removed_bytes == 1000
    assert outcome.kept_bytes == 1300 and outcome.current_bytes == 300
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [
            f"flight-{two}.tlog",
            "notes.txt",
            f"run-{STAMPS['a']}.csv",
            f"run-{two}.csv",
            f"run-{three}.csv",
        ]
    )
    assert outcome.free_bytes is not None and outcome.free_bytes > 0
    assert outcome.failures == ()
    missing = enforce(tmp_path / "gone", set(), _limits(total_mb=1.0), NOW_S)
    assert missing.removed == () and missing.free_bytes is None


def test_the_service_says_each_removal_and_each_new_shortage_once(tmp_path: Path) -> None:
    """Removals at every check that makes any; this start's files over the limit on their own,
    and free space short, when they begin (not at every check)."""
    for name in _names("old"):
        (tmp_path / name).write_bytes(b"x" * 1000)
    logs = FlightLogs(tmp_path)
    logs.open()
    try:
        for path in logs.writing():
            path.write_bytes(b"y" * 3000)  # this start's files: over the limit by themselves
        said: list[tuple[Severity, str]] = []
        free_mb = shutil.disk_usage(tmp_path).free / MB
        limits = LogRetention(max_total_mb=2000 / MB, max_age_days=None, min_free_mb=2 * free_mb)
        retention = Retention(limits, logs, lambda severity, text: said.append((severity, text)))
        first = asyncio.run(retention.check())
        second = asyncio.run(retention.check())
    finally:
        logs.close()
    assert first is not None and _tags(first.removed) == ["old"]
    assert second is not None and second.removed == () and second.over_limit
    texts = [text for severity, text in said if severity == Severity.WARNING]
    assert len(texts) == len(said) == 3, said
    assert texts[0].startswith("log retention: removed 0.002 MB, the logs of 1 run")
    assert "this run's logs alone are 0.006 MB, over the 0.002 MB limit" in texts[1]
    assert texts[2].startswith("log disk:") and "below the" in texts[2]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in logs.writing())
