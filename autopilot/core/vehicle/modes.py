"""Flight modes and arming: what the vehicle is doing, and which requests it accepts (pure).

Custom mode numbers coincide with ArduSub's where the meaning does, so ground stations that
know ArduSub (MAVProxy, QGroundControl, pymavlink's ``mode_mapping_sub`` for MAV_TYPE_SUBMARINE)
show sensible names and their ``mode`` commands work:

    STANDBY     0   thrusters stopped; shown by ArduSub-aware tools as STABILIZE
    DEPTH_HOLD  2   hold a commanded depth at zero pitch (ArduSub's ALT_HOLD)
    AUTO        3   fly the stored mission
    SURFACE     9   safe command (minimum thrust): the positively buoyant vehicle rises

Arming allows the thrusters to run; the controller flies only when armed in DEPTH_HOLD or AUTO.
Disarming returns to STANDBY. Texts for the operator name a mode as :attr:`Mode.shown` does, with
the name ArduSub-aware ground stations show beside the vehicle's own where the two differ.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum


class Mode(IntEnum):
    STANDBY = 0
    DEPTH_HOLD = 2
    AUTO = 3
    SURFACE = 9

    @property
    def shown(self) -> str:
        """The name for operators: ``DEPTH_HOLD (ALT_HOLD)``, the ArduSub name that ground
        stations show in brackets where it differs from the vehicle's."""
        ardusub = ARDUSUB_NAMES[self]
        return self.name if ardusub == self.name else f"{self.name} ({ardusub})"

    @classmethod
    def from_name(cls, name: str) -> Mode | None:
        aliases = {"ALT_HOLD": cls.DEPTH_HOLD, "STABILIZE": cls.STANDBY, "MANUAL": cls.STANDBY}
        upper = name.upper()
        if upper in cls.__members__:
            return cls[upper]
        return aliases.get(upper)


ARDUSUB_NAMES = {
    Mode.STANDBY: "STABILIZE",
    Mode.DEPTH_HOLD: "ALT_HOLD",
    Mode.AUTO: "AUTO",
    Mode.SURFACE: "SURFACE",
}
"""ArduSub's names for these custom mode numbers (its ``control_mode_t``, as pymavlink's
``mode_mapping_sub`` lists them): what MAVProxy and QGroundControl display."""


@dataclass(frozen=True)
class Decision:
    """The answer to a request: accepted or not, and the words for STATUSTEXT/logs."""

    accepted: bool
    reason: str
    temporary: bool = False
    """A refusal that may succeed later (MAV_RESULT_TEMPORARILY_REJECTED, not DENIED)."""


def can_arm(ready: bool, not_ready_reason: str, failsafe: str | None) -> Decision:
    if failsafe is not None:
        return Decision(False, f"arming refused: failsafe {failsafe} is latched; clear it first")
    if not ready:
        return Decision(False, f"arming refused: {not_ready_reason}", temporary=True)
    return Decision(True, "armed")


def can_enter(mode: Mode, has_mission: bool, failsafe: str | None) -> Decision:
    """Whether a request to switch to ``mode`` is accepted."""
    if failsafe is not None and mode in (Mode.DEPTH_HOLD, Mode.AUTO):
        return Decision(False, f"{mode.shown} refused: failsafe {failsafe} is latched")
    if mode is Mode.AUTO and not has_mission:
        return Decision(False, "AUTO refused: no mission stored", temporary=True)
    return Decision(True, f"mode {mode.name}")
