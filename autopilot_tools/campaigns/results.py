"""What a campaign session produced: ``results.csv``, one row per run, and how its runs went."""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from autopilot.errors import AutopilotError
from autopilot.files import write_atomic
from autopilot_tools.analysis.metrics import metric_columns
from autopilot_tools.campaigns.runner import STATUS_ERROR, STATUS_INCOMPLETE, STATUS_OK
from autopilot_tools.campaigns.schema import KNOBS
from autopilot_tools.campaigns.spec import Campaign, RunSpec

RESULTS_NAME = "results.csv"
Row = dict[str, Any]
"""One run's row: identity, status, failsafe, knobs and metrics (column names carry units)."""


@dataclass(frozen=True)
class CampaignRun:
    """What a session did: every finished row, and how this session's runs went."""

    rows: dict[str, Row]
    ran: int
    failed: int
    incomplete: int
    wall_s: float
    engine: str


IDENTITY_COLUMNS = (
    "key",
    "code",
    "study",
    "setting",
    "scenario",
    "condition",
    "controller",
    "status",
    "error",
    "failsafe",
    "failsafe_t_s",
    "fault_t_s",
    "surfaced_t_s",
    "elapsed_s",
)
FINISHED = (STATUS_OK, STATUS_INCOMPLETE, STATUS_ERROR)


class CampaignError(AutopilotError):
    """The campaign cannot go on (its results file is unusable, the pool broke)."""


def columns(campaign: Campaign) -> tuple[str, ...]:
    """The results file's columns for this campaign: identity, knobs, metrics."""
    n_setpoints = max(len(m) for m in campaign.missions.values())
    n_steps = max((len(r.plant.simulator.buoyancy_steps) for r in campaign.runs), default=0)
    return (*IDENTITY_COLUMNS, "tuning", *KNOBS, *metric_columns(n_setpoints, n_steps))


def _cell(value: Any) -> str:
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(float(value))
    return "" if value is None else str(value)


def row_for(spec: RunSpec, result: Row) -> Row:
    """A results row: the run's identity and knobs, then what the worker measured."""
    row: Row = {
        "key": spec.key,
        "study": spec.study,
        "setting": spec.setting,
        "scenario": spec.scenario,
        "condition": spec.condition,
        "controller": spec.controller,
    }
    row |= dict(spec.knobs)
    row |= result
    return row


class ResultsFile:
    """``results.csv``: a header, then one row per finished run, appended and flushed."""

    def __init__(self, path: Path, header: Sequence[str]) -> None:
        self.path = path
        self.header = tuple(header)
        self._stream: IO[str] | None = None
        self._writer: csv.DictWriter[str] | None = None

    def read(self) -> dict[str, Row]:
        """The finished rows by key; a partial last line (an interrupted write) is left out."""
        rows: dict[str, Row] = {}
        with open(self.path, encoding="utf-8", newline="") as stream:
            for row in csv.DictReader(stream):
                if row.get("key") and row.get("status") in FINISHED and row.get("elapsed_s"):
                    rows[row["key"]] = row
        return rows

    def rewrite(self, rows: Iterable[Row]) -> None:
        """Replace the file atomically with this header and these rows (others' cells dropped)."""
        text = io.StringIO()
        writer = csv.DictWriter(text, self.header, extrasaction="ignore", lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: _cell(v) for k, v in row.items()})
        write_atomic(self.path, text.getvalue().encode("utf-8"))

    def __enter__(self) -> ResultsFile:
        if not self.path.exists():
            self.rewrite([])
        self._stream = open(self.path, "a", encoding="utf-8", newline="")
        self._writer = csv.DictWriter(
            self._stream, self.header, extrasaction="ignore", lineterminator="\n"
        )
        return self

    def append(self, row: Row) -> None:
        if self._writer is None or self._stream is None:
            raise CampaignError("results file is not open")
        self._writer.writerow({k: _cell(v) for k, v in row.items()})
        self._stream.flush()

    def __exit__(self, *exc: object) -> None:
        if self._stream is not None:
            self._stream.close()
        self._stream = self._writer = None
