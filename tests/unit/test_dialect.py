"""The project's MAVLink dialect: what it puts on the wire, how it is built, and who uses it.

The wire figures below are the MAVLink standard's, as its generated C headers print them
(``MAVLINK_MSG_ID_<NAME>_CRC``, ``_LEN`` and the field offsets of ``MAVLINK_MESSAGE_INFO_<NAME>``
for the current common.xml), independent of pymavlink and of the generator that built ours.
Every message pymavlink 2.4.50 itself ships must come out of the build unchanged.
"""

from __future__ import annotations

import ast
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as pymavlink_common

from autopilot.mavlink.dialect import NAME, build, definitions_dir
from autopilot.mavlink.dialect import delphin as mavlink2
from tests.support import ROOT


@dataclass(frozen=True)
class Field:
    name: str
    code: str
    """struct code of one element."""
    count: int
    offset: int


@dataclass(frozen=True)
class Standard:
    msg_id: int
    crc_extra: int
    length: int
    """Payload bytes with every field, extensions included."""
    fields: tuple[Field, ...]


STANDARD = {
    "ESC_STATUS": Standard(
        291,
        10,
        57,
        (
            Field("index", "B", 1, 56),
            Field("time_usec", "Q", 1, 0),
            Field("rpm", "i", 4, 8),
            Field("voltage", "f", 4, 24),
            Field("current", "f", 4, 40),
        ),
    ),
    "MISSION_ACK": Standard(
        47,
        153,
        8,
        (
            Field("target_system", "B", 1, 0),
            Field("target_component", "B", 1, 1),
            Field("type", "B", 1, 2),
            Field("mission_type", "B", 1, 3),
            Field("opaque_id", "I", 1, 4),
        ),
    ),
    "MISSION_COUNT": Standard(
        44,
        221,
        9,
        (
            Field("target_system", "B", 1, 2),
            Field("target_component", "B", 1, 3),
            Field("count", "H", 1, 0),
            Field("mission_type", "B", 1, 4),
            Field("opaque_id", "I", 1, 5),
        ),
    ),
    "CURRENT_MODE": Standard(
        436,
        193,
        9,
        (
            Field("custom_mode", "I", 1, 0),
            Field("intended_custom_mode", "I", 1, 4),
            Field("standard_mode", "B", 1, 8),
        ),
    ),
    "MISSION_CURRENT": Standard(
        42,
        28,
        18,
        (
            Field("seq", "H", 1, 0),
            Field("total", "H", 1, 2),
            Field("mission_state", "B", 1, 4),
            Field("mission_mode", "B", 1, 5),
            Field("mission_id", "I", 1, 6),
            Field("fence_id", "I", 1, 10),
            Field("rally_points_id", "I", 1, 14),
        ),
    ),
}
"""What the project adds to pymavlink's common set, as the MAVLink standard defines it."""

