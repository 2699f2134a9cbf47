"""The board's health messages decoded as the common message set defines them."""

from __future__ import annotations

import math

from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.health import battery_report, pack_volts

NONE = 65535


def _battery(cells: list[int], centiamps: int = 250, ext: list[int] | None = None) -> object:
    msg = mavlink2.MAVLink_battery_status_message(
        0,
        mavlink2.MAV_BATTERY_FUNCTION_ALL,
        mavlink2.MAV_BATTERY_TYPE_LION,
        32767,
        cells + [NONE] * (10 - len(cells)),
        centiamps,
        -1,
        -1,
        -1,
        voltages_ext=ext or [0, 0, 0, 0],
    )
    mav = mavlink2.MAVLink(None)
    return mav.decode(bytearray(msg.pack(mav)))


def test_the_pack_is_the_sum_of_the_cells_measured() -> None:
    assert pack_volts([24_100] + [NONE] * 9) == 24.1, "the whole pack in cell 0"
    assert pack_volts([4_000] * 6 + [NONE] * 4) == 24.0, "six cells measured one by one"
    assert pack_volts([65_534, 4_466] + [NONE] * 8) == 70.0, "a pack above 65.534 V"
    assert pack_volts([4_000] * 10, [4_000, 4_000, 0, 0]) == 48.0, "cells 11 and 12"
    assert math.isnan(pack_volts([NONE] * 10))


def test_battery_status_over_the_wire() -> None:
    assert battery_report(_battery([3_700] * 7)) == (25.9, 2.5)
    volts, amps = battery_report(_battery([23_000], centiamps=-1))
    assert volts == 23.0 and math.isnan(amps), "current not measured"
