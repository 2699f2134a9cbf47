"""The ground-station links: what comes in is routed to its part, what goes out is broadcast.

Every ground-station link shares one rate limit per peer and, when configured, MAVLink 2
signing (docs/security.md). Incoming messages addressed to this vehicle go to the daemon's
router (commands, parameters, missions); a ground station's HEARTBEAT is noted for the GCS
failsafe. STATUSTEXT is chunked as MAVLink 2 allows
(:func:`~autopilot.mavlink.messages.statustext_chunks`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

from autopilot.config.service import ServiceParams
from autopilot.core.vehicle.events import Severity
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.links import Link
from autopilot.mavlink.messages import statustext_chunks
from autopilot.mavlink.peers import Message, Peer
from autopilot.mavlink.ratelimit import RateLimit
from autopilot.mavlink.signing import SigningState

log = logging.getLogger(__name__)

Route = Callable[[Link, Peer, Message], None]


def mav_severity(severity: Severity) -> int:
    """The MAV_SEVERITY of a core severity (same names)."""
    return int(getattr(mavlink2, f"MAV_SEVERITY_{severity.name}"))


class GroundStations:
    """The ground-station links of one vehicle; see the module docstring."""

    def __init__(
        self,
        urls: tuple[str, ...],
        service: ServiceParams,
        signing: SigningState | None,
        route: Route,
    ) -> None:
        limit = RateLimit(service.gcs_max_datagrams_per_s, service.gcs_max_bytes_per_s)
        self.system_id = service.system_id
        self.component_id = service.component_id
        self._route = route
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

    def broadcast(self, msg: Message) -> None:
        for link in self.links:
            link.send(msg)

    def say(self, severity: Severity, text: str) -> None:
        """STATUSTEXT to every ground station, and the service log."""
        level = logging.WARNING if severity <= Severity.WARNING else logging.INFO
        log.log(level, "%s", text)
        self._statustext_id = self._statustext_id % 255 + 1
        for msg in statustext_chunks(mav_severity(severity), text, self._statustext_id):
            self.broadcast(msg)

    def quiet_s(self) -> float | None:
        """Seconds since the last ground-station heartbeat (None: none heard yet)."""
        return None if self.heartbeat_at is None else time.monotonic() - self.heartbeat_at

    def _on_message(self, link: Link, peer: Peer, msg: Message) -> None:
        if msg.get_type() == "HEARTBEAT":
            if msg.type == mavlink2.MAV_TYPE_GCS:
                self.heartbeat_at = time.monotonic()
            return
        self._route(link, peer, msg)

    def targets_us(self, msg: Message) -> bool:
        system = getattr(msg, "target_system", 0)
        component = getattr(msg, "target_component", 0)
        return system in (0, self.system_id) and component in (0, self.component_id)
