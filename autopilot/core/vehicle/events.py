"""What the pure core asks its caller to do besides commanding thrust: events, as data.

The control sample, the operator transitions and the supervision ticks of the core return
these; the service performs them (STATUSTEXT to ground stations, MISSION_ITEM_REACHED,
MISSION_CURRENT, systemd READY, persisting a surface calibration) and the offline loop collects
them. Nothing here knows MAVLink: :class:`Severity` has MAVLink's MAV_SEVERITY names, and the
protocol layer maps them by name.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum


class Severity(IntEnum):
    """How urgent an announcement is, most urgent first (the names of MAV_SEVERITY)."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


@dataclass(frozen=True)
class Say:
    """Tell the operator (STATUSTEXT) and the service log."""

    severity: Severity
    text: str


@dataclass(frozen=True)
class ItemReached:
    """The mission item ``seq`` was reached (MISSION_ITEM_REACHED)."""

    seq: int


@dataclass(frozen=True)
class CurrentItemChanged:
    """The mission's current item or state changed (MISSION_CURRENT, sent at once)."""


@dataclass(frozen=True)
class Ready:
    """The first state estimate exists: the vehicle can be armed (systemd READY=1)."""


@dataclass(frozen=True)
class SurfaceCalibrated:
    """A new surface pressure was measured at the surface: persist it for a restart."""

    hpa: float


Event = Say | ItemReached | CurrentItemChanged | Ready | SurfaceCalibrated
