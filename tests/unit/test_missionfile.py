"""Mission files: YAML, QGC WPL 110 and .plan read to what a GCS sends, and written back exactly."""

from __future__ import annotations

import json
import math
import re
from dataclasses import replace
from pathlib import Path

import pytest
from pymavlink import mavutil, mavwp

from autopilot.errors import MissionError
from autopilot.mavlink import mission_items as m
from autopilot.mavlink.mission_items import MissionItem, as_transmitted, setpoints
from autopilot_tools.ground.missionfile import load_mission
from autopilot_tools.ground.missionfile.checks import MissionFileError, without_home
from autopilot_tools.ground.missionfile.plan import dump_plan, parse_plan, write_plan
from autopilot_tools.ground.missionfile.wpl import dump_waypoints, parse_waypoints, write_waypoints
from autopilot_tools.ground.missionfile.yamlfile import (
    dump_yaml_mission,
    load_yaml_mission,
    parse_yaml_mission,
    write_yaml_mission,
)
from tests.support import ROOT
from tests.support.missions import same_items

MISSIONS = ROOT / "configs" / "missions"
TANK_TEST_DEPTHS_M = (1.0, 3.0, 2.0)
TANK_TEST_HOLD_S = 60.0
TANK_TEST_BAND_M = m.float32(0.2)
MAV_CMD_DO_CHANGE_SPEED = 178  # a command without a location: x/y are not scaled
MAV_CMD_NAV_LOITER_TIME = 19  # a command this vehicle does not fly

HOME = MissionItem(0, m.MAV_FRAME_GLOBAL, 16, 1, 1, 0.0, 0.0, 0.0, 0.0, 0, 0, 0.0)


def item(seq: int, **change: float) -> MissionItem:
    base = MissionItem(seq, 3, 16, 0, 1, 60.0, 0.2, 0.0, 0.0, 0, 0, -1.5)
    return as_transmitted(replace(base, **change))


MIXED = (
    as_transmitted(replace(HOME, x=509_345_678, y=-14_123_456, z=584.09)),
    item(1, x=509_345_679, y=-14_123_457, param4=math.nan),
    item(2, frame=6, x=-1, y=1, param3=0.1234567, z=-3.75),
    item(3, command=MAV_CMD_DO_CHANGE_SPEED, frame=2, x=5, y=-7, autocontinue=0),
    item(4, x=2**31 - 1, y=-(2**31), current=1),
)


# --- the shipped tank test ------------------------------------------------------------------


def flown(items: tuple[MissionItem, ...]) -> list[tuple[float, float, float]]:
    return [(sp.depth_m, sp.hold_s, sp.band_m) for sp in setpoints(items)]


def test_the_shipped_tank_test_flies_the_same_setpoints_in_every_format() -> None:
    expected = [(d, TANK_TEST_HOLD_S, TANK_TEST_BAND_M) for d in TANK_TEST_DEPTHS_M]
    for name in ("tank_test.yaml", "tank_test.waypoints", "tank_test.plan"):
        assert flown(load_mission(MISSIONS / name)) == expected, name


def test_the_shipped_waypoints_file_is_what_mavproxy_and_mission_planner_save() -> None:
    items = load_mission(MISSIONS / "tank_test.waypoints")
    assert (MISSIONS / "tank_test.waypoints").read_text().splitlines()[0] == "QGC WPL 110"
    assert items[0] == HOME
    for seq, depth_m in enumerate(TANK_TEST_DEPTHS_M, start=1):
        sp = items[seq]
        assert (sp.seq, sp.frame, sp.command) == (seq, m.MAV_FRAME_GLOBAL_RELATIVE_ALT, 16)
        assert (sp.param1, sp.param2, sp.z) == (TANK_TEST_HOLD_S, TANK_TEST_BAND_M, -depth_m)
    assert len(items) == 1 + len(TANK_TEST_DEPTHS_M)


def test_the_shipped_plan_is_what_qgc_sends_to_this_vehicle() -> None:
    """QGC drops the planned home for a non-ArduPilot vehicle and marks the first item current."""
    wpl = load_mission(MISSIONS / "tank_test.waypoints")
    plan = load_mission(MISSIONS / "tank_test.plan")
    _, without = without_home(wpl)
    assert plan == tuple(replace(x, current=1 if x.seq == 0 else 0) for x in without)


