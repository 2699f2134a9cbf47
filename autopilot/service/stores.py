"""What the state directory keeps across restarts: the accepted mission and the surface reference.

Both are written by the service in a worker thread, never on the event loop that runs the
control samples (a slow disk must not stall control; docs/safety.md).

The mission: one JSON file in the state directory, replaced atomically.

The file is written to a temporary file in the same directory, fsynced, renamed over the old one
with ``os.replace`` and the directory fsynced, so after a crash or power loss at any point the
file holds either the old mission or the new one, never a mixture. A missing, unreadable or
corrupt file at start gives an empty mission and a warning, never a crash; a corrupt file is
kept beside it (``mission.json.corrupt-N``) for inspection. Leftover temporary files from an
interrupted write are removed at start.

Items are stored field for field as MISSION_ITEM_INT carries them, so a download after a restart
returns exactly what was uploaded.

The surface reference (:mod:`autopilot.core.vehicle.surface`): ``surface.json``, the last pressure
calibrated at the surface and when, so that a restart under water measures depth from it.
"""

from __future__ import annotations

import asyncio
import dataclasses
import json
import logging
import math
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from autopilot.atomic import remove_stale_temporaries, write_atomic
from autopilot.errors import MissionError
from autopilot.mavlink.mission_items import (
    MAV_MISSION_ACCEPTED,
    MissionItem,
    check_mission,
    mission_id,
)

log = logging.getLogger(__name__)

MISSION_FILE = "mission.json"
SURFACE_FILE = "surface.json"
SURFACE_FORMAT = "delphin-autopilot surface"
FILE_FORMAT = "delphin-autopilot mission"
FILE_VERSION = 1

_INT_FIELDS = {
    "seq": (0, 65535),
    "frame": (0, 255),
    "command": (0, 65535),
    "current": (0, 255),
    "autocontinue": (0, 255),
    "x": (-(2**31), 2**31 - 1),
    "y": (-(2**31), 2**31 - 1),
    "mission_type": (0, 255),
}
_FLOAT_FIELDS = ("param1", "param2", "param3", "param4", "z")
_NON_FINITE = {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf}


T = TypeVar("T")


class DiskWriter:
    """Blocking state-directory writes, one at a time, in a worker thread (not the event loop).

    Writes are serialised, so the files see them in the order they were asked for.
    """

    def __init__(self) -> None:
        self._lock = asyncio.Lock()

    async def write(self, job: Callable[..., T], *args: Any) -> T:
        async with self._lock:
            return await asyncio.to_thread(job, *args)


class _Corrupt(Exception):  # noqa: N818 - a signal caught in load, never escapes
    pass


class MissionStore:
    """The stored mission of one vehicle: read by :meth:`load`, replaced only whole."""

    def __init__(self, state_dir: str | Path) -> None:
        self.directory = Path(state_dir)
        self.path = self.directory / MISSION_FILE
        self.directory.mkdir(parents=True, exist_ok=True)
        self._remove_stale_temporaries()

    def load(self, max_depth_m: float) -> tuple[MissionItem, ...]:
        """The stored mission, checked against ``max_depth_m``; empty (and a warning, the bad
        file kept aside) when there is none or it cannot be flown."""
        return self._load(max_depth_m)

    def replace(self, items: tuple[MissionItem, ...], max_depth_m: float) -> int:
        """Persist ``items`` atomically (blocking: call it from a worker thread); returns its id.

        Raises MissionError for a mission that fails the checks and OSError if it cannot be
        written; in both cases the file on disk is unchanged.
        """
        result, index = check_mission(items, max_depth_m)
        if result != MAV_MISSION_ACCEPTED:
            raise MissionError(f"refusing to store a mission: result {result} at item {index}")
        ident = mission_id(items)
        self._write(_encode(items, ident))
        return ident

    # --- disk -----------------------------------------------------------------------------

    def _write(self, text: str) -> None:
        write_atomic(self.path, text.encode("utf-8"))

    def _remove_stale_temporaries(self) -> None:
        for stale in remove_stale_temporaries(self.path):
            log.info("removed %s, left by an interrupted mission write", stale)

    def _load(self, max_depth_m: float) -> tuple[MissionItem, ...]:
        try:
            text = self.path.read_text(encoding="utf-8")
        except FileNotFoundError:
            log.warning("no stored mission at %s: starting with an empty mission", self.path)
            return ()
        except (OSError, UnicodeDecodeError) as exc:
            return self._set_aside(f"cannot be read ({exc})")
        try:
            items = _decode(text)
        except _Corrupt as exc:
            return self._set_aside(str(exc))
        result, index = check_mission(items, max_depth_m)
        if result != MAV_MISSION_ACCEPTED:
            return self._set_aside(
                f"fails the mission checks (MAV_MISSION_RESULT {result} at item {index}; "
                f"maximum depth {max_depth_m} m)"
            )
        log.info("loaded the stored mission from %s: %d items", self.path, len(items))
        return items

    def _set_aside(self, reason: str) -> tuple[MissionItem, ...]:
        for n in range(1, 1000):
            kept = self.path.with_name(f"{MISSION_FILE}.corrupt-{n}")
            if not kept.exists():
                break
        try:
            os.rename(self.path, kept)
            where = f"kept as {kept}"
        except OSError as exc:
            where = f"could not be moved aside: {exc}"
        log.warning(
            "stored mission %s %s; starting with an empty mission (the file %s)",
            self.path,
            reason,
            where,
        )
        return ()


