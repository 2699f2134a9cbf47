"""What the mission server (:mod:`autopilot.mavlink.mission_server`) keeps between messages and
says: the spec's timeouts, who a message is from and for, the state of an upload, of a mission
being stored and of a finished upload, the downloads' snapshots, and the operator's reasons.
Sans-IO like the server."""

from __future__ import annotations

import logging
import math
from collections.abc import Hashable
from dataclasses import dataclass, field
from typing import Any

from autopilot.core.vehicle.events import Severity
from autopilot.mavlink import messages
from autopilot.mavlink.mission_items import (
    MAV_CMD_NAV_IDENTIFY,
    MAV_CMD_NAV_WAYPOINT,
    MAV_MISSION_DENIED,
    MAV_MISSION_INVALID_PARAM1,
    MAV_MISSION_INVALID_PARAM2,
    MAV_MISSION_INVALID_PARAM3,
    MAV_MISSION_INVALID_PARAM4,
    MAV_MISSION_INVALID_PARAM5_X,
    MAV_MISSION_INVALID_PARAM6_Y,
    MAV_MISSION_INVALID_PARAM7,
    MAV_MISSION_INVALID_SEQUENCE,
    MAV_MISSION_TYPE_FENCE,
    MAV_MISSION_TYPE_MISSION,
    MAV_MISSION_TYPE_RALLY,
    MAV_MISSION_UNSUPPORTED,
    MAV_MISSION_UNSUPPORTED_FRAME,
    MissionItem,
)

log = logging.getLogger(__name__)

ITEM_TIMEOUT_S = 0.25
"""The spec's timeout for a mission item request."""
DEFAULT_TIMEOUT_S = 1.5
"""The spec's default timeout."""
MAX_RETRIES = 5
"""The spec's maximum number of retries."""
NO_MISSION_TOTAL = 65535
"""MISSION_CURRENT.total when there is no mission (UINT16_MAX)."""

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_DENIED = 2
MAV_RESULT_FAILED = 4

MISSION_MODE_UNKNOWN = 0
MISSION_MODE_IN_MISSION = 1
MISSION_MODE_SUSPENDED = 2

OTHER_PLAN_TYPES = (MAV_MISSION_TYPE_FENCE, MAV_MISSION_TYPE_RALLY)


class _Broadcast:
    def __repr__(self) -> str:
        return "BROADCAST"


BROADCAST: Hashable = _Broadcast()
"""The peer of a message for every ground-station link."""

Outgoing = tuple[Any, Hashable]
"""(pymavlink message, peer): the daemon packs the message with its own MAVLink instance."""
Key = tuple[Hashable, int, int]
"""A conversation partner: (daemon's peer, sender sysid, sender compid)."""


@dataclass(frozen=True)
class CurrentStatus:
    """The sequencer's state for MISSION_CURRENT, supplied by the daemon."""

    seq: int
    mission_state: int
    mission_mode: int = MISSION_MODE_UNKNOWN


@dataclass
class Upload:
    key: Key
    count: int
    deadline_s: float
    progress_s: float
    """When the last expected item came (or the upload started): what the timeouts run from."""
    items: list[MissionItem] = field(default_factory=list)
    retries: int = 0

    def stalled(self, now_s: float) -> bool:
        """No expected item for the spec's item timeout: the uploader is late."""
        return now_s - self.progress_s >= ITEM_TIMEOUT_S


@dataclass
class Download:
    items: tuple[MissionItem, ...]
    last_s: float


@dataclass(frozen=True)
class Storing:
    """An accepted mission waiting to be written; ``items`` empty for a clear."""

    key: Key
    items: tuple[MissionItem, ...]
    last_seq: int
    plan: int


@dataclass(frozen=True)
class Finished:
    key: Key
    last_seq: int
    ack: Any
    at_s: float


def ack_to(key: Key, result: int, plan: int, opaque_id: int = 0) -> Outgoing:
    """MISSION_ACK to a conversation partner."""
    return messages.mission_ack(key[1], key[2], result, plan, opaque_id), key[0]