def test_the_shipped_yaml_is_unchanged_by_load_yaml_mission() -> None:
    assert load_yaml_mission(MISSIONS / "tank_test.yaml") == load_mission(
        MISSIONS / "tank_test.yaml"
    )


# --- round trips ----------------------------------------------------------------------------


def test_waypoints_round_trip_exactly(tmp_path: Path) -> None:
    path = tmp_path / "mixed.waypoints"
    write_waypoints(path, MIXED)
    assert same_items(load_mission(path), MIXED)
    assert path.read_text().count("\t") == 11 * len(MIXED)


def test_mavproxy_wp_load_reads_a_written_file_back_identically(tmp_path: Path) -> None:
    """pymavlink's MAVWPLoader is what MAVProxy's ``wp load`` uses; the int conversion below
    is MAVProxy's wp_to_mission_item_int, and the float32 rounding is the wire's."""
    path = tmp_path / "mixed.waypoints"
    write_waypoints(path, MIXED)
    loader = mavwp.MAVWPLoader()
    loader.load(str(path))
    sent = []
    for wp in loader.wpoints:
        cmd = mavutil.mavlink.enums["MAV_CMD"].get(wp.command)
        location = cmd is not None and getattr(cmd, "has_location", True)
        scale = 1.0e7 if location else 1.0
        sent.append(
            as_transmitted(
                MissionItem(
                    wp.seq,
                    wp.frame,
                    wp.command,
                    wp.current,
                    wp.autocontinue,
                    wp.param1,
                    wp.param2,
                    wp.param3,
                    wp.param4,
                    int(wp.x * scale),
                    int(wp.y * scale),
                    wp.z,
                )
            )
        )
    assert same_items(tuple(sent), MIXED)


def sp(seq: int, **change: float) -> MissionItem:
    """A flown item as YAML and QGC number them: item 0 alone current."""
    return item(seq, **{"current": 1 if seq == 0 else 0, **change})


PLANNABLE = (
    sp(0, x=509_345_679, y=-14_123_457, param4=math.nan),
    item(1, x=-1, y=1, param3=0.1234567, z=-3.75),
    item(2, command=MAV_CMD_DO_CHANGE_SPEED, frame=2, x=5, y=-7, autocontinue=0),
    item(3, x=2**31 - 1, y=-(2**31)),
)
"""What a .plan carries: no home, frame 3 (and 2), item 0 alone current."""


def test_plan_round_trips_exactly(tmp_path: Path) -> None:
    path = tmp_path / "mixed.plan"
    write_plan(path, PLANNABLE)
    plan = json.loads(path.read_text())
    assert plan["mission"]["plannedHomePosition"] == [0.0, 0.0, 0.0]
    assert same_items(load_mission(path), PLANNABLE)
    assert plan["mission"]["items"][0]["params"][3] is None  # NaN is null, as QGC writes it


def test_plan_written_from_items_without_home_reads_back_identically(tmp_path: Path) -> None:
    items = load_mission(MISSIONS / "tank_test.plan")
    path = tmp_path / "again.plan"
    write_plan(path, items)
    assert load_mission(path) == items


def test_yaml_round_trips_what_the_other_formats_carry(tmp_path: Path) -> None:
    items = load_mission(MISSIONS / "tank_test.yaml")
    path = tmp_path / "again.yaml"
    write_yaml_mission(path, items)
    assert load_mission(path) == items
    assert dump_yaml_mission(items) == "setpoints:\n" + "".join(
        f"  - {{depth_m: {d}, hold_s: 60.0, band_m: 0.2}}\n" for d in TANK_TEST_DEPTHS_M
    )
    home = as_transmitted(replace(HOME, x=509_345_678, y=-14_123_456, z=584.09))
    rich = (
        home,
        sp(1, x=509_345_679, y=-14_123_457, param4=math.nan, param2=0.0),
        sp(2, frame=m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, param4=90.0, x=-1, y=1),
    )
    text = dump_yaml_mission(rich)
    assert text.startswith("home: {lat_deg: 50.93456785, lon_deg: -1.41234565, alt_m: 584.09}")
    assert "yaw_deg: null" in text and "frame: 6" in text and "band_m: 0.0" in text
    path.write_text(text)
    assert same_items(load_mission(path), rich)


