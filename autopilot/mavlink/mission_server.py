"""The vehicle side of the MAVLink mission protocol, as a sans-IO state machine.

No sockets, clocks, asyncio or callbacks. The service's mission part passes each decoded mission
message with the peer it came from (an opaque hashable for link and address; the sender's
sysid/compid come from the message header), the time and what the vehicle says now
(:class:`VehicleFacts`: the deepest set-point allowed, why a change is refused, the sequencer's
state), and performs the :class:`Answer`: it sends the (message, peer) pairs, the peer
:data:`~autopilot.mavlink.mission_state.BROADCAST` meaning every ground-station link, and applies
the events (:class:`Replaced`, :class:`MoveTo`) to the vehicle. :meth:`MissionServer.poll` runs the
timeouts and must be called regularly. An accepted mission is acknowledged only once it is
stored: :attr:`MissionServer.storing` hands it to the part, which writes it off the event loop
and calls :meth:`MissionServer.stored`; meanwhile every other change is denied.

What the spec (mavlink.io "Mission Protocol", common.xml) fixes and what is decided here where
it is silent, one row each: docs/missions.md, "The mission protocol on the vehicle".
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Hashable, Iterable
from dataclasses import dataclass, field
from typing import Any, ClassVar

from autopilot.mavlink import messages
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.messages import Key, Outgoing, Teller, ack_to, request_to
from autopilot.mavlink.mission_items import (
    MAV_MISSION_ACCEPTED,
    MAV_MISSION_DENIED,
    MAV_MISSION_ERROR,
    MAV_MISSION_INVALID_SEQUENCE,
    MAV_MISSION_NO_SPACE,
    MAV_MISSION_OPERATION_CANCELLED,
    MAV_MISSION_TYPE_ALL,
    MAV_MISSION_TYPE_FENCE,
    MAV_MISSION_TYPE_MISSION,
    MAV_MISSION_TYPE_RALLY,
    MAV_MISSION_UNSUPPORTED,
    MAX_ITEMS,
    MISSION_STATE_NO_MISSION,
    MissionItem,
    check_item,
    check_mission,
    deepest_m,
    is_home,
    mission_id,
    reason_text,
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


MAV_RESULT_ACCEPTED: int = mavlink2.MAV_RESULT_ACCEPTED
MAV_RESULT_DENIED: int = mavlink2.MAV_RESULT_DENIED
MAV_RESULT_FAILED: int = mavlink2.MAV_RESULT_FAILED

MISSION_MODE_UNKNOWN = 0
MISSION_MODE_IN_MISSION = 1
MISSION_MODE_SUSPENDED = 2

OTHER_PLAN_TYPES = (MAV_MISSION_TYPE_FENCE, MAV_MISSION_TYPE_RALLY)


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


@dataclass(frozen=True)
class VehicleFacts:
    """What the vehicle says now, for one call: the deepest a set-point may be, why the mission
    may not change now (None: it may), the sequencer's state for MISSION_CURRENT, and the
    fastest a speed change may ask (``vehicle.max_speed_m_s``; 0: hover-only)."""

    max_depth_m: float
    refusal: str | None
    status: CurrentStatus
    max_speed_m_s: float = 0.0


@dataclass(frozen=True)
class Replaced:
    """A new mission (possibly empty) is stored: the vehicle flies it from now on."""

    items: tuple[MissionItem, ...]


@dataclass(frozen=True)
class MoveTo:
    """A ground station asked the sequencer to fly item ``seq`` next (a valid, flown item)."""

    seq: int


MissionEvent = Replaced | MoveTo


@dataclass(frozen=True)
class Answer:
    """What a call asks of the service: messages to send, events to apply to the vehicle."""

    outgoing: list[Outgoing] = field(default_factory=list)
    events: tuple[MissionEvent, ...] = ()


class MissionServer:
    """The mission protocol of one vehicle component; see the module docstring."""

    def __init__(self, system_id: int, component_id: int, items: tuple[MissionItem, ...]) -> None:
        """``items`` is the stored mission."""
        self.system_id = system_id
        self.component_id = component_id
        self._items = items
        self._mission_id = mission_id(items)
        self.storing: Storing | None = None
        """The accepted mission the part must write now, then call :meth:`stored`."""
        self._facts = VehicleFacts(0.0, "no vehicle facts yet", CurrentStatus(0, 0))
        self._upload: Upload | None = None
        self._downloads = Downloads()
        self._finished: Finished | None = None
        self._say = Teller()

    @property
    def items(self) -> tuple[MissionItem, ...]:
        return self._items

    @property
    def mission_id(self) -> int:
        return self._mission_id

    @property
    def upload_in_progress(self) -> bool:
        return self._upload is not None

    def deepest_in_play_m(self) -> float:
        """The deepest set-point of the stored mission, of one accepted and being written, and
        of the items an upload has received so far: what a lower FS_MAX_DEPTH must not cut
        under (home items carry no depth; an identification item's band counts)."""
        groups: list[Iterable[MissionItem]] = [self._items]
        if self.storing is not None:
            groups.append(self.storing.items)
        if self._upload is not None:
            groups.append(self._upload.items)
        return max(
            (deepest_m(item) for group in groups for item in group if not is_home(item)),
            default=0.0,
        )

    # --- entry points ---------------------------------------------------------------------

    def handle(self, msg: Any, peer: Hashable, now_s: float, facts: VehicleFacts) -> Answer:
        """Answer one decoded message; messages of other protocols are ignored (nothing sent)."""
        handler = self._HANDLERS.get(msg.get_type())
        if handler is None or not self._for_us(msg):
            return Answer()
        self._facts = facts
        key: Key = (peer, msg.get_srcSystem(), msg.get_srcComponent())
        outgoing = handler(self, msg, key, now_s)
        if isinstance(outgoing, Answer):
            return outgoing
        return Answer(outgoing)

    def poll(self, now_s: float) -> list[Outgoing]:
        """Re-send a request whose item is late, cancel an upload out of retries, expire state."""
        self._downloads.expire(now_s)
        if self._finished is not None and now_s - self._finished.at_s > DEFAULT_TIMEOUT_S:
            self._finished = None
        upload = self._upload
        if upload is None or now_s < upload.deadline_s:
            return []
        return self._request_again(upload, now_s)

    def set_current_command(
        self, seq_param: float, reset_param: float, current_seq: int
    ) -> tuple[int, Answer]:
        """MAV_CMD_DO_SET_MISSION_CURRENT: (MAV_RESULT for the COMMAND_ACK if the vehicle agrees to
        the :class:`MoveTo` in the answer, the answer).

        param1 = -1 keeps the current item (``current_seq``); param2 (reset) must be 0 or 1. These
        missions have no jump counters, and moving the sequencer to an item restarts it there,
        so a reset needs nothing more than the set itself.
        """
        if reset_param not in (0.0, 1.0):
            told = self._say.tell(f"Set current: reset {reset_param} not 0 or 1")
            return MAV_RESULT_DENIED, Answer(told)
        if seq_param == -1.0:
            return self._check_set_current(current_seq)
        if not (math.isfinite(seq_param) and seq_param >= 0 and seq_param == int(seq_param)):
            return MAV_RESULT_DENIED, Answer(
                self._say.tell(f"Set current: {seq_param} is not an item")
            )
        return self._check_set_current(int(seq_param))

    def refused_move(self, seq: int) -> list[Outgoing]:
        """The vehicle refused the :class:`MoveTo` to ``seq``: say so (the result is DENIED)."""
        return self._say.tell(f"Set current: item {seq} refused now")

    def mission_current(self, status: CurrentStatus) -> Any:
        """MISSION_CURRENT for the 1 Hz stream (also sent when the current item moves)."""
        total = len(self.items) - (1 if self.items and is_home(self.items[0]) else 0)
        if total == 0:
            return messages.mission_current(
                status.seq, NO_MISSION_TOTAL, MISSION_STATE_NO_MISSION, status.mission_mode, 0
            )
        return messages.mission_current(
            status.seq, total, status.mission_state, status.mission_mode, self.mission_id
        )

    # --- upload ---------------------------------------------------------------------------

    def _on_count(self, msg: Any, key: Key, now_s: float) -> list[Outgoing]:
        plan, count = msg.mission_type, msg.count
        if plan in OTHER_PLAN_TYPES:
            result = MAV_MISSION_ACCEPTED if count == 0 else MAV_MISSION_UNSUPPORTED
            return [ack_to(key, result, plan)]
        if plan != MAV_MISSION_TYPE_MISSION:
            return [ack_to(key, MAV_MISSION_UNSUPPORTED, plan)]
        refusal = self._refusal(key, now_s)
        if refusal is not None:
            return self._say.deny(key, plan, refusal)
        out = self._take_over(key, now_s)
        progress_s = now_s
        if self._upload is not None:
            log.info("upload restarted by %s with %d items", key, count)
            progress_s = self._upload.progress_s  # a restart does not buy more time
            self._upload = None
        if count > MAX_ITEMS:
            limit = f"{count} items, at most {MAX_ITEMS}"
            return [*out, *self._say.reject(key, MAV_MISSION_NO_SPACE, limit)]
        if count == 0:
            return [*out, *self._store(key, (), last_seq=-1)]
        log.info("upload of %d items started by %s", count, key)
        self._upload = Upload(key, count, now_s + ITEM_TIMEOUT_S, progress_s)
        return [*out, request_to(key, 0)]

    def _on_item(self, msg: Any, key: Key, now_s: float) -> list[Outgoing]:
        upload = self._upload
        if upload is None or upload.key != key:
            finished = self._finished
            if finished is not None and finished.key == key and msg.seq == finished.last_seq:
                return [(finished.ack, key[0])]  # our ACK was lost; the GCS re-sent its item
            return []
        if msg.mission_type != MAV_MISSION_TYPE_MISSION:
            return []
        expected = len(upload.items)
        if msg.seq >= upload.count:
            return self._fail(
                upload,
                msg.seq,
                MAV_MISSION_INVALID_SEQUENCE,
                f"item {msg.seq} beyond count {upload.count}",
                now_s,
            )
        if msg.seq == expected - 1:
            return []  # a repeat of the item just accepted: the request for the next is out
        if msg.seq != expected:
            # Recoverable (the spec): ask again, on no retry and no new deadline, so that a
            # stream of wrong items neither cancels the upload nor keeps it alive.
            log.debug("item %d from %s out of sequence, expected %d", msg.seq, key, expected)
            return [request_to(key, expected)]
        item, result = messages.item_from_message(msg)
        if item is None:
            return self._fail(upload, msg.seq, result, reason_text(result, msg.seq), now_s)
        max_depth_m, max_speed_m_s = self._facts.max_depth_m, self._facts.max_speed_m_s
        result = check_item(item, max_depth_m, max_speed_m_s)
        if result != MAV_MISSION_ACCEPTED:
            reason = reason_text(result, item.seq, item, max_depth_m, max_speed_m_s)
            return self._fail(upload, item.seq, result, reason, now_s)
        upload.items.append(item)
        upload.retries = 0
        upload.progress_s = now_s
        if len(upload.items) < upload.count:
            upload.deadline_s = now_s + ITEM_TIMEOUT_S
            return [request_to(key, len(upload.items))]
        self._upload = None
        items = tuple(upload.items)
        result, index = check_mission(items, max_depth_m, max_speed_m_s)
        if result != MAV_MISSION_ACCEPTED:
            seq = index if index is not None else item.seq
            return self._fail(upload, item.seq, result, reason_text(result, seq), now_s)
        refusal = self._facts.refusal
        if refusal is not None:
            return self._fail(upload, item.seq, MAV_MISSION_DENIED, refusal, now_s)
        return self._store(key, items, last_seq=item.seq)

    def _request_again(self, upload: Upload, now_s: float) -> list[Outgoing]:
        seq = len(upload.items)
        if upload.retries >= MAX_RETRIES or now_s - upload.progress_s >= DEFAULT_TIMEOUT_S:
            self._upload = None
            log.warning(
                "upload by %s cancelled: no item %d for %.2f s",
                upload.key,
                seq,
                now_s - upload.progress_s,
            )
            return [
                ack_to(upload.key, MAV_MISSION_OPERATION_CANCELLED, MAV_MISSION_TYPE_MISSION),
                *self._say.tell(f"Mission upload timed out at item {seq}", upload.key[0]),
            ]
        upload.retries += 1
        upload.deadline_s = now_s + ITEM_TIMEOUT_S
        return [request_to(upload.key, seq)]

    def _fail(
        self, upload: Upload, last_seq: int, result: int, reason: str, now_s: float
    ) -> list[Outgoing]:
        self._upload = None
        log.info("upload by %s rejected (MAV_MISSION_RESULT %d): %s", upload.key, result, reason)
        ack = ack_to(upload.key, result, MAV_MISSION_TYPE_MISSION)
        self._finished = Finished(upload.key, last_seq, ack[0], now_s)
        return [ack, *self._say.tell(f"Mission rejected: {reason}", upload.key[0])]

    def _store(
        self,
        key: Key,
        items: tuple[MissionItem, ...],
        last_seq: int,
        plan: int = MAV_MISSION_TYPE_MISSION,
    ) -> list[Outgoing]:
        """Hand ``items`` (every check passed) to the daemon to write; answered by stored()."""
        self.storing = Storing(key, items, last_seq, plan)
        return []

    def stored(self, now_s: float, error: str | None) -> Answer:
        """The part wrote :attr:`storing` (``error`` None) or could not; answer its sender. The
        :class:`Replaced` event comes first: MISSION_CURRENT follows once the vehicle flies it
        (:meth:`mission_current`)."""
        storing, self.storing = self.storing, None
        if storing is None:
            return Answer()
        key, items = storing.key, storing.items
        if error is not None:
            log.error("could not store the mission from %s: %s", key, error)
            return Answer(
                [
                    ack_to(key, MAV_MISSION_ERROR, storing.plan),
                    *self._say.tell("Mission not stored: state directory error", key[0]),
                ]
            )
        self._items, self._mission_id = items, mission_id(items)
        self._downloads.forget(key)
        log.info("mission of %d items from %s stored, id %#010x", len(items), key, self._mission_id)
        ack = ack_to(key, MAV_MISSION_ACCEPTED, storing.plan, self._mission_id)
        self._finished = Finished(key, storing.last_seq, ack[0], now_s)
        return Answer([ack], (Replaced(items),))

    def _on_clear(self, msg: Any, key: Key, now_s: float) -> list[Outgoing]:
        plan = msg.mission_type
        if plan in OTHER_PLAN_TYPES:
            return [ack_to(key, MAV_MISSION_ACCEPTED, plan)]
        if plan not in (MAV_MISSION_TYPE_MISSION, MAV_MISSION_TYPE_ALL):
            return [ack_to(key, MAV_MISSION_UNSUPPORTED, plan)]
        refusal = self._refusal(key, now_s)
        if refusal is not None:
            return self._say.deny(key, plan, refusal)
        taken = self._take_over(key, now_s)
        self._upload = None  # only this peer's own upload can be in progress here
        return [*taken, *self._store(key, (), last_seq=-1, plan=plan)]

    def _refusal(self, key: Key, now_s: float) -> str | None:
        """Why ``key`` may not change the mission now, or None."""
        if self.storing is not None:
            return "a mission is being stored"
        upload = self._upload
        if upload is not None and upload.key != key and not upload.stalled(now_s):
            return "another ground station is uploading"
        return self._facts.refusal

    def _take_over(self, key: Key, now_s: float) -> list[Outgoing]:
        """Cancel another station's stalled upload for ``key``'s (checked by _refusal)."""
        upload = self._upload
        if upload is None or upload.key == key:
            return []
        log.warning(
            "upload by %s stalled for %.2f s: cancelled for %s",
            upload.key,
            now_s - upload.progress_s,
            key,
        )
        self._upload = None
        return [
            ack_to(upload.key, MAV_MISSION_OPERATION_CANCELLED, MAV_MISSION_TYPE_MISSION),
            *self._say.tell(
                "Mission upload stalled: another ground station took over", upload.key[0]
            ),
        ]

    def _on_request_list(self, msg: Any, key: Key, now_s: float) -> list[Outgoing]:
        return self._downloads.request_list(msg, key, now_s, self.items, self.mission_id)

    def _on_request(self, msg: Any, key: Key, now_s: float) -> list[Outgoing]:
        return self._downloads.request(msg, key, now_s, self.items)

    def _on_ack(self, msg: Any, key: Key, now_s: float) -> list[Outgoing]:
        self._downloads.forget(key)
        if self._upload is not None and self._upload.key == key:
            log.info("upload cancelled by %s (MAV_MISSION_RESULT %d)", key, msg.type)
            self._upload = None
        return []

    # --- current item ---------------------------------------------------------------------

    def _on_set_current(self, msg: Any, key: Key, now_s: float) -> Answer:
        return self._check_set_current(msg.seq)[1]

    def _check_set_current(self, seq: int) -> tuple[int, Answer]:
        items = self.items
        if not 0 <= seq < len(items):
            told = self._say.tell(f"Set current: no item {seq} of {len(items)}")
            return MAV_RESULT_FAILED, Answer(told)
        if is_home(items[seq]):
            return MAV_RESULT_FAILED, Answer(
                self._say.tell("Set current: item 0 is home, not flown")
            )
        return MAV_RESULT_ACCEPTED, Answer(events=(MoveTo(seq),))

    # --- helpers --------------------------------------------------------------------------

    def _for_us(self, msg: Any) -> bool:
        if (msg.get_srcSystem(), msg.get_srcComponent()) == (self.system_id, self.component_id):
            return False  # our own message, echoed by a router
        return msg.target_system in (0, self.system_id) and msg.target_component in (
            0,
            self.component_id,
        )

    _HANDLERS: ClassVar[
        dict[str, Callable[[MissionServer, Any, Key, float], list[Outgoing] | Answer]]
    ] = {
        "MISSION_COUNT": _on_count,
        "MISSION_ITEM_INT": _on_item,
        "MISSION_ITEM": _on_item,
        "MISSION_REQUEST_LIST": _on_request_list,
        "MISSION_REQUEST_INT": _on_request,
        "MISSION_REQUEST": _on_request,
        "MISSION_ACK": _on_ack,
        "MISSION_CLEAR_ALL": _on_clear,
        "MISSION_SET_CURRENT": _on_set_current,
    }
    HANDLED: ClassVar[frozenset[str]] = frozenset(_HANDLERS)
    """The message types the server answers."""
