"""A small ground station on pymavlink: what the demo, ``autopilot-mission`` and the tests speak.

Blocking by design (it is a client tool, not the vehicle): each call waits for its answer with
a timeout. It implements the ground-station side of the MAVLink command and mission protocols.

Signing (:meth:`GroundStation.setup_signing`): pymavlink signs what the station sends, but the
vehicle's signatures are checked by :class:`autopilot.mavlink.signing.SigningState`, the
vehicle's own verifier, not by pymavlink's ``check_signature``: that one records a stream's
timestamp before it compares the signature, so one forged frame with a far-future timestamp in
the vehicle's name would make every genuine frame from the vehicle "old" for good.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from typing import Any

from pymavlink import mavutil

from autopilot.errors import AutopilotError
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.messages import item_from_message, mission_item_int
from autopilot.mavlink.mission_items import MissionItem
from autopilot.mavlink.signing import SigningState, Verdict, clock_timestamp

Message = Any

GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = mavlink2.MAV_COMP_ID_MISSIONPLANNER
ITEM_TIMEOUT_S = 1.5
RETRIES = 5
STATUSTEXT_LEN = 50


class GcsError(AutopilotError):
    """The vehicle did not answer, or answered with an error."""


class GroundStation:
    """A MAVLink 2 ground station on one link (``udpin:127.0.0.1:0`` picks a free port)."""

    def __init__(
        self,
        url: str = "udpin:127.0.0.1:0",
        system_id: int = GCS_SYSTEM_ID,
        component_id: int = GCS_COMPONENT_ID,
        on_message: Callable[[Message], None] | None = None,
    ) -> None:
        self.conn = mavutil.mavlink_connection(
            url, source_system=system_id, source_component=component_id, dialect="common"
        )
        # mavutil picks a codec by name among pymavlink's own dialects, and ours is not one of
        # them: this connection alone gets the project's, MAVLink 2 from the first frame (so
        # mavutil never swaps it for a MAVLink 2 codec of its own).
        self.conn.mav = mavlink2.MAVLink(self.conn, srcSystem=system_id, srcComponent=component_id)
        self.conn.mav.robust_parsing = True
        self.conn.WIRE_PROTOCOL_VERSION = mavlink2.WIRE_PROTOCOL_VERSION
        self.target_system = 1
        self.target_component = 1
        self.on_message = on_message
        self.statustexts: list[str] = []
        self._chunks: dict[int, list[str]] = {}
        self._signing: SigningState | None = None
        self._link_id = 0
        self._signed_mav: Any = None

    @property
    def mav(self) -> Any:
        """The encoder: the project dialect's, MAVLink 2 from the first frame."""
        return self.conn.mav

    @property
    def port(self) -> int:
        return int(self.conn.port.getsockname()[1])

    def close(self) -> None:
        self.conn.close()

    # ---- signing -----------------------------------------------------------------------
    def setup_signing(self, key: bytes, link_id: int = 0) -> None:
        """Sign what this station sends with ``key`` on ``link_id``; accept from the vehicle only
        frames correctly signed with it (checked as the vehicle checks, see the module doc)."""
        self._signing = SigningState(key, timestamp=clock_timestamp(time.time()))
        self._link_id = link_id
        self._signed_mav = None
        self._sign_with(self.conn.mav)

    def _sign_with(self, mav: Any) -> None:
        """Key the encoder/decoder; pymavlink replaces it once the vehicle speaks MAVLink 2."""
        if self._signing is None or mav is self._signed_mav:
            return
        mav.signing.secret_key = self._signing.key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = self._link_id
        mav.signing.allow_unsigned_callback = None
        mav.signing.timestamp = max(mav.signing.timestamp, self._signing.timestamp)
        mav.check_signature = self._check_signature  # instead of pymavlink's, on this instance
        self._signed_mav = mav

    def _check_signature(self, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        if self._signing is None or self._signing.verify(msgbuf, -1) is not Verdict.ACCEPTED:
            return False
        mav = self.conn.mav  # the spec: adopt a newer correctly signed timestamp
        mav.signing.timestamp = max(mav.signing.timestamp, self._signing.timestamp)
        return True

    # ---- receive -----------------------------------------------------------------------
    def recv(self, timeout_s: float) -> Message | None:
        self._sign_with(self.conn.mav)
        msg = self.conn.recv_match(blocking=True, timeout=max(0.0, timeout_s))
        if msg is None:
            return None
        if self._signing is not None and self.conn.mav is not self._signed_mav:
            # pymavlink switched to a new (unkeyed) MAVLink 2 decoder while receiving this one
            self._sign_with(self.conn.mav)
            if not self._check_signature(bytearray(msg.get_msgbuf()), 0, 0):
                return None
        if msg.get_type() == "STATUSTEXT":
            self._statustext(msg)
        if self.on_message is not None:
            self.on_message(msg)
        return msg

    def _statustext(self, msg: Message) -> None:
        """Collect STATUSTEXT, joining MAVLink 2 chunks (same id, chunk_seq 0, 1, …)."""
        text = str(msg.text)
        chunk_id = int(getattr(msg, "id", 0) or 0)
        if chunk_id == 0:
            self.statustexts.append(text)
            return
        parts = self._chunks.setdefault(chunk_id, [])
        parts.append(text)
        if len(text.encode("ascii", "replace")) < STATUSTEXT_LEN:
            self.statustexts.append("".join(self._chunks.pop(chunk_id)))

    def wait(
        self,
        types: str | Iterable[str],
        timeout_s: float,
        predicate: Callable[[Message], bool] | None = None,
    ) -> Message | None:
        wanted = {types} if isinstance(types, str) else set(types)
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            msg = self.recv(left)
            if msg is None:
                continue
            if msg.get_type() in wanted and (predicate is None or predicate(msg)):
                return msg
        return None

    def wait_heartbeat(self, timeout_s: float = 10.0) -> Message:
        msg = self.wait("HEARTBEAT", timeout_s, lambda m: m.type == mavlink2.MAV_TYPE_SUBMARINE)
        if msg is None:
            raise GcsError(f"no vehicle heartbeat within {timeout_s} s")
        self.target_system = msg.get_srcSystem()
        self.target_component = msg.get_srcComponent()
        return msg

    def heartbeat(self) -> None:
        self.mav.heartbeat_send(
            mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, mavlink2.MAV_STATE_ACTIVE
        )

    # ---- commands ----------------------------------------------------------------------
    def command(self, command: int, *params: float, timeout_s: float = 3.0) -> int:
        """COMMAND_LONG with retries; returns the MAV_RESULT of its COMMAND_ACK."""
        padded = [*params, *([0.0] * (7 - len(params)))]
        for attempt in range(RETRIES):
            self.mav.command_long_send(
                self.target_system, self.target_component, command, attempt, *padded
            )
            ack = self.wait("COMMAND_ACK", timeout_s / RETRIES * 2, lambda m: m.command == command)
            if ack is not None:
                return int(ack.result)
        raise GcsError(f"no COMMAND_ACK for command {command}")

    def arm(self, arm: bool = True) -> int:
        return self.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if arm else 0.0)

    def set_mode(self, custom_mode: int) -> int:
        return self.command(
            mavlink2.MAV_CMD_DO_SET_MODE,
            float(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
            float(custom_mode),
        )

    def mission_start(self, first: int = 0) -> int:
        return self.command(mavlink2.MAV_CMD_MISSION_START, float(first), 0.0)

    # ---- parameters --------------------------------------------------------------------
    def set_param(self, name: str, value: float, timeout_s: float = 5.0) -> float:
        """PARAM_SET; returns the value the vehicle reports back (the old one if it refused)."""
        for _ in range(RETRIES):
            self.mav.param_set_send(
                self.target_system, self.target_component, name.encode("ascii"), value,
                mavlink2.MAV_PARAM_TYPE_REAL32,
            )  # fmt: skip
            reply = self.wait("PARAM_VALUE", timeout_s / RETRIES * 2, lambda m: m.param_id == name)
            if reply is not None:
                return float(reply.param_value)
        raise GcsError(f"no PARAM_VALUE for {name}")

    def params(self, timeout_s: float = 5.0) -> dict[str, float]:
        """PARAM_REQUEST_LIST: every parameter by name."""
        self.mav.param_request_list_send(self.target_system, self.target_component)
        values: dict[str, float] = {}
        count: int | None = None
        deadline = time.monotonic() + timeout_s
        while (count is None or len(values) < count) and time.monotonic() < deadline:
            msg = self.wait("PARAM_VALUE", deadline - time.monotonic())
            if msg is not None:
                values[str(msg.param_id)] = float(msg.param_value)
                count = int(msg.param_count)
        if count is None or len(values) < count:
            raise GcsError(f"got {len(values)} of {count} parameters")
        return values

    # ---- missions ----------------------------------------------------------------------
    def upload(self, items: tuple[MissionItem, ...], timeout_s: float = 10.0) -> int:
        """The upload sequence of the mission protocol; returns the MAV_MISSION_RESULT."""
        deadline = time.monotonic() + timeout_s
        self.mav.mission_count_send(
            self.target_system, self.target_component, len(items), mavlink2.MAV_MISSION_TYPE_MISSION
        )
        while time.monotonic() < deadline:
            msg = self.wait(
                ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"),
                min(ITEM_TIMEOUT_S, deadline - time.monotonic()),
            )
            if msg is None:
                continue
            if msg.get_type() == "MISSION_ACK":
                return int(msg.type)
            if 0 <= msg.seq < len(items):
                self._send_item(items[msg.seq])
        raise GcsError("mission upload timed out")

    def _send_item(self, item: MissionItem) -> None:
        self.mav.send(mission_item_int(self.target_system, self.target_component, item))

    def download(self, timeout_s: float = 10.0) -> tuple[MissionItem, ...]:
        """The download sequence; returns the items as the vehicle stores them."""
        self.mav.mission_request_list_send(
            self.target_system, self.target_component, mavlink2.MAV_MISSION_TYPE_MISSION
        )
        count_msg = self.wait("MISSION_COUNT", timeout_s)
        if count_msg is None:
            raise GcsError("no MISSION_COUNT")
        items: list[MissionItem] = []
        for seq in range(int(count_msg.count)):
            for _ in range(RETRIES):
                self.mav.mission_request_int_send(
                    self.target_system,
                    self.target_component,
                    seq,
                    mavlink2.MAV_MISSION_TYPE_MISSION,
                )
                msg = self.wait("MISSION_ITEM_INT", ITEM_TIMEOUT_S, _has_seq(seq))
                if msg is not None:
                    item, _ = item_from_message(msg)  # MISSION_ITEM_INT: always an item
                    if item is not None:
                        items.append(item)
                        break
            else:
                raise GcsError(f"no MISSION_ITEM_INT for item {seq}")
        self.mav.mission_ack_send(
            self.target_system, self.target_component, mavlink2.MAV_MISSION_ACCEPTED,
            mavlink2.MAV_MISSION_TYPE_MISSION,
        )  # fmt: skip
        return tuple(items)

    def clear(self, timeout_s: float = 5.0) -> int:
        self.mav.mission_clear_all_send(
            self.target_system, self.target_component, mavlink2.MAV_MISSION_TYPE_MISSION
        )
        ack = self.wait("MISSION_ACK", timeout_s)
        if ack is None:
            raise GcsError("no MISSION_ACK to MISSION_CLEAR_ALL")
        return int(ack.type)


def _has_seq(seq: int) -> Callable[[Message], bool]:
    return lambda msg: bool(msg.seq == seq)