@pytest.mark.parametrize(
    ("items", "dump", "words"),
    [
        ((sp(0, param3=5.0),), dump_yaml_mission, "item 0: param3 5.0 (the pass radius"),
        ((sp(0, autocontinue=0),), dump_yaml_mission, "item 0: autocontinue 0"),
        ((sp(0), sp(1, current=1)), dump_yaml_mission, "item 1 is marked current"),
        ((sp(0, frame=10),), dump_yaml_mission, "frame 10 (GLOBAL_TERRAIN_ALT) cannot"),
        ((sp(0, command=MAV_CMD_NAV_LOITER_TIME),), dump_yaml_mission, "command 19"),
        ((sp(0, command=MAV_CMD_DO_CHANGE_SPEED),), dump_yaml_mission, "not followed by a set"),
        ((sp(0, z=0.5),), dump_yaml_mission, "item 0: depth_m: must be at least 0.0"),
        ((sp(0, frame=6),), dump_plan, "item 0: frame 6 (GLOBAL_RELATIVE_ALT_INT) cannot"),
        ((sp(0, current=0), sp(1)), dump_plan, "item 0 is not marked current"),
        (MIXED, dump_plan, "item 0 is a home position (50.93456785, -1.41234565, 584.09 m)"),
        ((), dump_yaml_mission, "empty"),
    ],
)
def test_a_writer_refuses_naming_the_one_thing_its_format_cannot_carry(
    items: tuple[MissionItem, ...], dump: object, words: str
) -> None:
    with pytest.raises(MissionError) as caught:
        dump(items)  # type: ignore[operator]
    assert words in str(caught.value)


def test_the_placeholder_home_is_line_0_of_a_waypoint_file_and_no_item_elsewhere() -> None:
    """QGC and Mission Planner take line 0 of a .waypoints as the home, whatever it holds: a
    mission without home gets MAVProxy's placeholder there, which YAML and .plan leave out."""
    plan = load_mission(MISSIONS / "tank_test.plan")
    text = dump_waypoints(plan)
    assert text == (MISSIONS / "tank_test.waypoints").read_text()
    with_home = parse_waypoints(text)
    assert dump_plan(with_home) == dump_plan(plan)
    assert dump_yaml_mission(with_home) == dump_yaml_mission(plan)
    assert load_mission(MISSIONS / "tank_test.yaml") == parse_yaml_mission(dump_yaml_mission(plan))


def test_writers_refuse_items_that_do_not_count_from_zero() -> None:
    with pytest.raises(MissionError, match="seq"):
        dump_waypoints((item(1),))
    with pytest.raises(MissionError, match="seq"):
        dump_plan((item(1),))
    with pytest.raises(MissionError, match="home"):
        dump_plan((HOME, replace(item(0), frame=m.MAV_FRAME_GLOBAL)))


# --- reading what the tools write -----------------------------------------------------------


def test_waypoints_accept_mavproxy_comments_blank_lines_crlf_and_a_bom(tmp_path: Path) -> None:
    text = (
        "\ufeffQGC WPL 110\r\n"
        "0\t1\t0\t16\t0.000000\t0.000000\t0.000000\t0.000000\t-35.363262\t149.165237\t584.090027\t1\r\n"
        "# a comment MAVProxy keeps\r\n"
        "\r\n"
        "1 0 3 16 60 0.2 0 0 0 0 -1 1\r\n"
    )
    path = tmp_path / "mp.txt"
    path.write_bytes(text.encode("utf-8"))
    items = load_mission(path)
    assert [x.seq for x in items] == [0, 1]
    assert (items[0].x, items[0].y) == (int(-35.363262 * 1e7), int(149.165237 * 1e7))
    assert items[0].z == m.float32(584.090027)
    assert items[1].z == -1.0


def test_mission_planner_home_with_command_zero_is_a_waypoint_as_mavproxy_sends_it() -> None:
    items = parse_waypoints("QGC WPL 110\n0\t1\t0\t0\t0\t0\t0\t0\t1.0\t2.0\t0\t1\n")
    assert items[0].command == m.MAV_CMD_NAV_WAYPOINT
    assert (items[0].x, items[0].y) == (10_000_000, 20_000_000)