BOARD_HEALTH = {
    "SYS_STATUS": Standard(
        1,
        124,
        43,
        (
            Field("onboard_control_sensors_present", "I", 1, 0),
            Field("onboard_control_sensors_enabled", "I", 1, 4),
            Field("onboard_control_sensors_health", "I", 1, 8),
            Field("load", "H", 1, 12),
            Field("voltage_battery", "H", 1, 14),
            Field("current_battery", "h", 1, 16),
            Field("drop_rate_comm", "H", 1, 18),
            Field("errors_comm", "H", 1, 20),
            Field("errors_count1", "H", 1, 22),
            Field("errors_count2", "H", 1, 24),
            Field("errors_count3", "H", 1, 26),
            Field("errors_count4", "H", 1, 28),
            Field("battery_remaining", "b", 1, 30),
            Field("onboard_control_sensors_present_extended", "I", 1, 31),
            Field("onboard_control_sensors_enabled_extended", "I", 1, 35),
            Field("onboard_control_sensors_health_extended", "I", 1, 39),
        ),
    ),
    "BATTERY_STATUS": Standard(
        147,
        154,
        54,
        (
            Field("current_consumed", "i", 1, 0),
            Field("energy_consumed", "i", 1, 4),
            Field("temperature", "h", 1, 8),
            Field("voltages", "H", 10, 10),
            Field("current_battery", "h", 1, 30),
            Field("id", "B", 1, 32),
            Field("battery_function", "B", 1, 33),
            Field("type", "B", 1, 34),
            Field("battery_remaining", "b", 1, 35),
            Field("time_remaining", "i", 1, 36),
            Field("charge_state", "B", 1, 40),
            Field("voltages_ext", "H", 4, 41),
            Field("mode", "B", 1, 49),
            Field("fault_bitmask", "I", 1, 50),
        ),
    ),
    "SCALED_PRESSURE": Standard(
        29,
        115,
        16,
        (
            Field("time_boot_ms", "I", 1, 0),
            Field("press_abs", "f", 1, 4),
            Field("press_diff", "f", 1, 8),
            Field("temperature", "h", 1, 12),
            Field("temperature_press_diff", "h", 1, 14),
        ),
    ),
}
"""The common messages a board reports its health in (docs/board.md): SYS_STATUS with the
extended sensor bits the leak detector is reported in, BATTERY_STATUS, SCALED_PRESSURE."""
LEAK_BITS = {"MAV_SYS_STATUS_SENSOR_LEAK": 0x02, "MAV_SYS_STATUS_EXTENSION_USED": 0x80000000}
"""The standard's values of the bits docs/board.md's leak detector is reported with."""

EXTENDED = {"MISSION_ACK", "MISSION_COUNT", "MISSION_CURRENT"}
ADDED = {"ESC_STATUS", "AVAILABLE_MODES", "CURRENT_MODE"}
ADDED_ENUMS = {"MAV_MODE_PROPERTY"}
HEADER_LEN = 10
SYSID, COMPID = 1, 1


def distinct_value(field: Field, index: int) -> object:
    """A value of the field's type that no other field has, with no zero byte on the wire."""
    values: list[object] = []
    for k in range(field.count):
        byte = 7 * index + k + 3
        if field.code == "f":
            values.append(byte + 0.25)
        else:
            values.append(int.from_bytes(bytes([byte]) * struct.calcsize(field.code), "little"))
    return values if field.count > 1 else values[0]


def payload_of(frame: bytes) -> bytes:
    return frame[HEADER_LEN : HEADER_LEN + frame[1]]


@pytest.mark.parametrize("name", sorted({*STANDARD, *BOARD_HEALTH}))
def test_crc_extra_length_and_every_offset_are_the_standards(name: str) -> None:
    spec = STANDARD.get(name) or BOARD_HEALTH[name]
    cls = mavlink2.mavlink_map[spec.msg_id]
    assert (cls.msgname, cls.crc_extra, cls.unpacker.size) == (name, spec.crc_extra, spec.length)
    assert sorted(cls.fieldnames) == sorted(f.name for f in spec.fields)
    values = {f.name: distinct_value(f, i) for i, f in enumerate(spec.fields)}
    frame = cls(**values).pack(mavlink2.MAVLink(None, srcSystem=SYSID, srcComponent=COMPID))
    payload = payload_of(frame)
    assert len(payload) == spec.length, "no zero byte at the end for MAVLink 2 to drop"
    for f in spec.fields:
        got = struct.unpack_from(f"<{f.count}{f.code}", payload, f.offset)
        assert list(got) == (values[f.name] if f.count > 1 else [values[f.name]]), f.name
    (decoded,) = mavlink2.MAVLink(None).parse_buffer(frame)
    assert {k: getattr(decoded, k) for k in values} == values


def test_the_leak_detectors_bits_are_the_standards() -> None:
    assert {name: getattr(mavlink2, name) for name in LEAK_BITS} == LEAK_BITS


