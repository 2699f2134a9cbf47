"""The service's flight logs: the run log (CSV, one row per control sample) and the tlog.

A log that cannot be written (directory unwritable, disk full) is reported once and turned
off; it never stops control. :attr:`FlightLogs.problem` says what went wrong, for STATUSTEXT
and SYS_STATUS.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import IO

from autopilot.mavlink.tlog import TlogWriter
from autopilot.runlog import RunLogWriter, Sample

log = logging.getLogger(__name__)


class FlightLogs:
    def __init__(self, log_dir: Path | None) -> None:
        self.log_dir = log_dir
        self.run_log_path: Path | None = None
        self.tlog: TlogWriter | None = None
        self._stream: IO[str] | None = None
        self._writer: RunLogWriter | None = None
        self.problem: str | None = None

    def open(self) -> None:
        if self.log_dir is None:
            return
        stamp = time.strftime("%Y%m%d-%H%M%S")
        try:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            self.run_log_path = self.log_dir / f"run-{stamp}.csv"
            self._stream = open(self.run_log_path, "w", encoding="utf-8", newline="")  # noqa: SIM115
            self._writer = RunLogWriter(self._stream)
        except OSError as exc:
            self._fail(f"run log: {self.log_dir}: {exc.strerror or exc}")
        tlog = TlogWriter(self.log_dir / f"flight-{stamp}.tlog")
        if tlog.failed is None:
            self.tlog = tlog
        else:
            self.problem = self.problem or f"tlog: {tlog.failed}"
        log.info("logs in %s", self.log_dir)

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

    def close(self) -> None:
        if self._stream is not None:
            try:
                self._stream.close()
            except OSError as exc:
                log.error("run log close failed: %s", exc)
            self._stream = None
        if self.tlog is not None:
            self.tlog.close()
