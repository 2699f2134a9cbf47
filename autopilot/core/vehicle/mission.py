"""Missions of depth set-points: the stored items, their validation, and the pure sequencer.

A mission is stored as the MAVLink items it was uploaded as (so a download returns exactly what
was sent) and flown as a list of :class:`Setpoint`. The conventions, after ArduSub's:

* a flown item is MAV_CMD_NAV_WAYPOINT in MAV_FRAME_GLOBAL_RELATIVE_ALT (3) or its ``_INT``
  twin (6), z = −depth in m, param1 = hold time in s, param2 = acceptance band in m
  (0 means :data:`DEFAULT_BAND_M`), lat/lon, param3 and param4 ignored;
* item 0 in MAV_FRAME_GLOBAL (0) is the home position that MAVProxy and Mission Planner put at
  the head of a saved file: it is accepted and stored, and never flown;
* the next set-point starts once the depth has stayed inside the band for the hold time
  (section 4: ±0.2 m for 60 s); leaving the band restarts the clock. After the last item the
  vehicle holds its depth and the mission is complete;
* MAV_CMD_NAV_IDENTIFY (the project's dialect) is the identification manoeuvre at a depth, in
  the same frames with the same z: param1 = duration of the steps in s, param2 = the safe band in m
  (0 means :data:`~autopilot.core.vehicle.excitation.DEFAULT_BAND_M`), param3 and param4 = the steps
  on the thrust sum and difference in N (:mod:`autopilot.core.vehicle.excitation`). It settles, then
  steps for its duration, and is reached when the duration is over.

Float fields travel as float32 in MAVLink; :func:`as_transmitted` rounds an item the way the wire
does, so an item read from a file equals the one the vehicle stores after an upload.

The MAV_* numbers are MAVLink's (common.xml); this module does not import pymavlink.
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass, replace

import numpy as np

from autopilot.core.vehicle import excitation as ex
from autopilot.core.vehicle.excitation import Excitation

MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_IDENTIFY = 46100
"""The identification manoeuvre, declared in the project's MAVLink dialect (delphin.xml), in a
range no dialect pymavlink ships uses."""
FLOWN_COMMANDS = (MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_IDENTIFY)
MAV_FRAME_GLOBAL = 0
MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 6
FLOWN_FRAMES = (MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
MAV_MISSION_TYPE_MISSION = 0
MAV_MISSION_TYPE_FENCE = 1
MAV_MISSION_TYPE_RALLY = 2
MAV_MISSION_TYPE_ALL = 255
"""Only meaningful in MISSION_CLEAR_ALL: clear every mission type."""

MAV_MISSION_ACCEPTED = 0
MAV_MISSION_ERROR = 1
MAV_MISSION_UNSUPPORTED_FRAME = 2
MAV_MISSION_UNSUPPORTED = 3
MAV_MISSION_NO_SPACE = 4
MAV_MISSION_INVALID = 5
MAV_MISSION_INVALID_PARAM1 = 6
MAV_MISSION_INVALID_PARAM2 = 7
MAV_MISSION_INVALID_PARAM3 = 8
MAV_MISSION_INVALID_PARAM4 = 9
MAV_MISSION_INVALID_PARAM5_X = 10
MAV_MISSION_INVALID_PARAM6_Y = 11
MAV_MISSION_INVALID_PARAM7 = 12
MAV_MISSION_INVALID_SEQUENCE = 13
MAV_MISSION_DENIED = 14
MAV_MISSION_OPERATION_CANCELLED = 15

MISSION_STATE_UNKNOWN = 0
MISSION_STATE_NO_MISSION = 1
MISSION_STATE_NOT_STARTED = 2
MISSION_STATE_ACTIVE = 3
MISSION_STATE_PAUSED = 4
MISSION_STATE_COMPLETE = 5

DEFAULT_BAND_M = 0.2
"""Section 4: the vehicle must stay within ±0.2 m of the set-point."""
MAX_HOLD_S = 86_400.0
"""A day: a longer hold is taken as a typing error."""
MAX_ITEMS = 1000


@dataclass(frozen=True)
class MissionItem:
    """One item as MISSION_ITEM_INT carries it (x, y in degE7); stored and returned verbatim.

    The deprecated float MISSION_ITEM is converted at the protocol edge, which rejects a
    non-finite x or y there (MAV_MISSION_INVALID_PARAM5_X / _PARAM6_Y).
    """

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = MAV_MISSION_TYPE_MISSION


@dataclass(frozen=True)
class Setpoint:
    """A flown item: hold ``depth_m`` within ``band_m`` for ``hold_s``; ``seq`` is its index.

    With ``excite`` it is the identification manoeuvre: ``band_m`` is its safe band and
    ``hold_s`` the item's time once settled.
    """

    seq: int
    depth_m: float
    hold_s: float
    band_m: float
    pitch_rad: float = 0.0
    excite: Excitation | None = None

    @property
    def deepest_m(self) -> float:
        """The deepest the item may take the vehicle: the manoeuvre's band counts."""
        return self.depth_m + self.band_m if self.excite is not None else self.depth_m


