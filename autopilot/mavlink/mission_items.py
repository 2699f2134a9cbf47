"""Mission items as the MAVLink mission protocol carries them, and what the vehicle flies of them.

A mission is stored as the MAVLink items it was uploaded as (so a download returns exactly what
was sent) and flown as the core's set-points (:mod:`autopilot.core.vehicle.mission`). The
conventions, after ArduSub's:

* a flown item is MAV_CMD_NAV_WAYPOINT in MAV_FRAME_GLOBAL_RELATIVE_ALT (3) or its ``_INT``
  twin (6), z = −depth in m, param1 = hold time in s, param2 = acceptance band in m
  (0 means :data:`~autopilot.core.vehicle.mission.DEFAULT_BAND_M`), lat/lon, param3 and param4
  ignored;
* item 0 in MAV_FRAME_GLOBAL (0) is the home position that MAVProxy and Mission Planner put at
  the head of a saved file: it is accepted and stored, and never flown;
* MAV_CMD_NAV_IDENTIFY (the project's dialect) is the identification manoeuvre at a depth, in
  the same frames with the same z: param1 = duration of the steps in s, param2 = the safe band in
  m (0 means :data:`~autopilot.core.vehicle.excitation.DEFAULT_BAND_M`), param3 and param4 = the
  steps on the thrust sum and difference in N (:mod:`autopilot.core.vehicle.excitation`);
* MAV_CMD_DO_CHANGE_SPEED sets the speed through the water of the set-points after it
  (:func:`~autopilot.core.vehicle.mission.check_speed`): param1 = speed type (0 only),
  param2 = speed in m/s (−1 no change, −2 the default, hover), param3 = throttle (none:
  −1, −2, 0 or NaN), param4, x, y, z reserved; in MAV_FRAME_MISSION (2), which QGroundControl
  sends for it, or the flown items' frames, which MAVProxy's and Mission Planner's files carry.

The core checks what an item asks of the vehicle and says why it cannot fly it
(:class:`~autopilot.core.vehicle.mission.Problem`); :func:`check_item` adds the protocol's own
checks (command, frame, fields that must be finite) and gives the MAV_MISSION_RESULT naming the
field. Float fields travel as float32 in MAVLink; :func:`as_transmitted` rounds an item the way
the wire does, so an item read from a file equals the one the vehicle stores after an upload.
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass, replace

import numpy as np

from autopilot.core.vehicle import mission as plan
from autopilot.core.vehicle.mission import Problem, Setpoint
from autopilot.mavlink.dialect import delphin as mavlink2

MAV_CMD_NAV_WAYPOINT: int = mavlink2.MAV_CMD_NAV_WAYPOINT
MAV_CMD_NAV_IDENTIFY: int = mavlink2.MAV_CMD_NAV_IDENTIFY
"""The identification manoeuvre, declared in the project's MAVLink dialect (delphin.xml)."""
FLOWN_COMMANDS = (MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_IDENTIFY)
MAV_CMD_DO_CHANGE_SPEED: int = mavlink2.MAV_CMD_DO_CHANGE_SPEED
MAV_FRAME_GLOBAL: int = mavlink2.MAV_FRAME_GLOBAL
MAV_FRAME_MISSION: int = mavlink2.MAV_FRAME_MISSION
MAV_FRAME_GLOBAL_RELATIVE_ALT: int = mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: int = mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
FLOWN_FRAMES = (MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
SPEED_FRAMES = (MAV_FRAME_MISSION, *FLOWN_FRAMES)
"""The frames a speed change may come in: it has no position, so the frame means nothing."""
MAV_MISSION_TYPE_MISSION: int = mavlink2.MAV_MISSION_TYPE_MISSION
MAV_MISSION_TYPE_FENCE: int = mavlink2.MAV_MISSION_TYPE_FENCE
MAV_MISSION_TYPE_RALLY: int = mavlink2.MAV_MISSION_TYPE_RALLY
MAV_MISSION_TYPE_ALL: int = mavlink2.MAV_MISSION_TYPE_ALL
"""Only meaningful in MISSION_CLEAR_ALL: clear every mission type."""

MAV_MISSION_ACCEPTED: int = mavlink2.MAV_MISSION_ACCEPTED
MAV_MISSION_ERROR: int = mavlink2.MAV_MISSION_ERROR
MAV_MISSION_UNSUPPORTED_FRAME: int = mavlink2.MAV_MISSION_UNSUPPORTED_FRAME
MAV_MISSION_UNSUPPORTED: int = mavlink2.MAV_MISSION_UNSUPPORTED
MAV_MISSION_NO_SPACE: int = mavlink2.MAV_MISSION_NO_SPACE
MAV_MISSION_INVALID: int = mavlink2.MAV_MISSION_INVALID
MAV_MISSION_INVALID_PARAM1: int = mavlink2.MAV_MISSION_INVALID_PARAM1
MAV_MISSION_INVALID_PARAM2: int = mavlink2.MAV_MISSION_INVALID_PARAM2
MAV_MISSION_INVALID_PARAM3: int = mavlink2.MAV_MISSION_INVALID_PARAM3
MAV_MISSION_INVALID_PARAM4: int = mavlink2.MAV_MISSION_INVALID_PARAM4
MAV_MISSION_INVALID_PARAM5_X: int = mavlink2.MAV_MISSION_INVALID_PARAM5_X
MAV_MISSION_INVALID_PARAM6_Y: int = mavlink2.MAV_MISSION_INVALID_PARAM6_Y
MAV_MISSION_INVALID_PARAM7: int = mavlink2.MAV_MISSION_INVALID_PARAM7
MAV_MISSION_INVALID_SEQUENCE: int = mavlink2.MAV_MISSION_INVALID_SEQUENCE
MAV_MISSION_DENIED: int = mavlink2.MAV_MISSION_DENIED
MAV_MISSION_OPERATION_CANCELLED: int = mavlink2.MAV_MISSION_OPERATION_CANCELLED

MISSION_STATE_UNKNOWN: int = mavlink2.MISSION_STATE_UNKNOWN
MISSION_STATE_NO_MISSION: int = mavlink2.MISSION_STATE_NO_MISSION
MISSION_STATE_NOT_STARTED: int = mavlink2.MISSION_STATE_NOT_STARTED
MISSION_STATE_ACTIVE: int = mavlink2.MISSION_STATE_ACTIVE
MISSION_STATE_PAUSED: int = mavlink2.MISSION_STATE_PAUSED
MISSION_STATE_COMPLETE: int = mavlink2.MISSION_STATE_COMPLETE

MAX_ITEMS = 1000

RESULT_OF: dict[Problem, int] = {
    Problem.HOLD: MAV_MISSION_INVALID_PARAM1,
    Problem.DURATION: MAV_MISSION_INVALID_PARAM1,
    Problem.BAND: MAV_MISSION_INVALID_PARAM2,
    Problem.BAND_OUTSIDE: MAV_MISSION_INVALID_PARAM2,
    Problem.STEP_SUM: MAV_MISSION_INVALID_PARAM3,
    Problem.NO_STEPS: MAV_MISSION_INVALID_PARAM3,
    Problem.STEP_DIFFERENCE: MAV_MISSION_INVALID_PARAM4,
    Problem.DEPTH: MAV_MISSION_INVALID_PARAM7,
    Problem.SPEED_TYPE: MAV_MISSION_INVALID_PARAM1,
    Problem.SPEED: MAV_MISSION_INVALID_PARAM2,
    Problem.HOVER_ONLY: MAV_MISSION_INVALID_PARAM2,
    Problem.THROTTLE: MAV_MISSION_INVALID_PARAM3,
}
"""The MAV_MISSION_RESULT of each reason the core refuses a set-point: the field it came in."""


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


def change_speed(seq: int, speed_m_s: float) -> MissionItem:
    """The item QGroundControl sends for a speed change through the water: MAV_FRAME_MISSION,
    speed type 0, throttle −1 (no change), the reserved params 0."""
    return MissionItem(
        seq=seq,
        frame=MAV_FRAME_MISSION,
        command=MAV_CMD_DO_CHANGE_SPEED,
        current=1 if seq == 0 else 0,
        autocontinue=1,
        param1=float(plan.SPEED_TYPE_THROUGH_WATER),
        param2=speed_m_s,
        param3=plan.SPEED_NO_CHANGE,
        param4=0.0,
        x=0,
        y=0,
        z=0.0,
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


def check_item(
    item: MissionItem, max_depth_m: float, max_speed_m_s: float = plan.HOVER_SPEED_M_S
) -> int:
    """The MAV_MISSION_RESULT for one item: MAV_MISSION_ACCEPTED or the specific reason.

    ``max_speed_m_s`` is the vehicle's ``vehicle.max_speed_m_s`` (0: hover-only, the config's
    default), against which a speed change is checked.

    param3 and param4 of a waypoint are ignored when flying, so NaN there (MAVLink's "use the
    default") is accepted; an infinite value never means anything and is refused. The home
    item is what MAVProxy and Mission Planner send (NAV_WAYPOINT, params 0, any finite
    altitude): never flown, so no param of it stands for a default, and every one must be
    finite.
    """
    if is_home(item):
        return _check_home(item)
    if item.command == MAV_CMD_DO_CHANGE_SPEED:
        return _check_speed(item, max_speed_m_s)
    if item.command not in FLOWN_COMMANDS:
        return MAV_MISSION_UNSUPPORTED
    if item.frame not in FLOWN_FRAMES:
        return MAV_MISSION_UNSUPPORTED_FRAME
    depth = -item.z
    if item.command == MAV_CMD_NAV_IDENTIFY:
        problem = plan.check_identify(
            depth, item.param1, item.param2, item.param3, item.param4, max_depth_m
        )
        return MAV_MISSION_ACCEPTED if problem is None else RESULT_OF[problem]
    problem = plan.check_waypoint(depth, item.param1, item.param2, max_depth_m)
    if problem in (Problem.HOLD, Problem.BAND):
        return RESULT_OF[problem]
    if math.isinf(item.param3):
        return MAV_MISSION_INVALID_PARAM3
    if math.isinf(item.param4):
        return MAV_MISSION_INVALID_PARAM4
    return MAV_MISSION_ACCEPTED if problem is None else RESULT_OF[problem]


def _check_speed(item: MissionItem, max_speed_m_s: float) -> int:
    if item.frame not in SPEED_FRAMES:
        return MAV_MISSION_UNSUPPORTED_FRAME
    # The limit as a float field carries it, so that a station sending the limit itself is
    # not refused because 1.2 rounds up to 1.2000000477 in float32.
    problem = plan.check_speed(item.param1, item.param2, item.param3, float32(max_speed_m_s))
    if problem is not None:
        return RESULT_OF[problem]
    if math.isinf(item.param4):
        return MAV_MISSION_INVALID_PARAM4
    if math.isinf(item.z):
        return MAV_MISSION_INVALID_PARAM7
    return MAV_MISSION_ACCEPTED


def deepest_m(item: MissionItem) -> float:
    """The deepest a flown item may take the vehicle: its depth, and an identification item's
    band below it (what FS_MAX_DEPTH is checked against, as :func:`check_item` does); a speed
    change takes it nowhere (0)."""
    if item.command == MAV_CMD_DO_CHANGE_SPEED:
        return 0.0
    if item.command == MAV_CMD_NAV_IDENTIFY:
        return -item.z + plan.identify_band(item.param2)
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


def check_mission(
    items: tuple[MissionItem, ...],
    max_depth_m: float,
    max_speed_m_s: float = plan.HOVER_SPEED_M_S,
) -> tuple[int, int | None]:
    """(result, index of the first bad item or None) for a whole mission."""
    if len(items) > MAX_ITEMS:
        return MAV_MISSION_NO_SPACE, None
    for index, item in enumerate(items):
        if item.seq != index:
            return MAV_MISSION_INVALID_SEQUENCE, index
        result = check_item(item, max_depth_m, max_speed_m_s)
        if result != MAV_MISSION_ACCEPTED:
            return result, index
    return MAV_MISSION_ACCEPTED, None


def setpoints(items: tuple[MissionItem, ...]) -> tuple[Setpoint, ...]:
    """The flown set-points of a checked mission, in order (the home item is skipped), each
    with the speed of the last speed change before it."""
    flown: list[Setpoint] = []
    speed_m_s, speed_seq = plan.HOVER_SPEED_M_S, -1
    for item in items:
        if is_home(item):
            continue
        if item.command == MAV_CMD_DO_CHANGE_SPEED:
            speed_m_s, speed_seq = plan.speed_after(speed_m_s, item.param2), item.seq
            continue
        setpoint = _setpoint(item)
        if speed_seq >= 0:
            setpoint = replace(setpoint, speed_m_s=speed_m_s, speed_seq=speed_seq)
        flown.append(setpoint)
    return tuple(flown)


def _setpoint(item: MissionItem) -> Setpoint:
    if item.command == MAV_CMD_NAV_IDENTIFY:
        return plan.identify_setpoint(
            item.seq, -item.z, item.param1, item.param2, item.param3, item.param4
        )
    return plan.waypoint_setpoint(item.seq, -item.z, item.param1, item.param2)


def reason_text(
    result: int,
    seq: int,
    item: MissionItem | None = None,
    max_depth_m: float = math.nan,
    max_speed_m_s: float = math.nan,
) -> str:
    """A short operator-facing reason (one STATUSTEXT carries 50 characters; longer ones go in
    chunks, which not every ground station joins)."""
    if item is not None and item.command == MAV_CMD_DO_CHANGE_SPEED:
        return f"item {seq}: {_speed_reason(result, item, max_speed_m_s)}"
    if item is not None:
        detail = {
            MAV_MISSION_UNSUPPORTED: f"command {item.command} (only {MAV_CMD_NAV_WAYPOINT}, "
            f"{MAV_CMD_NAV_IDENTIFY}, {MAV_CMD_DO_CHANGE_SPEED})",
            MAV_MISSION_UNSUPPORTED_FRAME: f"frame {item.frame} (3 or 6)",
            MAV_MISSION_INVALID_PARAM1: f"hold {item.param1:g} s",
            MAV_MISSION_INVALID_PARAM2: f"band {item.param2:g} m",
            MAV_MISSION_INVALID_PARAM3: "param3 infinite",
            MAV_MISSION_INVALID_PARAM4: "param4 infinite",
            MAV_MISSION_INVALID_PARAM7: f"depth {-item.z:g} m not 0..{max_depth_m:g}",
        }.get(result)
        if detail is not None:
            return f"item {seq}: {detail}"
    detail = {
        MAV_MISSION_INVALID_PARAM5_X: "x not finite",
        MAV_MISSION_INVALID_PARAM6_Y: "y not finite",
        MAV_MISSION_INVALID_SEQUENCE: "out of sequence",
    }.get(result, f"result {result}")
    return f"item {seq}: {detail}"


def _speed_reason(result: int, item: MissionItem, max_speed_m_s: float) -> str:
    """Why a speed change was refused, in the words of :func:`reason_text`."""
    hover_only = max_speed_m_s <= plan.HOVER_SPEED_M_S and item.param2 > 0.0  # NaN: False
    if result == MAV_MISSION_INVALID_PARAM2 and hover_only:
        return f"speed {item.param2:g} m/s: hover-only vehicle (vehicle.max_speed_m_s 0)"
    return {
        MAV_MISSION_UNSUPPORTED_FRAME: f"frame {item.frame} (2, 3 or 6)",
        MAV_MISSION_INVALID_PARAM1: f"speed type {item.param1:g} (only 0, through the water)",
        MAV_MISSION_INVALID_PARAM2: f"speed {item.param2:g} m/s not 0..{max_speed_m_s:g}",
        MAV_MISSION_INVALID_PARAM3: f"throttle {item.param3:g} (a speed is set, not a throttle)",
        MAV_MISSION_INVALID_PARAM4: "param4 infinite",
        MAV_MISSION_INVALID_PARAM7: "param7 infinite",
    }.get(result, f"result {result}")
