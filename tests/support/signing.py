"""Shared test support."""

from __future__ import annotations

import time
from typing import Any

from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.signing import clock_timestamp

KEY = bytes(range(32))
GCS_LINK_ID = 7


GCS_ID = (255, mavlink2.MAV_COMP_ID_MISSIONPLANNER)


def signed_frame(
    msg: Any,
    key: bytes,
    timestamp: int,
    link_id: int = GCS_LINK_ID,
    source: tuple[int, int] = GCS_ID,
) -> bytes:
    encoder = mavlink2.MAVLink(None, srcSystem=source[0], srcComponent=source[1])
    encoder.signing.secret_key = key
    encoder.signing.sign_outgoing = True
    encoder.signing.link_id = link_id
    encoder.signing.timestamp = timestamp
    return bytes(msg.pack(encoder))


def unsigned_frame(msg: Any, source: tuple[int, int] = GCS_ID) -> bytes:
    return bytes(msg.pack(mavlink2.MAVLink(None, srcSystem=source[0], srcComponent=source[1])))


def arm_message() -> Any:
    return mavlink2.MAVLink_command_long_message(
        1, 1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0
    )


def now_stamp() -> int:
    return clock_timestamp(time.time())


GCS_LINK_ID = 7
