"""The board's health reports as the vehicle reads them: the battery from BATTERY_STATUS and the
leak detector from SYS_STATUS (docs/board.md). One decoding, used by the service's board link,
the offline loop and the board check."""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

from autopilot.mavlink.dialect import delphin as mavlink2

UNMEASURED_MV = 65535
"""BATTERY_STATUS.voltages: a cell not measured (UINT16_MAX)."""
NO_CELL_EXT_MV = 0
"""BATTERY_STATUS.voltages_ext: a cell not there (0, so that the extension can be truncated)."""
LEAK_BIT = mavlink2.MAV_SYS_STATUS_SENSOR_LEAK
EXTENDED_BITS = mavlink2.MAV_SYS_STATUS_EXTENSION_USED


def pack_volts(voltages: Iterable[int], voltages_ext: Iterable[int] = ()) -> float:
    """The pack's voltage from BATTERY_STATUS's cells, as the common set defines them: the sum
    of the cells measured (one cell 0 holding the whole pack when cells are not measured one by
    one, cells 0 and 1 when the pack is above 65.534 V; cells 11-14 in ``voltages_ext``); NaN
    when none is."""
    cells = [int(v) for v in voltages if int(v) != UNMEASURED_MV]
    cells += [int(v) for v in voltages_ext if int(v) != NO_CELL_EXT_MV]
    return sum(cells) / 1000.0 if cells else math.nan


def battery_report(msg: Any) -> tuple[float, float]:
    """BATTERY_STATUS: (volts, amps), each NaN when not measured (current_battery −1)."""
    volts = pack_volts(msg.voltages, getattr(msg, "voltages_ext", None) or ())
    centiamps = int(msg.current_battery)
    return volts, (centiamps / 100.0 if centiamps >= 0 else math.nan)


def leak_report(msg: Any) -> bool | None:
    """SYS_STATUS's leak detector (its extended sensor bits, as ArduSub reads one): True wet,
    False dry, None when none is fitted or working (docs/board.md)."""
    if not int(msg.onboard_control_sensors_present) & EXTENDED_BITS:
        return None
    present = int(getattr(msg, "onboard_control_sensors_present_extended", 0))
    working = int(getattr(msg, "onboard_control_sensors_enabled_extended", 0))
    if not present & working & LEAK_BIT:
        return None
    return not int(getattr(msg, "onboard_control_sensors_health_extended", 0)) & LEAK_BIT