def test_a_human_written_coordinate_is_truncated_as_the_ground_stations_do() -> None:
    items = parse_waypoints("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t50.9345678\t-1.5\t0\t1\n")
    assert items[0].x == int(50.9345678 * 1e7)
    assert items[0].y == -15_000_000


def test_format_is_recognised_by_content_not_by_name(tmp_path: Path) -> None:
    for source, name in (("tank_test.waypoints", "a.yaml"), ("tank_test.plan", "b.txt")):
        path = tmp_path / name
        path.write_text((MISSIONS / source).read_text())
        assert load_mission(path) == load_mission(MISSIONS / source)


# --- malformed files name the line or the field ---------------------------------------------

GOOD_LINE = "1\t0\t3\t16\t60\t0.2\t0\t0\t0\t0\t-1\t1"
HOME_LINE = "0\t1\t0\t16\t0\t0\t0\t0\t0\t0\t0\t1"


@pytest.mark.parametrize(
    ("text", "line", "words"),
    [
        ("", 1, "header"),
        ("QGC WPL 120\n" + HOME_LINE, 1, "header"),
        ("QGC WPL 110\n" + HOME_LINE + "\n1\t0\t3\t16\t60\t0.2\t0\t0\t0\t0\t-1", 3, "12"),
        ("QGC WPL 110\n" + HOME_LINE + "\n" + GOOD_LINE.replace("\t16\t", "\tx\t"), 3, "command"),
        ("QGC WPL 110\n" + HOME_LINE + "\n" + GOOD_LINE.replace("\t3\t", "\t3.0\t"), 3, "frame"),
        (
            "QGC WPL 110\n" + HOME_LINE + "\n" + GOOD_LINE.replace("\t60\t", "\tsixty\t"),
            3,
            "param1",
        ),
        ("QGC WPL 110\n" + HOME_LINE + "\n" + GOOD_LINE.replace("1\t", "2\t", 1), 3, "seq is 2"),
        (
            "QGC WPL 110\n" + HOME_LINE + "\n" + GOOD_LINE.replace("\t0\t0\t-1", "\tnan\t0\t-1"),
            3,
            "x",
        ),
        ("QGC WPL 110\n" + HOME_LINE + "\n" + GOOD_LINE.replace("\t0\t-1", "\t300\t-1"), 3, "y"),
        ("QGC WPL 110\n\n" + HOME_LINE.replace("\t1\t0\t16", "\t256\t0\t16"), 3, "current"),
    ],
)
def test_malformed_waypoints_name_the_line(
    text: str, line: int, words: str, tmp_path: Path
) -> None:
    path = tmp_path / "bad.waypoints"
    path.write_text(text)
    with pytest.raises(MissionFileError) as caught:
        load_waypoints_any(path)
    assert caught.value.line == line
    assert caught.value.file == str(path)
    assert words in caught.value.reason
    assert f"{path}:{line}:" in str(caught.value)


def load_waypoints_any(path: Path) -> tuple[MissionItem, ...]:
    """Through load_mission when the content says WPL, otherwise straight to the WPL reader."""
    if path.read_text().startswith("QGC WPL"):
        return load_mission(path)
    return parse_waypoints(path.read_text(), str(path))


def plan_text(**change: object) -> str:
    plan = json.loads((MISSIONS / "tank_test.plan").read_text())
    for dotted, value in change.items():
        *parents, last = dotted.split("__")
        node = plan
        for key in parents:
            node = node[int(key)] if key.isdigit() else node[key]
        if value is DELETE:
            del node[last]
        elif last.isdigit():
            node[int(last)] = value
        else:
            node[last] = value
    return json.dumps(plan, indent=4)


DELETE = object()


