"""Log retention: the log directory's run logs and tlogs kept within a size and an age.

The service writes two files per start (:mod:`.logs`), ``run-STAMP.csv`` and
``flight-STAMP.tlog``. Retention counts and removes only files named so, a start's files
together, the start last written longest ago first, until what is left is within
``max_total_mb`` and nothing left was last written more than ``max_age_days`` ago. The files
being written are never removed: they count towards the total, and when they alone exceed it
the service says so. Other files in the directory are neither counted nor touched.

Free space on the directory's filesystem below ``min_free_mb`` is reported, not acted on:
something else may be filling the disk, and the size limit is the budget the logs were given.

The decision (:func:`plan`) is pure. The directory scan, the removals and the free-space figure
(:func:`enforce`) block, so :class:`Retention` runs them in a worker thread, at start and every
``check_interval_s``, and says what they did in STATUSTEXT and log lines.
"""

from __future__ import annotations

import asyncio
import logging
import os
import stat
import time
from collections.abc import Callable, Collection, Iterable
from dataclasses import dataclass
from pathlib import Path

from autopilot.config.service import MB, LogRetention
from autopilot.core.vehicle.events import Severity
from autopilot.service.logs import FlightLogs, start_of
from autopilot.service.parts import Part, Task
from autopilot.service.stores import DiskWriter

log = logging.getLogger(__name__)

DAY_S = 86_400.0


@dataclass(frozen=True)
class LogFile:
    name: str
    size: int
    mtime_s: float
    """Last written, by the vehicle computer's clock (seconds since the epoch)."""


@dataclass(frozen=True)
class Start:
    """The log files of one start of the service: the run log and the tlog of one stamp."""

    stamp: str
    files: tuple[LogFile, ...]

    @property
    def size(self) -> int:
        return sum(f.size for f in self.files)

    @property
    def last_written_s(self) -> float:
        return max(f.mtime_s for f in self.files)


@dataclass(frozen=True)
class Plan:
    remove: tuple[Start, ...]
    """Oldest first."""
    kept_bytes: int
    """Every log file left, the ones being written included."""
    current_bytes: int
    """The files being written."""
    over_limit: bool
    """Still over ``max_total_mb`` with nothing left to remove but the files being written."""


def group_starts(files: Iterable[LogFile]) -> list[Start]:
    by_stamp: dict[str, list[LogFile]] = {}
    for f in files:
        stamp = start_of(f.name)
        if stamp is not None:
            by_stamp.setdefault(stamp, []).append(f)
    return [Start(stamp, tuple(sorted(fs, key=lambda f: f.name))) for stamp, fs in by_stamp.items()]


def plan(
    files: Iterable[LogFile], current: Collection[str], limits: LogRetention, now_s: float
) -> Plan:
    """What to remove of ``files`` (a directory's listing) so that the rest keep ``limits``.

    ``current`` names the files being written: their start is never removed.
    """
    starts = group_starts(files)
    ours = [s for s in starts if any(f.name in current for f in s.files)]
    older = sorted((s for s in starts if s not in ours), key=lambda s: (s.last_written_s, s.stamp))
    limit = None if limits.max_total_mb is None else limits.max_total_mb * MB
    cutoff_s = None if limits.max_age_days is None else now_s - limits.max_age_days * DAY_S
    total = sum(s.size for s in starts)
    remove: list[Start] = []
    for start in older:  # oldest first: the first one kept ends it, as all after are newer
        too_old = cutoff_s is not None and start.last_written_s < cutoff_s
        too_big = limit is not None and total > limit
        if not (too_old or too_big):
            break
        remove.append(start)
        total -= start.size
    current_bytes = sum(s.size for s in ours)
    return Plan(tuple(remove), total, current_bytes, limit is not None and total > limit)


def scan(directory: Path) -> list[LogFile]:
    """The service's log files in ``directory`` (none if it does not exist)."""
    found = []
    try:
        entries = os.scandir(directory)
    except FileNotFoundError:
        return []
    with entries:
        for entry in entries:
            if start_of(entry.name) is None:
                continue
            try:
                st = entry.stat(follow_symlinks=False)
            except FileNotFoundError:
                continue
            if stat.S_ISREG(st.st_mode):
                found.append(LogFile(entry.name, st.st_size, st.st_mtime))
    return found


@dataclass(frozen=True)
class Outcome:
    """What one check found and did."""

    removed: tuple[Start, ...]
    kept_bytes: int
    current_bytes: int
    over_limit: bool
    free_bytes: int | None
    """Free to the service on the directory's filesystem (None: the directory is missing)."""
    failures: tuple[str, ...]
    """Files that could not be removed, each with the reason."""

    @property
    def removed_bytes(self) -> int:
        return sum(s.size for s in self.removed)


