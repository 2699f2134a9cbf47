"""The ground-station links: what comes in is routed to the part that handles it, what a part
answers goes out, and what the vehicle says is broadcast.

Every ground-station link shares one rate limit per peer and, when configured, MAVLink 2
signing (docs/security.md). A message addressed to this vehicle goes to the part whose
:attr:`~autopilot.service.parts.Part.handles` names its type (the routing table); SET_MODE goes
to its part whatever its target, which the part checks as the message defines. A ground
station's HEARTBEAT is noted for the GCS failsafe. STATUSTEXT is chunked as MAVLink 2 allows
(:func:`~autopilot.mavlink.messages.statustext_chunks`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterable

from autopilot.config.service import ServiceParams
from autopilot.core.vehicle.events import Severity
from autopilot.errors import AutopilotError
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.links import Link
from autopilot.mavlink.messages import statustext_chunks
from autopilot.mavlink.peers import Message, Peer
from autopilot.mavlink.ratelimit import RateLimit
from autopilot.mavlink.signing import SigningState
from autopilot.service.parts import Part, Reply

log = logging.getLogger(__name__)

UNTARGETED = frozenset({"SET_MODE"})
"""Routed whatever their target fields say (the part checks them itself)."""


class GroundStations:
    """The ground-station links of one vehicle; see the module docstring."""

    def __init__(
        self,
        urls: tuple[str, ...],
        service: ServiceParams,
        signing: SigningState | None,
    ) -> None:
        limit = RateLimit(service.gcs_max_datagrams_per_s, service.gcs_max_bytes_per_s)
        self.system_id = service.system_id
        self.component_id = service.component_id
        self._routes: dict[str, Part] = {}
        self.links = [
            Link(
                f"gcs{i}",
                url,
                service.system_id,
                service.component_id,
                self._on_message,
                rate_limit=limit,
                signing=signing,
                link_id=i,
            )
            for i, url in enumerate(urls)
        ]
        self.heartbeat_at: float | None = None
        """Wall time (monotonic) of the last ground-station HEARTBEAT; None until one came."""
        self._statustext_id = 0

    def route(self, parts: Iterable[Part]) -> None:
        """The routing table: each message type to the one part that handles it."""
        for part in parts:
            for kind in part.handles:
                if kind in self._routes:
                    raise AutopilotError(f"{kind} is handled by two parts")
                self._routes[kind] = part

    def broadcast(self, msg: Message) -> None:
        for link in self.links:
            link.send(msg)

    def send(self, replies: Iterable[Reply]) -> None:
        for reply in replies:
            if reply.to is None:
                self.broadcast(reply.msg)
            else:
                link, peer = reply.to
                link.send(reply.msg, peer)

    def say(self, severity: Severity, text: str, logged: bool = True) -> None:
        """STATUSTEXT to every ground station, and the service log (unless it is there)."""
        self.send(self.statustext(severity, text, logged))

    def statustext(self, severity: Severity, text: str, logged: bool = True) -> list[Reply]:
        """The STATUSTEXT chunks of ``text`` for every ground station, logged now (unless it
        is there); for a part that answers with them after its reply."""
        if logged:
            level = logging.WARNING if severity <= Severity.WARNING else logging.INFO
            log.log(level, "%s", text)
        self._statustext_id = self._statustext_id % 255 + 1
        return [Reply(msg) for msg in statustext_chunks(severity, text, self._statustext_id)]

    def quiet_s(self) -> float | None:
        """Seconds since the last ground-station heartbeat (None: none heard yet)."""
        return None if self.heartbeat_at is None else time.monotonic() - self.heartbeat_at

    def _on_message(self, link: Link, peer: Peer, msg: Message) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            if msg.type == mavlink2.MAV_TYPE_GCS:
                self.heartbeat_at = time.monotonic()
            return
        part = self._routes.get(kind)
        if part is None or (kind not in UNTARGETED and not self.targets_us(msg)):
            return
        self.send(part.handle(link, peer, msg))

    def targets_us(self, msg: Message) -> bool:
        system = getattr(msg, "target_system", 0)
        component = getattr(msg, "target_component", 0)
        return system in (0, self.system_id) and component in (0, self.component_id)
