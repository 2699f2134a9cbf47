"""A small ground station on pymavlink: what the demo, ``autopilot-mission`` and the tests speak.

Blocking by design (it is a client tool, not the vehicle): each call waits for its answer with
a timeout. It implements the ground-station side of the MAVLink command, parameter and mission
protocols.

Given ``heartbeat_period_s``, the station sends its own HEARTBEAT (MAV_TYPE_GCS) at that period
whenever it waits for the vehicle, from the first moment it can reach it (a ``udpin`` link knows
where the vehicle is once it has heard from it), so the vehicle counts it as a ground station
for as long as it is connected: its GCS failsafe (FS_GCS_TOUT) judges exactly these heartbeats.

A ``udpin`` port held by another program is refused with :class:`PortTakenError`: pymavlink binds
with SO_REUSEADDR, so without that check two listeners share the port and the vehicle's
datagrams reach only one of them.

Signing (:meth:`GroundStation.setup_signing`): pymavlink signs what the station sends, but the
vehicle's signatures are checked by :class:`autopilot.mavlink.signing.SigningState`, the
vehicle's own verifier, not by pymavlink's ``check_signature``: that one records a stream's
timestamp before it compares the signature, so one forged frame with a far-future timestamp in
the vehicle's name would make every genuine frame from the vehicle "old" for good.
"""

from __future__ import annotations

import errno
import socket
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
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
TEXT_GRACE_S = 0.5
"""How long after a COMMAND_ACK to wait for the STATUSTEXT that says what the vehicle did or why
it refused, which it sends right after the ACK (autopilot/service/operator.py)."""
RESULT_NAMES = {
    k: v.name.removeprefix("MAV_RESULT_") for k, v in mavlink2.enums["MAV_RESULT"].items()
}


class GcsError(AutopilotError):
    """The vehicle did not answer, or answered with an error."""


class NoHeartbeatError(GcsError):
    """No vehicle HEARTBEAT arrived on the link within the time allowed."""

    def __init__(self, url: str, timeout_s: float) -> None:
        self.url, self.timeout_s = url, timeout_s
        super().__init__(f"no vehicle heartbeat within {timeout_s:g} s on {url}")


class PortTakenError(GcsError):
    """The UDP port to listen on is held by another program."""

    def __init__(self, host: str, port: int) -> None:
        self.host, self.port = host, port
        super().__init__(f"UDP port {port} ({host}) is taken: another program listens on it")


@dataclass(frozen=True)
class Answer:
    """The vehicle's answer to a command: its MAV_RESULT, and the STATUSTEXTs that came with it
    (from the moment the command was sent to the ACK, and the first within a short grace after)."""

    result: int
    texts: tuple[str, ...] = ()

    @property
    def accepted(self) -> bool:
        return bool(self.result == mavlink2.MAV_RESULT_ACCEPTED)

    @property
    def result_name(self) -> str:
        """``DENIED``, ``TEMPORARILY_REJECTED`` … (MAV_RESULT without its prefix)."""
        return str(RESULT_NAMES.get(self.result, self.result))


def udp_listen_address(url: str) -> tuple[str, int] | None:
    """(host, port) a pymavlink ``udpin:``/``udp:`` URL binds, or None for any other link."""
    kind, _, rest = url.partition(":")
    if kind not in ("udpin", "udp"):
        return None
    host, _, port = rest.rpartition(":")
    try:
        return host, int(port)
    except ValueError:
        return None


def check_port_free(url: str) -> None:
    """Raise :class:`PortTakenError` if the UDP port ``url`` listens on is bound by anyone.

    A bind without SO_REUSEADDR fails with EADDRINUSE on any port already bound, whether the
    holder set SO_REUSEADDR (pymavlink, MAVProxy) or not.
    """
    address = udp_listen_address(url)
    if address is None or address[1] == 0:
        return
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.bind(address)
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise PortTakenError(*address) from None
            raise