def request_to(key: Key, seq: int) -> Outgoing:
    """MISSION_REQUEST_INT for item ``seq`` of an upload."""
    return messages.mission_request_int(key[1], key[2], seq, MAV_MISSION_TYPE_MISSION), key[0]


class Teller:
    """The server's STATUSTEXTs (MAVLink 2 chunks when longer than one message carries) and the
    refusals that go with one."""

    def __init__(self) -> None:
        self._statustext_id = 0

    def tell(self, text: str, peer: Hashable = BROADCAST) -> list[Outgoing]:
        self._statustext_id = self._statustext_id % 255 + 1
        chunks = messages.statustext_chunks(Severity.WARNING, text, self._statustext_id)
        return [(chunk, peer) for chunk in chunks]

    def deny(self, key: Key, plan: int, reason: str) -> list[Outgoing]:
        log.info("mission change by %s denied: %s", key, reason)
        return [
            ack_to(key, MAV_MISSION_DENIED, plan),
            *self.tell(f"Mission denied: {reason}", key[0]),
        ]

    def reject(self, key: Key, result: int, reason: str) -> list[Outgoing]:
        log.info("upload by %s rejected (MAV_MISSION_RESULT %d): %s", key, result, reason)
        return [
            ack_to(key, result, MAV_MISSION_TYPE_MISSION),
            *self.tell(f"Mission rejected: {reason}", key[0]),
        ]


class Downloads:
    """Each downloading peer's snapshot of the mission, kept until its ACK or the spec's 1.5 s
    without a request, so that an upload by someone else mid-download cannot mix two missions."""

    def __init__(self) -> None:
        self._by_key: dict[Key, Download] = {}

    def expire(self, now_s: float) -> None:
        for key in [k for k, d in self._by_key.items() if now_s - d.last_s > DEFAULT_TIMEOUT_S]:
            log.debug("download by %s timed out", key)
            del self._by_key[key]

    def forget(self, key: Key) -> None:
        self._by_key.pop(key, None)

    def request_list(
        self, msg: Any, key: Key, now_s: float, items: tuple[MissionItem, ...], plan_id: int
    ) -> list[Outgoing]:
        """MISSION_REQUEST_LIST: MISSION_COUNT, and a snapshot for the requests to follow."""
        plan = msg.mission_type
        if plan in OTHER_PLAN_TYPES:
            return [(messages.mission_count(key[1], key[2], 0, plan, 0), key[0])]
        if plan != MAV_MISSION_TYPE_MISSION:
            return [ack_to(key, MAV_MISSION_UNSUPPORTED, plan)]
        self._by_key[key] = Download(items, now_s)
        count = messages.mission_count(key[1], key[2], len(items), plan, plan_id)
        return [(count, key[0])]

    def request(
        self, msg: Any, key: Key, now_s: float, items: tuple[MissionItem, ...]
    ) -> list[Outgoing]:
        """MISSION_REQUEST(_INT): the item from the peer's snapshot (else the stored mission)."""
        plan = msg.mission_type
        if plan in OTHER_PLAN_TYPES:
            return [ack_to(key, MAV_MISSION_INVALID_SEQUENCE, plan)]
        if plan != MAV_MISSION_TYPE_MISSION:
            return [ack_to(key, MAV_MISSION_UNSUPPORTED, plan)]
        download = self._by_key.get(key)
        if download is not None:
            download.last_s = now_s
            items = download.items
        if msg.seq >= len(items):
            return [ack_to(key, MAV_MISSION_INVALID_SEQUENCE, plan)]
        return [(messages.mission_item_int(key[1], key[2], items[msg.seq]), key[0])]


def reason_text(
    result: int, seq: int, item: MissionItem | None = None, max_depth_m: float = math.nan
) -> str:
    """A short operator-facing reason (one STATUSTEXT carries 50 characters; longer ones go in
    chunks, which not every ground station joins)."""
    if item is not None:
        detail = {
            MAV_MISSION_UNSUPPORTED: f"command {item.command} (only {MAV_CMD_NAV_WAYPOINT}, "
            f"{MAV_CMD_NAV_IDENTIFY})",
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
