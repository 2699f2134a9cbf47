"""The service's flight logs: the run log (CSV, one row per control sample) and the tlog.

A log that cannot be written (directory unwritable, disk full) is reported once and turned
off; it never stops control. Log files deleted in flight (the directory removed, say) are
noticed at the next flush, once a second: both logs start again in new files, re-creating the
directory, and :attr:`FlightLogs.reopened` says so for a STATUSTEXT (before, every later row
went to the deleted files, silently, with SYS_STATUS still healthy). :attr:`FlightLogs.problem`
says what went wrong, for STATUSTEXT and SYS_STATUS.
"""

from __future__ import annotations

import logging
import re
import time
from pathlib import Path
from typing import IO

from autopilot.mavlink.tlog import TlogWriter, file_unlinked
from autopilot.runlog import RunLogWriter, Sample

log = logging.getLogger(__name__)

LOG_NAME = re.compile(r"(?P<kind>run|flight)-(?P<stamp>\d{8}-\d{6})(?:-(?P<n>\d+))?\.(csv|tlog)")
"""What :class:`FlightLogs` names its files: ``run-STAMP[-N].csv`` and ``flight-STAMP[-N].tlog``."""
EXTENSIONS = {"run": "csv", "flight": "tlog"}


def start_of(name: str) -> str | None:
    """``STAMP[-N]``, the start of the service whose log ``name`` is; None for a file that is
    not one of :class:`FlightLogs`'."""
    match = LOG_NAME.fullmatch(name)
    if match is None or EXTENSIONS[match["kind"]] != name.rsplit(".", 1)[1]:
        return None
    return match["stamp"] + (f"-{match['n']}" if match["n"] else "")


class FlightLogs:
    def __init__(self, log_dir: Path | None) -> None:
        self.log_dir = log_dir
        self.run_log_path: Path | None = None
        self.tlog: TlogWriter | None = None
        self._stream: IO[str] | None = None
        self._writer: RunLogWriter | None = None
        self.problem: str | None = None
        self.reopened: str | None = None
        """Set when deleted log files were replaced by new ones; the daemon says it, clears it."""

    def writing(self) -> tuple[Path, ...]:
        """The files being written now (kept from erasure however logging went)."""
        tlog = self.tlog.path if self.tlog is not None else None
        return tuple(p for p in (self.run_log_path, tlog) if p is not None)

    def open(self) -> None:
        if self.log_dir is None:
            return
        stamp = self._open_run_log()
        tlog = TlogWriter(self.log_dir / f"flight-{stamp}.tlog")
        if tlog.failed is None:
            self.tlog = tlog
        else:
            self.problem = self.problem or f"tlog: {tlog.failed}"
        log.info("logs in %s", self.log_dir)

    def _open_run_log(self) -> str:
        """Open a new run log in the directory (made if missing); returns the files' stamp."""
        assert self.log_dir is not None
        stamp = time.strftime("%Y%m%d-%H%M%S")
        try:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            path = self.log_dir / f"run-{stamp}.csv"
            for n in range(2, 100):  # a second file within the same second
                if not path.exists():
                    break
                path = self.log_dir / f"run-{stamp}-{n}.csv"
            self.run_log_path = path
            self._stream = open(path, "w", encoding="utf-8", newline="")  # noqa: SIM115
            self._writer = RunLogWriter(self._stream)
        except OSError as exc:
            self._fail(f"run log: {self.log_dir}: {exc.strerror or exc}")
        return self.run_log_path.stem.removeprefix("run-") if self.run_log_path else stamp

    def _deleted(self) -> bool:
        run_gone = (
            self._stream is not None
            and self.run_log_path is not None
            and file_unlinked(self.run_log_path, self._stream.fileno())
        )
        return run_gone or (self.tlog is not None and self.tlog.unlinked())

    def _reopen(self) -> None:
        """The files were deleted under us: new ones, so the rest of the flight is logged."""
        lost = ", ".join(str(p) for p in (self.run_log_path, self.tlog and self.tlog.path) if p)
        if self._stream is not None:
            try:
                self._stream.close()
            except OSError:
                log.debug("closing the deleted run log failed", exc_info=True)
        self._stream = self._writer = None
        stamp = self._open_run_log()
        if self.tlog is not None and self.log_dir is not None:
            self.tlog.reopen(self.log_dir / f"flight-{stamp}.tlog")
            if self.tlog.failed is not None:
                self.problem = self.problem or f"tlog: {self.tlog.failed}"
        if self.problem is None:
            self.reopened = f"log files deleted ({lost}); logging again to {self.run_log_path}"
            log.warning("%s", self.reopened)

    def _fail(self, problem: str) -> None:
        log.error("%s; logging to it stops, control goes on", problem)
        self.problem = problem
        self._writer = None
        if self._stream is not None:
            try:
                self._stream.close()
            except OSError:
                log.debug("closing the failed run log failed too", exc_info=True)
        self._stream = None

    def write(self, sample: Sample) -> None:
        if self._writer is None:
            return
        try:
            self._writer.write(sample)
        except OSError as exc:
            self._fail(f"run log: {exc.strerror or exc}")

    def flush(self) -> None:
        if self._stream is not None:
            try:
                self._stream.flush()
            except OSError as exc:
                self._fail(f"run log: {exc.strerror or exc}")
        if self.tlog is not None:
            self.tlog.flush()
            if self.tlog.failed is not None and self.problem is None:
                self.problem = f"tlog: {self.tlog.failed}"
        if self.problem is None and self._deleted():
            self._reopen()

    def close(self) -> None:
        if self._stream is not None:
            try:
                self._stream.close()
            except OSError as exc:
                log.error("run log close failed: %s", exc)
            self._stream = None
        if self.tlog is not None:
            self.tlog.close()
