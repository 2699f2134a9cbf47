"""The onboard service's configuration: MAVLink identity and links, depth sensing, telemetry
rates, signing."""

from __future__ import annotations

from dataclasses import dataclass, field

from autopilot.config.fields import (
    GRAVITY_M_S2,
    POSITIVE,
    SURFACE_PRESSURE_HPA,
    Pair,
)
from autopilot.errors import LinkError
from autopilot.linkurl import parse_url
from autopilot.typedyaml.building import Invalid

SIGNING_MODES = ("unsigned", "required")


@dataclass(frozen=True)
class ServiceParams:
    """The onboard service: MAVLink identity and links, depth sensing, telemetry rates."""

    system_id: int = field(metadata={"ge": 1, "le": 255})
    component_id: int = field(metadata={"ge": 1, "le": 255})
    vehicle_link: str
    """The sensor/actuator board (autopilot-sitl listens on udpin:127.0.0.1:14560 by default)."""
    gcs_links: tuple[str, ...]
    """Ground-station links; udpout:127.0.0.1:14550 is where ground stations listen."""
    surface_pressure_hpa: float | None = field(metadata=SURFACE_PRESSURE_HPA)
    """Pressure at the surface; null: calibrate at the surface (docs/safety.md)."""
    calibration_samples: int = field(metadata={"ge": 1, "le": 1000})
    atmospheric_hpa: Pair = field(metadata=SURFACE_PRESSURE_HPA)
    """(low, high): a calibration mean outside this is not air pressure and is refused."""
    recalibrate_within_m: float = field(metadata={"gt": 0.0, "le": 10.0})
    """After a restart, a mean deeper than the stored surface by more than this keeps it."""
    gravity_m_s2: float = field(metadata=GRAVITY_M_S2)
    attitude_hz: float = field(metadata={"gt": 0.0, "le": 50.0})
    """ATTITUDE to ground stations (wall clock)."""
    position_hz: float = field(metadata={"gt": 0.0, "le": 50.0})
    """GLOBAL_POSITION_INT and VFR_HUD to ground stations (wall clock)."""
    gcs_max_datagrams_per_s: float = field(metadata=POSITIVE)
    """What one ground-station peer may make the service parse; the rest is dropped."""
    gcs_max_bytes_per_s: float = field(metadata=POSITIVE)
    gcs_signing: str = field(metadata={"choices": SIGNING_MODES})
    """``required``: MAVLink 2 signing on every ground-station link, keyed by the state
    directory's ``signing.key``, and no start without it; ``unsigned``: none. The vehicle link
    is never signed (docs/security.md)."""

    def validate(self) -> None:
        low, high = self.atmospheric_hpa
        if not low < high:
            raise Invalid("atmospheric_hpa", f"need low < high, got {low} and {high}")
        for key, url in [("vehicle_link", self.vehicle_link)] + [
            (f"gcs_links.{i}", u) for i, u in enumerate(self.gcs_links)
        ]:
            try:
                parse_url(url)
            except LinkError as exc:
                raise Invalid(key, str(exc)) from None