class GroundStation:
    """A MAVLink 2 ground station on one link (``udpin:127.0.0.1:0`` picks a free port)."""

    def __init__(
        self,
        url: str = "udpin:127.0.0.1:0",
        system_id: int = GCS_SYSTEM_ID,
        component_id: int = GCS_COMPONENT_ID,
        on_message: Callable[[Message], None] | None = None,
        heartbeat_period_s: float | None = None,
    ) -> None:
        self.url = url
        check_port_free(url)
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
        self.heartbeat_period_s = heartbeat_period_s
        self._next_heartbeat = 0.0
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

    # ---- heartbeat ---------------------------------------------------------------------
    def _reachable(self) -> bool:
        """Whether a frame sent now goes anywhere: a udpin link sends only to those it heard."""
        return not getattr(self.conn, "udp_server", False) or bool(self.conn.clients)

    def _beat(self) -> float | None:
        """Send the periodic HEARTBEAT if it is due; returns seconds until the next one."""
        if self.heartbeat_period_s is None:
            return None
        now = time.monotonic()
        if now >= self._next_heartbeat and self._reachable():
            self.heartbeat()
            self._next_heartbeat = now + self.heartbeat_period_s
        return max(0.0, self._next_heartbeat - now)

    # ---- receive -----------------------------------------------------------------------
    def recv(self, timeout_s: float) -> Message | None:
        deadline = time.monotonic() + max(0.0, timeout_s)
        while True:
            self._sign_with(self.conn.mav)
            until_beat = self._beat()
            left = max(0.0, deadline - time.monotonic())
            wait_s = left if until_beat is None else min(left, until_beat)
            msg = self.conn.recv_match(blocking=True, timeout=wait_s)
            if msg is not None:
                self._beat()  # the first frame from the vehicle makes a udpin link reachable
                break
            if time.monotonic() >= deadline:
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
            raise NoHeartbeatError(self.url, timeout_s)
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
        name = getattr(mavlink2.enums["MAV_CMD"].get(command), "name", str(command))
        raise GcsError(f"no COMMAND_ACK for {name}")

    def ask(
        self, command: int, *params: float, timeout_s: float = 3.0, settle: bool = True
    ) -> Answer:
        """:meth:`command`, with the STATUSTEXTs that arrived from sending it to its ACK and,
        with ``settle``, the first that follows the ACK within :data:`TEXT_GRACE_S` (what the
        vehicle did, or why it refused). Without: a command whose texts all come before its
        ACK (MAV_CMD_RUN_PREARM_CHECKS) waits for nothing more."""
        mark = len(self.statustexts)
        result = self.command(command, *params, timeout_s=timeout_s)
        if settle:
            self.wait_text(len(self.statustexts))
        return Answer(result, tuple(self.statustexts[mark:]))

    def wait_text(self, count: int, timeout_s: float = TEXT_GRACE_S) -> None:
        """Until more than ``count`` STATUSTEXTs are complete, or ``timeout_s`` (the grace for
        the text that follows an answer)."""
        deadline = time.monotonic() + timeout_s
        while len(self.statustexts) <= count and (left := deadline - time.monotonic()) > 0:
            self.wait("STATUSTEXT", left)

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

    def request(self, msg_id: int, timeout_s: float = 3.0) -> Message | None:
        """MAV_CMD_REQUEST_MESSAGE: the message itself, or None if the vehicle cannot send it."""
        wanted = mavlink2.mavlink_map[msg_id].msgname
        if self.command(mavlink2.MAV_CMD_REQUEST_MESSAGE, float(msg_id)) != (
            mavlink2.MAV_RESULT_ACCEPTED
        ):
            return None
        return self.wait(wanted, timeout_s)

    # ---- parameters --------------------------------------------------------------------
    def param(self, name: str, timeout_s: float = 3.0) -> float | None:
        """PARAM_REQUEST_READ by name: the value, or None when the vehicle says it has no such
        parameter (its STATUSTEXT "no parameter NAME")."""
        unknown = f"no parameter {name}"
        for _ in range(RETRIES):
            self.mav.param_request_read_send(
                self.target_system, self.target_component, name.encode("ascii"), -1
            )
            reply = self.wait(
                ("PARAM_VALUE", "STATUSTEXT"),
                timeout_s / RETRIES * 2,
                lambda m: m.text == unknown if m.get_type() == "STATUSTEXT" else m.param_id == name,
            )
            if reply is not None:
                return float(reply.param_value) if reply.get_type() == "PARAM_VALUE" else None
        raise GcsError(f"no PARAM_VALUE for {name}")

    def set_param(self, name: str, value: float, timeout_s: float = 5.0) -> float:
        """PARAM_SET; returns the value the vehicle reports back (the old one if it refused)."""
        for _ in range(RETRIES):
            self.mav.param_set_send(
                self.target_system,
                self.target_component,
                name.encode("ascii"),
                value,
                mavlink2.MAV_PARAM_TYPE_REAL32,
            )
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
            self.target_system,
            self.target_component,
            mavlink2.MAV_MISSION_ACCEPTED,
            mavlink2.MAV_MISSION_TYPE_MISSION,
        )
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