def test_every_message_pymavlink_ships_comes_out_unchanged() -> None:
    ours, theirs = mavlink2.mavlink_map, pymavlink_common.mavlink_map
    assert {ours[i].msgname for i in set(ours) - set(theirs)} == ADDED
    for msg_id, cls in theirs.items():
        mine = ours[msg_id]
        assert (mine.msgname, mine.crc_extra) == (cls.msgname, cls.crc_extra)
        n = len(cls.ordered_fieldnames)
        assert mine.ordered_fieldnames[:n] == cls.ordered_fieldnames, cls.msgname
        assert mine.unpacker.format.startswith(cls.unpacker.format), cls.msgname
        if cls.msgname not in EXTENDED:
            assert mine.unpacker.format == cls.unpacker.format, cls.msgname
    assert mavlink2.enums.keys() - pymavlink_common.enums.keys() == ADDED_ENUMS


@pytest.mark.parametrize("name", sorted(EXTENDED))
def test_extension_fields_keep_the_wire_compatible_both_ways(name: str) -> None:
    """Same CRC extra: a peer on pymavlink's common reads ours, and we read theirs as zeros."""
    spec = STANDARD[name]
    base = pymavlink_common.mavlink_map[spec.msg_id]
    values = {f.name: distinct_value(f, i) for i, f in enumerate(spec.fields)}
    ours = mavlink2.mavlink_map[spec.msg_id](**values)
    (theirs,) = pymavlink_common.MAVLink(None).parse_buffer(ours.pack(mavlink2.MAVLink(None)))
    assert {k: getattr(theirs, k) for k in base.fieldnames} == {
        k: values[k] for k in base.fieldnames
    }
    old = base(**{k: values[k] for k in base.fieldnames})
    (read,) = mavlink2.MAVLink(None).parse_buffer(old.pack(pymavlink_common.MAVLink(None)))
    for extra in set(values) - set(base.fieldnames):
        assert getattr(read, extra) == 0


def test_the_generated_dialect_in_use_is_what_the_build_makes_now(tmp_path: Path) -> None:
    fresh = build.generate(tmp_path, byte_compile=False)
    in_use = Path(mavlink2.__file__)
    assert in_use.read_bytes() == fresh.read_bytes(), (
        f"{in_use} is stale: run `make dialect` (or reinstall)"
    )
    generated = tmp_path / build.DEFINITIONS_DIR / "v1.0"
    names = sorted(p.name for p in generated.iterdir())
    shipped = build.included(build.pymavlink_definitions())
    assert names == sorted([*shipped, f"{NAME}.xml"]) and "minimal.xml" in shipped
    for name in names:
        assert (definitions_dir() / "v1.0" / name).read_bytes() == (generated / name).read_bytes()


# --- the transform ---------------------------------------------------------------------------

COMMON = """<mavlink><messages>
    <message id="1" name="PLAIN">
      <description>No extensions.</description>
      <field type="uint8_t" name="a">A</field>
    </message>
    <message id="2" name="EXTENDED">
      <description>Extensions.</description>
      <field type="uint8_t" name="a">A</field>
      <extensions/>
      <field type="uint8_t" name="b">B</field>
    </message>
</messages></mavlink>
"""


def extensions(message: str, ident: int, *fields: tuple[str, str]) -> str:
    lines = "".join(f'<field type="{t}" name="{n}">{n}</field>' for n, t in fields)
    message = f'<message id="{ident}" name="{message}">{lines}</message>'
    return f"<mavlink><messages>{message}</messages></mavlink>"


def field_names(common: str, message: str) -> list[str | None]:
    root = build.ET.fromstring(common)
    (found,) = [m for m in root.iter("message") if m.get("name") == message]
    return [child.get("name") if child.tag == "field" else child.tag for child in found][1:]


def test_fields_are_appended_as_extensions_and_nothing_else_changes() -> None:
    out = build.extend_common(COMMON, extensions("EXTENDED", 2, ("c", "uint32_t")))
    assert field_names(out, "EXTENDED") == ["a", "extensions", "b", "c"]
    assert out.replace('\n      <field type="uint32_t" name="c">c</field>', "") == COMMON
    out = build.extend_common(COMMON, extensions("PLAIN", 1, ("c", "uint32_t")))
    assert field_names(out, "PLAIN") == ["a", "extensions", "c"]


