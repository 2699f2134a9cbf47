"""The onboard service's configuration: MAVLink identity and links, depth sensing, telemetry
rates, signing, log retention."""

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

MB = 1_000_000
"""Bytes in the megabyte of the log limits (SI, as ``du --si`` and ``df -H`` count)."""
MAX_LOG_MB = 1.0e9
"""A petabyte: beyond any vehicle computer's disk, so a larger figure is a typing error."""


@dataclass(frozen=True)
class LogRetention:
    """How much of the log directory's run logs and tlogs the service keeps
    (:mod:`autopilot.service.retention`).

    The defaults are the shipped file's; each holds for a vehicle computer with a few tens of
    GB of storage writing the measured 15-24 MB of logs per hour of running.
    """

    max_total_mb: float | None = field(default=2000.0, metadata={"gt": 0.0, "le": MAX_LOG_MB})
    """The service's log files together, MB; the oldest starts' files go first. 2000 MB is
    over 80 hours of running at 24 MB/h, and leaves most of a 16 GB card to the system.
    null: no size limit. The files being written are never removed, so they alone may
    exceed it."""
    max_age_days: float | None = field(default=90.0, metadata={"gt": 0.0, "le": 36500.0})
    """Files last written longer ago than this are removed; 90 days: a season of trials, long
    enough to copy every run off. null: no age limit. By the vehicle computer's clock."""
    min_free_mb: float = field(default=500.0, metadata={"ge": 0.0, "le": MAX_LOG_MB})
    """Free space on the log directory's filesystem below this, MB: a warning to ground
    stations (nothing is removed for it). 500 MB is about 20 hours of logs, and room for the
    system's own journal and updates. 0: no warning."""
    check_interval_s: float = field(default=60.0, metadata={"ge": 0.1, "le": 3600.0})
    """How often the limits are checked while running (and once at start), wall clock; at
    24 MB/h the files grow by 0.4 MB a minute between checks."""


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
    calibration_steady_m: float = field(metadata={"gt": 0.0, "le": 1.0})
    """A window of readings whose least-squares line moves less than this (as depth) is at rest:
    the vehicle has stopped rising; a rising one is not calibrated on its way up."""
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
    log_retention: LogRetention = field(default_factory=LogRetention)
    """Size and age limits of the log directory, and the free space to warn below."""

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