def _encode(items: tuple[MissionItem, ...], ident: int) -> str:
    def number(value: float) -> float | str:
        if math.isfinite(value):
            return value
        return "NaN" if math.isnan(value) else ("Infinity" if value > 0 else "-Infinity")

    rows = []
    for item in items:
        row: dict[str, Any] = dataclasses.asdict(item)
        for name in _FLOAT_FIELDS:
            row[name] = number(row[name])
        rows.append(row)
    document = {"format": FILE_FORMAT, "version": FILE_VERSION, "mission_id": ident, "items": rows}
    return json.dumps(document, indent=1, allow_nan=False) + "\n"


def _decode(text: str) -> tuple[MissionItem, ...]:
    try:
        document = json.loads(text)
    except (ValueError, RecursionError) as exc:  # RecursionError: nested beyond the stack
        raise _Corrupt(f"is not valid JSON ({type(exc).__name__}: {exc})") from None
    if not isinstance(document, dict) or document.get("format") != FILE_FORMAT:
        raise _Corrupt(f"is not a {FILE_FORMAT!r} file")
    if document.get("version") != FILE_VERSION:
        raise _Corrupt(f"has version {document.get('version')!r}, expected {FILE_VERSION}")
    rows = document.get("items")
    if not isinstance(rows, list):
        raise _Corrupt("has no list of items")
    items = tuple(_decode_item(row, index) for index, row in enumerate(rows))
    if document.get("mission_id") != mission_id(items):
        raise _Corrupt("has a mission_id that does not match its items")
    return items


def _decode_item(row: Any, index: int) -> MissionItem:
    expected = {f.name for f in dataclasses.fields(MissionItem)}
    if not isinstance(row, dict) or set(row) != expected:
        raise _Corrupt(f"item {index} does not have exactly the fields {sorted(expected)}")
    values: dict[str, Any] = {}
    for name, (low, high) in _INT_FIELDS.items():
        value = row[name]
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise _Corrupt(f"item {index} field {name} is {value!r}")
        values[name] = value
    for name in _FLOAT_FIELDS:
        value = row[name]
        if isinstance(value, str) and value in _NON_FINITE:
            values[name] = _NON_FINITE[value]
        elif isinstance(value, int | float) and not isinstance(value, bool):
            values[name] = float(value)
        else:
            raise _Corrupt(f"item {index} field {name} is {value!r}")
    return MissionItem(**values)


class SurfaceStore:
    """The surface calibration of one vehicle; a bad or missing file is no calibration."""

    def __init__(self, state_dir: str | Path) -> None:
        self.path = Path(state_dir) / SURFACE_FILE
        for stale in remove_stale_temporaries(self.path):
            log.info("removed %s, left by an interrupted surface write", stale)

    def load(self) -> float | None:
        try:
            document = json.loads(self.path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            return None
        except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:
            log.warning("surface calibration %s unreadable (%s): ignored", self.path, exc)
            return None
        if not isinstance(document, dict) or document.get("format") != SURFACE_FORMAT:
            log.warning("surface calibration %s is not one: ignored", self.path)
            return None
        hpa = document.get("hpa")
        if isinstance(hpa, bool) or not isinstance(hpa, int | float) or not 0 < hpa < math.inf:
            log.warning("surface calibration %s has no valid pressure: ignored", self.path)
            return None
        log.info("stored surface pressure %.2f hPa (%s)", hpa, document.get("calibrated", "?"))
        return float(hpa)

    def save(self, hpa: float) -> None:
        """Persist a calibration (blocking: call it from a worker thread)."""
        stamp = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        document = {"format": SURFACE_FORMAT, "hpa": hpa, "calibrated": stamp}
        write_atomic(self.path, (json.dumps(document, indent=1) + "\n").encode("utf-8"))