def test_a_field_already_there_with_the_same_type_is_left_alone() -> None:
    assert build.extend_common(COMMON, extensions("EXTENDED", 2, ("b", "uint8_t"))) == COMMON
    added = build.extend_common(COMMON, extensions("EXTENDED", 2, ("b", "uint8_t"), ("c", "float")))
    assert field_names(added, "EXTENDED") == ["a", "extensions", "b", "c"]


@pytest.mark.parametrize(
    ("addition", "words"),
    [
        (extensions("EXTENDED", 2, ("b", "uint16_t")), "is uint8_t, not uint16_t"),
        (extensions("MISSING", 3, ("c", "uint8_t")), "no message 3 MISSING"),
        (extensions("EXTENDED", 1, ("c", "uint8_t")), "no message 1 EXTENDED"),
        (extensions("EXTENDED", 2, ("c", "uint8_t"), ("b", "uint8_t")), "not in that order"),
        (extensions("EXTENDED", 2, ("a", "uint8_t"), ("c", "uint8_t")), "not in that order"),
    ],
)
def test_what_cannot_be_appended_stops_the_build(addition: str, words: str) -> None:
    with pytest.raises(build.DialectError, match=words):
        build.extend_common(COMMON, addition)


def test_pymavlinks_common_extended_twice_is_extended_once() -> None:
    """A pymavlink whose common.xml has caught up with these fields builds the same dialect."""
    common = (build.pymavlink_definitions() / "common.xml").read_text(encoding="utf-8")
    once = build.extend_common(common, build.EXTENSIONS_XML.read_text(encoding="utf-8"))
    assert once != common
    assert build.extend_common(once, build.EXTENSIONS_XML.read_text(encoding="utf-8")) == once


def test_a_message_pymavlink_already_defines_stops_the_build() -> None:
    dialect = build.DIALECT_XML.read_text(encoding="utf-8")
    build.check_new_messages(dialect, [COMMON])
    clash = COMMON.replace('id="1" name="PLAIN"', 'id="291" name="PLAIN"')
    with pytest.raises(build.DialectError, match="already defines message 291"):
        build.check_new_messages(dialect, [clash])


# --- one dialect -----------------------------------------------------------------------------


SOURCES = ("autopilot", "sitl", "autopilot_tools", "tests")


def imports(path: Path) -> Iterator[tuple[int, str]]:
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module:
            yield node.lineno, node.module
        elif isinstance(node, ast.Import):
            yield from ((node.lineno, alias.name) for alias in node.names)


def test_nothing_but_this_test_imports_pymavlinks_own_dialects() -> None:
    paths = [p for top in SOURCES for p in sorted((ROOT / top).rglob("*.py"))]
    offenders = [
        f"{path.relative_to(ROOT)}:{line} {module}"
        for path in paths
        if path != Path(__file__) and path.name != f"{NAME}.py"
        for line, module in imports(path)
        if module.startswith("pymavlink.dialects")
    ]
    assert len(paths) > 100
    assert offenders == []


def test_available_modes_is_the_standards() -> None:
    """AVAILABLE_MODES (its name a char[35], which the layout test above does not encode)."""
    cls = mavlink2.mavlink_map[435]
    assert (cls.msgname, cls.crc_extra, cls.unpacker.size) == ("AVAILABLE_MODES", 134, 46)
    sent = cls(4, 2, mavlink2.MAV_STANDARD_MODE_ALTITUDE_HOLD, 2, 0, b"DEPTH_HOLD")
    (got,) = mavlink2.MAVLink(None).parse_buffer(sent.pack(mavlink2.MAVLink(None)))
    assert (got.number_modes, got.mode_index, got.custom_mode, got.mode_name) == (
        4,
        2,
        2,
        "DEPTH_HOLD",
    )