def enforce(
    directory: Path, current: Collection[str], limits: LogRetention, now_s: float
) -> Outcome:
    """Scan ``directory``, remove what :func:`plan` says, measure the free space (blocking)."""
    decided = plan(scan(directory), current, limits, now_s)
    removed: list[Start] = []
    failures: list[str] = []
    left_bytes = 0
    for start in decided.remove:
        left = []
        for f in start.files:
            try:
                os.unlink(directory / f.name)
            except FileNotFoundError:
                pass  # removed by someone else meanwhile: gone all the same
            except OSError as exc:
                failures.append(f"{f.name}: {exc.strerror or exc}")
                left.append(f)
        left_bytes += sum(f.size for f in left)
        if len(left) < len(start.files):
            removed.append(Start(start.stamp, tuple(f for f in start.files if f not in left)))
    try:
        fs = os.statvfs(directory)
        free: int | None = fs.f_bavail * fs.f_frsize
    except FileNotFoundError:
        free = None
    return Outcome(
        tuple(removed),
        decided.kept_bytes + left_bytes,
        decided.current_bytes,
        decided.over_limit,
        free,
        tuple(failures),
    )


def _mb(n_bytes: float) -> str:
    value = n_bytes / MB
    return f"{value:.0f} MB" if value >= 100 else f"{value:.3g} MB"


def _runs(count: int) -> str:
    return "1 run" if count == 1 else f"{count} runs"


class Retention(Part):
    """Keeps the flight logs' directory within its limits: at start and every
    ``check_interval_s``, in a worker thread, saying what it removed and when space is short."""

    def __init__(
        self, limits: LogRetention, logs: FlightLogs, say: Callable[[Severity, str], None]
    ) -> None:
        self.limits = limits
        self.logs = logs
        self.say = say
        self._disk = DiskWriter()
        self._short = False
        self._over = False
        self._said: set[str] = set()

    def tasks(self) -> list[Task]:
        return [self.run()]

    async def run(self) -> None:
        """Check now and then every ``check_interval_s`` (wall clock), until cancelled."""
        if self.logs.log_dir is None:
            return
        while True:
            try:
                await self.check()
            except Exception:  # housekeeping: never let it end the service's task group
                log.exception("log retention check failed")
            await asyncio.sleep(self.limits.check_interval_s)

    async def check(self) -> Outcome | None:
        directory = self.logs.log_dir
        if directory is None:
            return None
        current = frozenset(p.name for p in self.logs.writing())
        try:
            outcome = await self._disk.write(enforce, directory, current, self.limits, time.time())
        except OSError as exc:
            self._say_once(f"log retention: {directory}: {exc.strerror or exc}")
            return None
        self._report(outcome)
        return outcome

    def _report(self, outcome: Outcome) -> None:
        limits = self.limits
        limit = "none" if limits.max_total_mb is None else _mb(limits.max_total_mb * MB)
        if outcome.removed:
            age = "none" if limits.max_age_days is None else f"{limits.max_age_days:g} days"
            log.info(
                "log retention: removed %s (%d bytes, oldest first); %d bytes kept, %d of them "
                "being written; size limit %s, age limit %s",
                ", ".join(f.name for s in outcome.removed for f in s.files),
                outcome.removed_bytes,
                outcome.kept_bytes,
                outcome.current_bytes,
                limit,
                age,
            )
            self.say(
                Severity.WARNING,
                f"log retention: removed {_mb(outcome.removed_bytes)}, the logs of "
                f"{_runs(len(outcome.removed))}, oldest first; {_mb(outcome.kept_bytes)} kept, "
                f"limit {limit}",
            )
        for failure in outcome.failures:
            self._say_once(f"log retention: cannot remove {failure}")
        if outcome.over_limit and not self._over:
            self.say(
                Severity.WARNING,
                f"log retention: this run's logs alone are {_mb(outcome.current_bytes)}, "
                f"over the {limit} limit",
            )
        self._over = outcome.over_limit
        free, minimum = outcome.free_bytes, limits.min_free_mb * MB
        short = free is not None and free < minimum
        if free is not None and short and not self._short:
            text = f"log disk: {_mb(free)} free, below the {_mb(minimum)} minimum"
            self.say(Severity.WARNING, text)
        elif free is not None and self._short and not short:
            log.info("log disk: %s free again", _mb(free))
        self._short = short

    def _say_once(self, text: str) -> None:
        if text not in self._said:
            self._said.add(text)
            self.say(Severity.WARNING, text)