@pytest.mark.parametrize(
    ("change", "field", "words"),
    [
        ({"fileType": "Mission"}, "fileType", "Plan"),
        ({"version": 2}, "version", "1..1"),
        ({"mission__items": DELETE}, "mission.items", "missing"),
        ({"mission__version": 1}, "mission.version", "2..2"),
        ({"mission__plannedHomePosition": [0, 0]}, "mission.plannedHomePosition", "latitude"),
        ({"mission__items__1__params": [60, 0.2, 0, 0, 0, 0]}, "mission.items[1].params", "7"),
        ({"mission__items__1__params__6": "deep"}, "mission.items[1].params[6]", "number"),
        ({"mission__items__2__type": "ComplexItem"}, "mission.items[2].type", "SimpleItem"),
        ({"mission__items__0__command": -1}, "mission.items[0].command", "0..65535"),
        ({"mission__items__0__autoContinue": 1}, "mission.items[0].autoContinue", "true"),
        ({"mission__items__1__AltitudeMode": 2}, "mission.items[1].frame", "AltitudeMode 2"),
        ({"mission__items__1__AltitudeMode": 3}, "mission.items[1].AltitudeMode", "terrain"),
        ({"mission__items__1__Altitude": -5.0}, "mission.items[1].Altitude", "params[6]"),
        ({"mission__items__1__params__4": None}, "mission.items[1].params[4]", "int32"),
        ({"geoFence__polygons": [{"polygon": [[0, 0]]}]}, "geoFence.polygons", "no geoFence"),
        ({"rallyPoints__points": [[0, 0, 10]]}, "rallyPoints.points", "no rallyPoints"),
    ],
)
def test_malformed_plans_name_the_field(change: dict[str, object], field: str, words: str) -> None:
    with pytest.raises(MissionFileError) as caught:
        parse_plan(plan_text(**change), "x.plan")
    assert caught.value.field == field
    assert words in caught.value.reason
    assert str(caught.value).startswith(f"x.plan: {field}: ")


def test_a_plan_whose_first_item_is_amsl_is_refused_as_it_would_become_home() -> None:
    text = plan_text(mission__items__0__frame=0, mission__items__0__AltitudeMode=2)
    with pytest.raises(MissionFileError, match="home"):
        parse_plan(text, "x.plan")


@pytest.mark.parametrize(
    ("text", "line", "words"),
    [
        ('{\n  "fileType": "Plan",\n  oops\n}', 3, "not valid JSON"),
        ('{"fileType": "Plan", "fileType": "Plan"}', None, "duplicate"),
        ('{"fileType": NaN}', None, "null"),
        ("[1, 2]", None, "object"),
    ],
)
def test_invalid_json_names_the_line_or_the_problem(
    text: str, line: int | None, words: str
) -> None:
    with pytest.raises(MissionFileError) as caught:
        parse_plan(text, "x.plan")
    assert caught.value.line == line
    assert words in str(caught.value)


def test_malformed_yaml_names_the_line_and_key(tmp_path: Path) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(
        "setpoints:\n  - {depth_m: 1.0, hold_s: 60.0}\n  - {depth_m: -2.0, hold_s: 60}\n"
    )
    with pytest.raises(MissionFileError) as caught:
        load_mission(path)
    assert (caught.value.line, caught.value.field) == (3, "setpoints.1.depth_m")
    assert "at least 0.0" in caught.value.reason
    assert isinstance(caught.value, MissionError)


def test_an_unreadable_file_is_a_mission_file_error(tmp_path: Path) -> None:
    with pytest.raises(MissionFileError, match="cannot read"):
        load_mission(tmp_path / "missing.waypoints")
    binary = tmp_path / "binary.plan"
    binary.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(MissionFileError, match="UTF-8"):
        load_mission(binary)


# --- what a file must hold, and how big it may be ---------------------------------------


@pytest.mark.parametrize(
    ("name", "text", "words"),
    [
        ("header_only.waypoints", "QGC WPL 110\n", "no items"),
        ("home_only.waypoints", "QGC WPL 110\n" + HOME_LINE + "\n", "only a home position"),
        ("no_items.plan", plan_text(mission__items=[]), "no items"),
        ("no_setpoints.yaml", "setpoints: []\n", "must not be empty"),
    ],
)
def test_a_file_without_mission_items_is_refused_in_every_format(
    tmp_path: Path, name: str, text: str, words: str
) -> None:
    """Before, a header-only .waypoints read as 0 items and its upload wiped the stored
    mission, while YAML refused an empty list; now every format refuses, and says how to clear."""
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(MissionFileError) as caught:
        load_mission(path)
    assert words in caught.value.reason
    if not name.endswith(".yaml"):
        assert "autopilot-mission clear" in caught.value.reason


