"""MAVLink messages this project needs that the installed pymavlink's common dialect lacks.

pymavlink 2.4.50 ships a common.xml without ESC_STATUS (id 291), which the MAVLink standard
defines in common.xml and which the board uses for thruster speeds. The class below follows
that definition field for field, in pymavlink's generated-code conventions, and registers it
so that pymavlink's parser decodes it. tests/test_dialect.py checks its CRC extra against
pymavlink's own generator run on the standard's XML definition.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

MAVLINK_MSG_ID_ESC_STATUS = 291

ESC_STATUS_XML = """<?xml version="1.0"?>
<mavlink><version>3</version><dialect>0</dialect><messages>
<message id="291" name="ESC_STATUS">
  <description>ESC information for higher rate streaming.</description>
  <field type="uint8_t" name="index">Index of the first ESC in this message.</field>
  <field type="uint64_t" name="time_usec" units="us">Timestamp.</field>
  <field type="int32_t[4]" name="rpm" units="rpm">Reported motor RPM from each ESC.</field>
  <field type="float[4]" name="voltage" units="V">Voltage measured from each ESC.</field>
  <field type="float[4]" name="current" units="A">Current measured from each ESC.</field>
</message>
</messages></mavlink>
"""
"""The standard's definition, used by the test that recomputes the CRC extra."""


class MAVLink_esc_status_message(mavlink2.MAVLink_message):  # type: ignore[misc]  # noqa: N801
    """ESC_STATUS (291): rpm, voltage and current of up to four ESCs from ``index``."""

    id = MAVLINK_MSG_ID_ESC_STATUS
    msgname = "ESC_STATUS"
    fieldnames = ["index", "time_usec", "rpm", "voltage", "current"]
    ordered_fieldnames = ["time_usec", "rpm", "voltage", "current", "index"]
    fieldtypes = ["uint8_t", "uint64_t", "int32_t", "float", "float"]
    fielddisplays_by_name: dict[str, str] = {}
    fieldenums_by_name: dict[str, str] = {}
    fieldunits_by_name: dict[str, str] = {
        "time_usec": "us",
        "rpm": "rpm",
        "voltage": "V",
        "current": "A",
    }
    native_format = bytearray(b"<QiffB")
    orders = [4, 0, 1, 2, 3]
    lengths = [1, 4, 4, 4, 1]
    array_lengths = [0, 4, 4, 4, 0]
    crc_extra = 10
    unpacker = struct.Struct("<Q4i4f4fB")
    instance_field = None
    instance_offset = -1

    def __init__(
        self,
        index: int,
        time_usec: int,
        rpm: Sequence[int],
        voltage: Sequence[float],
        current: Sequence[float],
    ) -> None:
        mavlink2.MAVLink_message.__init__(self, self.id, self.msgname)
        self._fieldnames = self.fieldnames
        self._instance_field = self.instance_field
        self._instance_offset = self.instance_offset
        self.index = index
        self.time_usec = time_usec
        self.rpm = rpm
        self.voltage = voltage
        self.current = current

    def pack(self, mav: Any, force_mavlink1: bool = False) -> bytes:
        payload = self.unpacker.pack(
            self.time_usec, *self.rpm, *self.voltage, *self.current, self.index
        )
        packed: bytes = self._pack(mav, self.crc_extra, payload, force_mavlink1=force_mavlink1)
        return packed


mavlink2.mavlink_map.setdefault(MAVLINK_MSG_ID_ESC_STATUS, MAVLink_esc_status_message)