def is_home(item: MissionItem) -> bool:
    return item.seq == 0 and item.frame == MAV_FRAME_GLOBAL


def waypoint(seq: int, depth_m: float, hold_s: float, band_m: float = 0.0) -> MissionItem:
    """The item a ground station would send for a depth set-point."""
    return MissionItem(
        seq=seq,
        frame=MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        command=MAV_CMD_NAV_WAYPOINT,
        current=1 if seq == 0 else 0,
        autocontinue=1,
        param1=hold_s,
        param2=band_m,
        param3=0.0,
        param4=0.0,
        x=0,
        y=0,
        z=-depth_m,
    )


def identify(
    seq: int, depth_m: float, duration_s: float, band_m: float, sum_n: float, difference_n: float
) -> MissionItem:
    """The item a ground station would send for the identification manoeuvre at ``depth_m``."""
    return replace(
        waypoint(seq, depth_m, duration_s, band_m),
        command=MAV_CMD_NAV_IDENTIFY,
        param3=sum_n,
        param4=difference_n,
    )


def float32(value: float) -> float:
    """``value`` as MAVLink carries a float field: rounded to float32 (overflow gives ±inf)."""
    with np.errstate(over="ignore"):
        return float(np.float32(value))


def as_transmitted(item: MissionItem) -> MissionItem:
    """The item as it arrives off the wire: params and z rounded to float32."""
    return replace(
        item,
        param1=float32(item.param1),
        param2=float32(item.param2),
        param3=float32(item.param3),
        param4=float32(item.param4),
        z=float32(item.z),
    )


_ITEM_LAYOUT = struct.Struct("<HBHBBffffiifB")


def mission_id(items: tuple[MissionItem, ...]) -> int:
    """The plan id MAVLink calls opaque_id: a CRC-32 of every field of every item.

    0 means "no mission" (MISSION_CURRENT.mission_id), so an empty mission has id 0 and a
    non-empty one never does. The same items always give the same id, so a ground station that
    uploads a mission identical to the stored one is told, correctly, that nothing changed.
    """
    if not items:
        return 0
    crc = 0
    for item in items:
        crc = zlib.crc32(
            _ITEM_LAYOUT.pack(
                item.seq,
                item.frame,
                item.command,
                item.current,
                item.autocontinue,
                item.param1,
                item.param2,
                item.param3,
                item.param4,
                item.x,
                item.y,
                item.z,
                item.mission_type,
            ),
            crc,
        )
    return crc or 1


def check_item(item: MissionItem, max_depth_m: float) -> int:
    """The MAV_MISSION_RESULT for one item: MAV_MISSION_ACCEPTED or the specific reason.

    param3 and param4 are ignored when flying, so NaN there (MAVLink's "use the default") is
    accepted; an infinite value never means anything and is refused. The home item is what
    MAVProxy and Mission Planner send (NAV_WAYPOINT, params 0, any finite altitude): never
    flown, so no param of it stands for a default, and every one must be finite.
    """
    if is_home(item):
        return _check_home(item)
    if item.command not in FLOWN_COMMANDS:
        return MAV_MISSION_UNSUPPORTED
    if item.frame not in FLOWN_FRAMES:
        return MAV_MISSION_UNSUPPORTED_FRAME
    if item.command == MAV_CMD_NAV_IDENTIFY:
        return _check_identify(item, max_depth_m)
    if not (math.isfinite(item.param1) and 0.0 <= item.param1 <= MAX_HOLD_S):
        return MAV_MISSION_INVALID_PARAM1
    if not (math.isfinite(item.param2) and item.param2 >= 0.0):
        return MAV_MISSION_INVALID_PARAM2
    if math.isinf(item.param3):
        return MAV_MISSION_INVALID_PARAM3
    if math.isinf(item.param4):
        return MAV_MISSION_INVALID_PARAM4
    if not math.isfinite(item.z) or item.z > 0.0 or -item.z > max_depth_m:
        return MAV_MISSION_INVALID_PARAM7
    return MAV_MISSION_ACCEPTED


def _check_identify(item: MissionItem, max_depth_m: float) -> int:
    """The identification item: its steps must be something, its band inside the water."""
    if not (math.isfinite(item.param1) and 0.0 < item.param1 <= ex.MAX_DURATION_S):
        return MAV_MISSION_INVALID_PARAM1
    if not (math.isfinite(item.param2) and item.param2 >= 0.0):
        return MAV_MISSION_INVALID_PARAM2
    for value, result in ((item.param3, MAV_MISSION_INVALID_PARAM3),
                          (item.param4, MAV_MISSION_INVALID_PARAM4)):  # fmt: skip
        if not (math.isfinite(value) and 0.0 <= value <= ex.MAX_AMPLITUDE_N):
            return result
    if item.param3 == 0.0 and item.param4 == 0.0:
        return MAV_MISSION_INVALID_PARAM3  # no steps at all: a hold, not an identification
    if not math.isfinite(item.z) or item.z > 0.0 or -item.z > max_depth_m:
        return MAV_MISSION_INVALID_PARAM7
    band = identify_band(item.param2)
    if -item.z - band < ex.SURFACE_CLEARANCE_M or -item.z + band > max_depth_m:
        return MAV_MISSION_INVALID_PARAM2  # the band would reach the surface or the floor
    return MAV_MISSION_ACCEPTED