def test_the_writers_refuse_what_the_readers_would() -> None:
    for dump in (dump_waypoints, dump_plan, dump_yaml_mission):
        with pytest.raises(MissionError):
            dump(())
    with pytest.raises(MissionError):
        dump_waypoints((HOME,))


def test_more_items_than_the_vehicle_stores_are_refused_before_anything_is_sent(
    tmp_path: Path,
) -> None:
    """A 100 000-item .plan passed the file check and then crashed the tool with struct.error
    (MISSION_COUNT is 16 bits); the vehicle stores at most MAX_ITEMS."""
    plan = json.loads(plan_text())
    entry = plan["mission"]["items"][0]
    for count, words in ((m.MAX_ITEMS + 1, f"at most {m.MAX_ITEMS}"), (100_000, "larger than")):
        plan["mission"]["items"] = [dict(entry, doJumpId=i + 1) for i in range(count)]
        path = tmp_path / f"many-{count}.plan"
        path.write_text(json.dumps(plan))
        with pytest.raises(MissionFileError, match=words):
            load_mission(path)
    lines = [f"{i}\t0\t3\t16\t1\t0.2\t0\t0\t0\t0\t-1\t1" for i in range(m.MAX_ITEMS + 1)]
    path = tmp_path / "many.waypoints"
    path.write_text("QGC WPL 110\n" + "\n".join(lines) + "\n")
    with pytest.raises(MissionFileError) as caught:
        load_mission(path)
    assert caught.value.line == m.MAX_ITEMS + 2
    path = tmp_path / "many.yaml"
    path.write_text("setpoints:\n" + "  - {depth_m: 1.0, hold_s: 1.0}\n" * (m.MAX_ITEMS + 1))
    with pytest.raises(MissionFileError, match=f"at most {m.MAX_ITEMS}"):
        load_mission(path)
    assert len(load_mission(MISSIONS / "tank_test.plan")) == 3, "a normal file still reads"


@pytest.mark.parametrize("name", ["lost_header.waypoints", "lost_header.txt", "lost_header"])
def test_a_waypoint_file_without_its_header_is_recognised_as_one(tmp_path: Path, name: str) -> None:
    """Before, it was parsed as YAML and reported as 'not valid YAML'."""
    path = tmp_path / name
    path.write_text("\n".join((MISSIONS / "tank_test.waypoints").read_text().splitlines()[1:]))
    with pytest.raises(MissionFileError) as caught:
        load_mission(path)
    assert caught.value.line == 1
    assert "header line 'QGC WPL 110' is missing" in caught.value.reason
    assert "YAML" not in str(caught.value)


def test_a_broken_plan_is_reported_as_json_by_its_name(tmp_path: Path) -> None:
    path = tmp_path / "broken.plan"
    path.write_text('"fileType": "Plan"\n')
    with pytest.raises(MissionFileError, match="JSON"):
        load_mission(path)


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ('{"mission": ' + "[" * 10_000 + "]" * 10_000 + "}", "nested more than"),
        ('{"fileType": ' + "9" * 5000 + "}", "not valid JSON"),
        (plan_text(mission__items__0__command=10**400), "0..65535"),
        (plan_text(mission__items__0__params__0=10**400), "beyond the largest number"),
        (re.sub(r'"params": \[\s*[^,]+,', '"params": [1e999,', plan_text(), count=1), "beyond"),
    ],
)
def test_nesting_and_numbers_no_float_can_hold_are_refused(text: str, words: str) -> None:
    with pytest.raises(MissionFileError, match=words):
        parse_plan(text, "x.plan")


def test_a_waypoint_integer_of_thousands_of_digits_is_refused_on_its_line() -> None:
    text = "QGC WPL 110\n" + HOME_LINE.replace("\t16\t", "\t" + "1" * 5000 + "\t") + "\n"
    with pytest.raises(MissionFileError) as caught:
        parse_waypoints(text, "x.waypoints")
    assert caught.value.line == 2 and "command" in caught.value.reason
