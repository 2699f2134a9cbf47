"""Persistence of the accepted mission: one JSON file in the state directory, replaced atomically.

The file is written to a temporary file in the same directory, fsynced, renamed over the old one
with ``os.replace`` and the directory fsynced, so after a crash or power loss at any point the
file holds either the old mission or the new one, never a mixture. A missing, unreadable or
corrupt file at start gives an empty mission and a warning, never a crash; a corrupt file is
kept beside it (``mission.json.corrupt-N``) for inspection. Leftover temporary files from an
interrupted write are removed at start.

Items are stored field for field as MISSION_ITEM_INT carries them, so a download after a restart
returns exactly what was uploaded.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
from pathlib import Path
from typing import Any

from autopilot.atomic import remove_stale_temporaries, write_atomic
from autopilot.core.mission import (
    MAV_MISSION_ACCEPTED,
    MissionItem,
    check_mission,
    mission_id,
)
from autopilot.errors import MissionError

log = logging.getLogger(__name__)

MISSION_FILE = "mission.json"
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


class _Corrupt(Exception):  # noqa: N818 - a signal caught in load, never escapes
    pass


class MissionStore:
    """The stored mission of one vehicle: read at construction, replaced only whole."""

    def __init__(self, state_dir: str | Path, max_depth_m: float) -> None:
        self.directory = Path(state_dir)
        self.path = self.directory / MISSION_FILE
        self.max_depth_m = max_depth_m
        self.directory.mkdir(parents=True, exist_ok=True)
        self._remove_stale_temporaries()
        self._items = self._load()
        self._mission_id = mission_id(self._items)

    @property
    def items(self) -> tuple[MissionItem, ...]:
        return self._items

    @property
    def mission_id(self) -> int:
        """The MAVLink opaque_id of the stored mission (0 when empty)."""
        return self._mission_id

    def replace(self, items: tuple[MissionItem, ...]) -> int:
        """Persist ``items`` atomically, then make them the stored mission; returns its id.

        Raises MissionError for a mission that fails the checks and OSError if it cannot be
        written; in both cases the stored mission (on disk and here) is unchanged.
        """
        result, index = check_mission(items, self.max_depth_m)
        if result != MAV_MISSION_ACCEPTED:
            raise MissionError(f"refusing to store a mission: result {result} at item {index}")
        ident = mission_id(items)
        self._write(_encode(items, ident))
        self._items, self._mission_id = items, ident
        return ident

    def clear(self) -> int:
        return self.replace(())

    # --- disk -----------------------------------------------------------------------------

    def _write(self, text: str) -> None:
        write_atomic(self.path, text.encode("utf-8"))

    def _remove_stale_temporaries(self) -> None:
        for stale in remove_stale_temporaries(self.path):
            log.info("removed %s, left by an interrupted mission write", stale)

    def _load(self) -> tuple[MissionItem, ...]:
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
        result, index = check_mission(items, self.max_depth_m)
        if result != MAV_MISSION_ACCEPTED:
            return self._set_aside(
                f"fails the mission checks (MAV_MISSION_RESULT {result} at item {index}; "
                f"maximum depth {self.max_depth_m} m)"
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
    except ValueError as exc:
        raise _Corrupt(f"is not valid JSON ({exc})") from None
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