def identify_band(param2: float) -> float:
    """The safe band an identification item's param2 asks for."""
    return param2 if param2 > 0.0 else ex.DEFAULT_BAND_M


def deepest_m(item: MissionItem) -> float:
    """The deepest a flown item may take the vehicle: its depth, and an identification item's
    band below it (what FS_MAX_DEPTH is checked against, as :func:`check_item` does)."""
    if item.command == MAV_CMD_NAV_IDENTIFY:
        return -item.z + identify_band(item.param2)
    return -item.z


def _check_home(item: MissionItem) -> int:
    if item.command != MAV_CMD_NAV_WAYPOINT:
        return MAV_MISSION_UNSUPPORTED
    for value, result in (
        (item.param1, MAV_MISSION_INVALID_PARAM1),
        (item.param2, MAV_MISSION_INVALID_PARAM2),
        (item.param3, MAV_MISSION_INVALID_PARAM3),
        (item.param4, MAV_MISSION_INVALID_PARAM4),
        (item.z, MAV_MISSION_INVALID_PARAM7),
    ):
        if not math.isfinite(value):
            return result
    return MAV_MISSION_ACCEPTED


def check_mission(items: tuple[MissionItem, ...], max_depth_m: float) -> tuple[int, int | None]:
    """(result, index of the first bad item or None) for a whole mission."""
    if len(items) > MAX_ITEMS:
        return MAV_MISSION_NO_SPACE, None
    for index, item in enumerate(items):
        if item.seq != index:
            return MAV_MISSION_INVALID_SEQUENCE, index
        result = check_item(item, max_depth_m)
        if result != MAV_MISSION_ACCEPTED:
            return result, index
    return MAV_MISSION_ACCEPTED, None


def setpoints(items: tuple[MissionItem, ...]) -> tuple[Setpoint, ...]:
    """The flown set-points of a checked mission, in order (the home item is skipped)."""
    return tuple(_setpoint(item) for item in items if not is_home(item))


def _setpoint(item: MissionItem) -> Setpoint:
    if item.command == MAV_CMD_NAV_IDENTIFY:
        steps = Excitation(item.param1, item.param3, item.param4, item.seq)
        return Setpoint(item.seq, -item.z, steps.item_s, identify_band(item.param2), 0.0, steps)
    band = item.param2 if item.param2 > 0.0 else DEFAULT_BAND_M
    return Setpoint(item.seq, -item.z, item.param1, band)


@dataclass(frozen=True)
class Progress:
    """Where a mission stands: the index into its set-points, and since when it is in band."""

    index: int = 0
    inside_since_s: float | None = None
    complete: bool = False
    stepping_since_s: float | None = None
    """An identification item: when its steps started (None: still settling)."""


def advance(
    plan: tuple[Setpoint, ...], progress: Progress, depth_m: float, t_s: float
) -> tuple[Progress, Setpoint | None]:
    """Update progress with the depth at time t_s; returns the set-point just reached, if any.

    Pure: the caller passes the time (sensor time, not wall time).
    """
    if progress.complete or not plan:
        return Progress(progress.index, None, True), None
    current = plan[progress.index]
    if current.excite is not None and progress.stepping_since_s is not None:
        if t_s - progress.stepping_since_s < current.excite.duration_s:
            return progress, None  # the manoeuvre's guards keep the depth; its clock runs on
        return _passed(plan, progress, current)
    band, hold = current.band_m, current.hold_s
    if current.excite is not None:  # settling before the steps
        band, hold = min(band, ex.SETTLE_BAND_M), ex.SETTLE_S
    if abs(depth_m - current.depth_m) > band:
        return Progress(progress.index, None, False), None
    since = progress.inside_since_s if progress.inside_since_s is not None else t_s
    if t_s - since < hold:
        return Progress(progress.index, since, False), None
    if current.excite is not None:
        return Progress(progress.index, None, False, t_s), None
    return _passed(plan, progress, current)


def _passed(
    plan: tuple[Setpoint, ...], progress: Progress, current: Setpoint
) -> tuple[Progress, Setpoint | None]:
    """The item just reached: the next one, or the mission complete."""
    if progress.index + 1 >= len(plan):
        return Progress(progress.index, None, True), current
    return Progress(progress.index + 1, None, False), current


def target(plan: tuple[Setpoint, ...], progress: Progress) -> Setpoint | None:
    """The set-point being flown (the last one is held once complete)."""
    if not plan:
        return None
    return plan[min(progress.index, len(plan) - 1)]
