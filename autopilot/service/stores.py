"""What the state directory keeps across restarts: every file, its format, reading and writing.

============================  ==================================  ============  ============
file                          what                                bound         written
============================  ==================================  ============  ============
``mission.json``              the accepted mission                1 MiB         on upload
``params.json``               the parameter set in force          64 KiB        on PARAM_SET
``surface.json``              the last surface calibration        4 KiB         on calibration
``signing-timestamps.json``   the signing timestamps and streams  64 KiB        every 5 s
``signing.key``               the signing key (read only)         256 B         by the operator
============================  ==================================  ============  ============

**Reading.** Every file is read through :func:`autopilot.files.read_bounded`, the config
loader's guard: a regular file only (a FIFO, a device, a directory or a symlink to one is
refused without a byte read, so none can hang or exhaust a start), at most its bound. Each bound
is a few times the largest file the service itself writes (a mission of :data:`MAX_ITEMS`
items of the widest values is 362 kB; a full parameter set about 2 kB; a surface calibration
under 100 B; 64 signing streams at the largest timestamps about 3 kB; a key 66 B), so a
legitimate file always fits and a bigger one is not the service's. After the bytes, the content
is checked as the protocol would check it: the mission against the mission checks, each
parameter against the table's type and range, the surface against ``service.atmospheric_hpa``,
the signing timestamps against their 48 bits and the clock.

**A refused file** is reported (a warning in the log, and a STATUSTEXT when the service starts:
:attr:`StateFile.notes`), set aside as ``NAME.corrupt-N`` so that nothing is lost, and replaced
by the safe default: no mission; the config's parameters; no stored surface (the surface is
calibrated afresh, never trusted); timestamps from the clock. Never a crash, which systemd would
restart for ever. The key is the exception: it is the operator's, never moved, and a bad one
stops a service that requires signing with exit status 2 (nothing to retry).

**Writing.** Each file is replaced atomically (:func:`autopilot.files.write_atomic`) by the
service in a worker thread, one write at a time (:class:`DiskWriter`), never on the event loop
that runs the control samples (a slow disk must not stall control; docs/safety.md). Temporary
files an interrupted write left are removed at start.

Mission items are stored field for field as MISSION_ITEM_INT carries them, so a download after
a restart returns exactly what was uploaded.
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

from autopilot.core.vehicle.params import ParamTable
from autopilot.errors import LinkError, MissionError
from autopilot.files import (
    FileRefusedError,
    read_bounded,
    remove_stale_temporaries,
    set_aside,
    write_atomic,
)
from autopilot.mavlink.mission_items import (
    MAV_MISSION_ACCEPTED,
    MAX_ITEMS,
    MissionItem,
    check_mission,
    mission_id,
)
from autopilot.mavlink.signing import (
    KEY_BYTES,
    MAX_STREAMS,
    TIMESTAMP_MAX,
    UNITS_PER_S,
    SigningState,
    Stream,
    clock_timestamp,
)

log = logging.getLogger(__name__)

MISSION_FILE = "mission.json"
PARAMS_FILE = "params.json"
SURFACE_FILE = "surface.json"
TIMESTAMP_FILE = "signing-timestamps.json"
KEY_FILE = "signing.key"

MISSION_MAX_BYTES = 1 << 20
"""A mission of MAX_ITEMS (1000) items, every field at its widest, is 362 kB as written."""
PARAMS_MAX_BYTES = 64 << 10
"""The whole parameter set is about 2 kB."""
SURFACE_MAX_BYTES = 4 << 10
"""One pressure and a date: under 100 B."""
TIMESTAMPS_MAX_BYTES = 64 << 10
"""The local timestamp, the floor and MAX_STREAMS (64) streams at 48-bit stamps: about 3 kB."""
KEY_MAX_BYTES = 256
"""A key is 32 raw bytes or 64 hex digits and a line end (66 B with CR LF)."""

SURFACE_FORMAT = "delphin-autopilot surface"
FILE_FORMAT = "delphin-autopilot mission"
FILE_VERSION = 1

TIMESTAMP_AHEAD_MAX_S = 86_400.0
"""Stored signing timestamps more than this ahead of a set clock are refused (assumed: a day).
The local timestamp runs ahead of the clock only by adopting a key holder's that is ahead of
it; one a day or more ahead is a wrong clock or a wrong file, and kept it would refuse every
new stream from a ground station on the right time until the clock caught up (2^60, beyond
the timestamp's 48 bits, refused every one for good)."""
CLOCK_SET_AFTER_S = 1_735_689_600.0
"""2025-01-01 00:00 UTC: a clock before it is not set (a vehicle computer without a battery
clock boots at 1970 or at its last saved time), and stored timestamps are not judged by it:
then they are all there is, which is why the spec has them stored."""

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
SHOWN_CHARS = 24
"""How much of a refused value or name a message quotes."""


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


class StateFile:
    """One file of the state directory: read within its bound, refused with a note and set
    aside, replaced atomically."""

    def __init__(self, path: Path, max_bytes: int, what: str) -> None:
        self.path = path
        self.max_bytes = max_bytes
        self.what = what
        self.notes: list[str] = []
        """Each refusal, said once more by the service as a STATUSTEXT when it starts."""
        for stale in remove_stale_temporaries(path):
            log.info("removed %s, left by an interrupted %s write", stale, what)

    def read_json(self) -> Any:
        """The file as JSON, None when there is no file; raises _Corrupt saying why it cannot
        be read (not a regular file, too large, unreadable) or is not JSON."""
        try:
            data = read_bounded(self.path, self.max_bytes)
        except FileRefusedError as exc:
            if exc.missing:
                return None
            raise _Corrupt(exc.reason.removeprefix("cannot read file: ")) from None
        try:
            return json.loads(data.decode("utf-8"))
        except UnicodeDecodeError as exc:
            raise _Corrupt(f"is not UTF-8 text ({exc.reason} at byte {exc.start})") from None
        except (ValueError, RecursionError) as exc:  # RecursionError: nested beyond the stack
            raise _Corrupt(f"is not valid JSON ({type(exc).__name__}: {exc})") from None

    def refuse(self, reason: str, instead: str) -> None:
        where = set_aside(self.path)
        note = f"{self.what} {self.path.name} refused: {reason}; {instead} (the file {where})"
        log.warning("%s, in %s", note, self.path.parent)
        self.notes.append(note)

    def write(self, data: bytes) -> None:
        write_atomic(self.path, data)


def shown(value: Any) -> str:
    """A value from a file, quoted short enough for a STATUSTEXT."""
    text = repr(value)
    return text if len(text) <= SHOWN_CHARS else text[: SHOWN_CHARS - 3] + "..."


# ---- the mission ---------------------------------------------------------------------------
class MissionStore:
    """The stored mission of one vehicle: read by :meth:`load`, replaced only whole; its speed
    changes checked against ``max_speed_m_s`` (``vehicle.max_speed_m_s``; 0: hover-only)."""

    def __init__(self, state_dir: str | Path, max_speed_m_s: float = 0.0) -> None:
        self.max_speed_m_s = max_speed_m_s
        self.directory = Path(state_dir)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.file = StateFile(self.directory / MISSION_FILE, MISSION_MAX_BYTES, "stored mission")
        self.path = self.file.path

    @property
    def notes(self) -> list[str]:
        return self.file.notes

    def load(self, max_depth_m: float) -> tuple[MissionItem, ...]:
        """The stored mission, checked against ``max_depth_m``; empty (and a warning, the bad
        file kept aside) when there is none or it cannot be flown."""
        empty = "starting with an empty mission"
        try:
            document = self.file.read_json()
            if document is None:
                log.warning("no stored mission at %s: %s", self.path, empty)
                return ()
            items = _decode(document)
        except _Corrupt as exc:
            self.file.refuse(str(exc), empty)
            return ()
        result, index = check_mission(items, max_depth_m, self.max_speed_m_s)
        if result != MAV_MISSION_ACCEPTED:
            reason = (
                f"fails the mission checks (MAV_MISSION_RESULT {result} at item {index}; "
                f"maximum depth {max_depth_m} m)"
            )
            self.file.refuse(reason, empty)
            return ()
        log.info("loaded the stored mission from %s: %d items", self.path, len(items))
        return items

    def replace(self, items: tuple[MissionItem, ...], max_depth_m: float) -> int:
        """Persist ``items`` atomically (blocking: call it from a worker thread); returns its id.

        Raises MissionError for a mission that fails the checks and OSError if it cannot be
        written; in both cases the file on disk is unchanged.
        """
        result, index = check_mission(items, max_depth_m, self.max_speed_m_s)
        if result != MAV_MISSION_ACCEPTED:
            raise MissionError(f"refusing to store a mission: result {result} at item {index}")
        ident = mission_id(items)
        self.file.write(_encode(items, ident).encode("utf-8"))
        return ident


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


def _decode(document: Any) -> tuple[MissionItem, ...]:
    if not isinstance(document, dict) or document.get("format") != FILE_FORMAT:
        raise _Corrupt(f"is not a {FILE_FORMAT!r} file")
    if document.get("version") != FILE_VERSION:
        raise _Corrupt(f"has version {shown(document.get('version'))}, expected {FILE_VERSION}")
    rows = document.get("items")
    if not isinstance(rows, list):
        raise _Corrupt("has no list of items")
    if len(rows) > MAX_ITEMS:
        raise _Corrupt(f"has {len(rows)} items, at most {MAX_ITEMS}")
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
            raise _Corrupt(f"item {index} field {name} is {shown(value)}")
        values[name] = value
    for name in _FLOAT_FIELDS:
        value = row[name]
        if isinstance(value, str) and value in _NON_FINITE:
            values[name] = _NON_FINITE[value]
        elif isinstance(value, float) or (isinstance(value, int) and not isinstance(value, bool)):
            try:
                values[name] = float(value)
            except OverflowError:
                raise _Corrupt(f"item {index} field {name} is {shown(value)}") from None
        else:
            raise _Corrupt(f"item {index} field {name} is {shown(value)}")
    return MissionItem(**values)


# ---- the parameters ------------------------------------------------------------------------
class ParamStore:
    """The parameter set in force, as JSON (name: value), replaced atomically."""

    def __init__(self, state_dir: Path) -> None:
        self.file = StateFile(state_dir / PARAMS_FILE, PARAMS_MAX_BYTES, "stored parameters")
        self.path = self.file.path

    @property
    def notes(self) -> list[str]:
        return self.file.notes

    def load(self, table: ParamTable) -> dict[str, float]:
        """The persisted set over the config's; the config's alone when the file is refused.

        A value of the wrong type, out of its range or breaking a rule between parameters
        refuses the whole file: a set is only ever flown whole. A name the table does not have
        (a parameter an update removed) is reported and skipped.
        """
        values = table.defaults()
        instead = "flying the config's values"
        try:
            stored = self.file.read_json()
        except _Corrupt as exc:
            self.file.refuse(str(exc), instead)
            return values
        if stored is None:
            return values
        if not isinstance(stored, dict):
            self.file.refuse("is not a JSON object of name: value", instead)
            return values
        merged = dict(values)
        wrong: list[str] = []
        unknown: list[str] = []
        for name, value in stored.items():
            definition = table.by_name.get(name)
            if definition is None:
                unknown.append(shown(name))
                continue
            number = _number(value)
            reason = definition.check(number) if number is not None else None
            if number is None:
                wrong.append(f"{name} is {shown(value)}, not a number")
            elif reason is not None:
                wrong.append(reason)
            else:
                merged[name] = number
        if not wrong:
            _, reason = table.build(merged)
            wrong += [reason] if reason is not None else []
        if wrong:
            self.file.refuse(_some(wrong, "; "), instead)
            return values
        if unknown:
            note = f"stored parameters {self.path.name}: no parameter {_some(unknown)}; skipped"
            log.warning("%s, in %s", note, self.path.parent)
            self.file.notes.append(note)
        return merged

    def save(self, values: dict[str, float]) -> None:
        self.file.write((json.dumps(values, indent=1, sort_keys=True) + "\n").encode())


def _some(reasons: list[str], sep: str = ", ", shown: int = 2) -> str:
    """The first few of a list, and how many more: a message stays short whatever the file."""
    more = f" and {len(reasons) - shown} more" if len(reasons) > shown else ""
    return sep.join(reasons[:shown]) + more


def _number(value: Any) -> float | None:
    """A JSON number as a float; None for anything else (true/false are not numbers here)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    try:
        return float(value)
    except OverflowError:  # an integer beyond a double
        return None


# ---- the surface reference -----------------------------------------------------------------
class SurfaceStore:
    """The last surface calibration (:mod:`autopilot.core.surface`): a bad or missing file, or a
    pressure outside the config's air-pressure range, is no calibration."""

    def __init__(self, state_dir: str | Path) -> None:
        self.file = StateFile(
            Path(state_dir) / SURFACE_FILE, SURFACE_MAX_BYTES, "stored surface calibration"
        )
        self.path = self.file.path

    @property
    def notes(self) -> list[str]:
        return self.file.notes

    def load(self, atmospheric_hpa: tuple[float, float]) -> float | None:
        """The stored pressure, if it is one the vehicle could have calibrated at the surface
        (``service.atmospheric_hpa``); otherwise None, and the surface is calibrated afresh."""
        instead = "the surface is calibrated afresh"
        try:
            document = self.file.read_json()
        except _Corrupt as exc:
            self.file.refuse(str(exc), instead)
            return None
        if document is None:
            return None
        if not isinstance(document, dict) or document.get("format") != SURFACE_FORMAT:
            self.file.refuse(f"is not a {SURFACE_FORMAT!r} file", instead)
            return None
        hpa = _number(document.get("hpa"))
        low, high = atmospheric_hpa
        if hpa is None or not low <= hpa <= high:  # NaN fails the comparison too
            held = shown(document.get("hpa")) if hpa is None else f"{hpa:g} hPa"
            reason = f"holds {held}, not an air pressure ({low:g}..{high:g} hPa)"
            self.file.refuse(reason, instead)
            return None
        log.info("stored surface pressure %.2f hPa (%s)", hpa, shown(document.get("calibrated")))
        return hpa

    def save(self, hpa: float) -> None:
        """Persist a calibration (blocking: call it from a worker thread)."""
        stamp = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        document = {"format": SURFACE_FORMAT, "hpa": hpa, "calibrated": stamp}
        self.file.write((json.dumps(document, indent=1) + "\n").encode("utf-8"))


# ---- signing: the key and the timestamps ---------------------------------------------------
SAVE_PERIOD_S = 5.0
"""How often changed timestamps are written: the spec asks for at least once a minute; a
shorter period narrows what a replay after a crash (SIGKILL, power loss) could reuse."""


class SigningStore:
    """The key file (read only) and the timestamps (replaced atomically) in the state dir."""

    def __init__(self, state_dir: Path) -> None:
        self.key_path = state_dir / KEY_FILE
        self.file = StateFile(
            state_dir / TIMESTAMP_FILE, TIMESTAMPS_MAX_BYTES, "stored signing timestamps"
        )
        self.timestamp_path = self.file.path

    @property
    def notes(self) -> list[str]:
        return self.file.notes

    def open(self, mode: str, wall_s: float) -> SigningState | None:
        """The signing state for ``service.gcs_signing``: None when links are unsigned."""
        if mode == "required":
            return self.load(wall_s)
        if os.path.lexists(self.key_path):
            note = f"{self.key_path} exists but ground-station links are unsigned"
            log.warning("%s", note)
            self.file.notes.append(note)
        return None

    def load(self, wall_s: float) -> SigningState:
        """The key and the persisted timestamps; raises LinkError naming the key file and why.

        Timestamps that are refused are set aside and the state starts from the clock; then
        the spec's new-stream rule applies, which accepts a replay up to a minute old.
        """
        state = SigningState(load_key(self.key_path))
        try:
            stored = _decode_timestamps(self.file.read_json(), wall_s)
        except _Corrupt as exc:
            self.file.refuse(str(exc), "starting from the clock")
            stored = None
        if stored is not None:
            state.timestamp, state.floor, state.streams = stored
        state.timestamp = max(state.timestamp, clock_timestamp(wall_s))
        log.info(
            "signing on ground-station links: key %s, %d streams remembered",
            self.key_path,
            len(state.streams),
        )
        return state

    def save(self, state: SigningState) -> None:
        self.file.write(_encode_timestamps(state))

    def close(self, state: SigningState | None) -> None:
        """The last save, on the way out; a failure is reported, not raised."""
        if state is None:
            return
        try:
            self.save(state)
        except OSError as exc:
            log.error("cannot save signing timestamps to %s: %s", self.timestamp_path, exc)

    async def keep_saved(
        self, state: SigningState, writer: DiskWriter, period_s: float = SAVE_PERIOD_S
    ) -> None:
        """Write the timestamps every ``period_s`` while they change, off the event loop."""
        while True:
            await asyncio.sleep(period_s)
            if not state.changed:
                continue
            data = _encode_timestamps(state)
            state.changed = False
            try:
                await writer.write(self.file.write, data)
            except OSError as exc:
                log.error("cannot save signing timestamps to %s: %s", self.timestamp_path, exc)
                state.changed = True


def _encode_timestamps(state: SigningState) -> bytes:
    streams = [[*stream, stamp] for stream, stamp in state.streams.items()]  # as last heard
    document = {"timestamp": state.timestamp, "floor": state.floor, "streams": streams}
    return json.dumps(document).encode()


def _decode_timestamps(document: Any, wall_s: float) -> tuple[int, int, dict[Stream, int]] | None:
    """(local timestamp, floor, streams) from the file; raises _Corrupt saying what is wrong."""
    if document is None:
        return None
    if not isinstance(document, dict) or not isinstance(document.get("streams"), list):
        raise _Corrupt("is not an object with a list of streams")

    def stamp(value: Any, what: str) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= TIMESTAMP_MAX:
            raise _Corrupt(f"{what} is {shown(value)}, not a 48-bit timestamp")
        return value

    timestamp = stamp(document.get("timestamp"), "the timestamp")
    floor = stamp(document.get("floor", 0), "the floor")
    rows = document["streams"]
    if len(rows) > MAX_STREAMS:
        raise _Corrupt(f"has {len(rows)} streams, at most {MAX_STREAMS}")
    streams: dict[Stream, int] = {}
    for row in rows:
        ids = row[:3] if isinstance(row, list) and len(row) == 4 else None
        if ids is None or not all(
            isinstance(i, int) and not isinstance(i, bool) and 0 <= i <= 255 for i in ids
        ):
            raise _Corrupt(f"has a stream {shown(row)}, not [link, system, component, timestamp]")
        streams[(ids[0], ids[1], ids[2])] = stamp(row[3], f"stream {ids}'s timestamp")
    latest = max([floor, *streams.values()])
    if latest > timestamp:
        raise _Corrupt(f"has a stream or floor at {latest}, after its local timestamp {timestamp}")
    ahead_s = (timestamp - clock_timestamp(wall_s)) / UNITS_PER_S
    if wall_s >= CLOCK_SET_AFTER_S and ahead_s > TIMESTAMP_AHEAD_MAX_S:
        raise _Corrupt(
            f"has a timestamp {ahead_s:.0f} s ahead of the clock "
            f"(more than {TIMESTAMP_AHEAD_MAX_S:.0f} s)"
        )
    return timestamp, floor, streams


def load_key(path: Path) -> bytes:
    """32 raw bytes, or 64 hex digits (with or without a newline); never logged.

    The file's type, size and mode are checked on the opened file before a byte is read.
    """
    try:
        data = read_bounded(path, KEY_MAX_BYTES, private=True)
    except FileRefusedError as exc:
        raise LinkError(f"signing key {path}: {exc.reason}") from None
    if len(data) == KEY_BYTES:
        return data
    text = data.strip()
    if len(text) == 2 * KEY_BYTES:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    raise LinkError(
        f"signing key {path}: expected {KEY_BYTES} bytes or {2 * KEY_BYTES} hex digits, "
        f"got {len(data)} bytes"
    )


def write_key(path: Path, key: bytes) -> None:
    """Store a key as hex, readable by the owner only (for tools and tests)."""
    if len(key) != KEY_BYTES:
        raise ValueError(f"a signing key is {KEY_BYTES} bytes")
    write_atomic(path, key.hex().encode() + b"\n")
    os.chmod(path, 0o600)
