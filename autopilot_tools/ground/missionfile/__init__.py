"""Mission files: the project's YAML, QGC WPL 110 text and QGroundControl .plan JSON.

Each reader returns the MAVLink items a ground station would send for the file, field for
field as MISSION_ITEM_INT carries them (x, y in degE7, floats rounded to float32), so what a
file says is what the vehicle stores; each writer produces a file its reader reads back
identically, or refuses naming the one thing its format cannot carry (:func:`dump_mission`),
so a mission converts between the three formats and back unchanged. The one liberty: a home
at 0, 0, 0 with no params is the placeholder every format implies
(:func:`~.checks.is_placeholder_home`), which a .waypoints file writes as its line 0 and YAML
and .plan leave out. How each format maps is in ``docs/missions.md``; in short:

* YAML (``configs/missions/tank_test.yaml``) holds depth set-points and identification
  manoeuvres (``configs/missions/identify.yaml``)::

      setpoints:
        - {depth_m: 1.0, hold_s: 60.0, band_m: 0.2}
        - {depth_m: 2.0, hold_s: 200.0, band_m: 0.5, identify: {sum_n: 1.2, difference_n: 1.0}}

  Each entry becomes a MAV_CMD_NAV_WAYPOINT in MAV_FRAME_GLOBAL_RELATIVE_ALT with
  z = −depth (see :mod:`autopilot.mavlink.mission_items`); one with ``identify`` becomes a
  MAV_CMD_NAV_IDENTIFY in the same frame; optional keys carry a home, positions, yaw and the
  ``_INT`` frame (:mod:`.yamlfile`).
* QGC WPL 110, as MAVProxy and Mission Planner save it: a ``QGC WPL 110`` line, then one item
  per line, ``seq current frame command p1 p2 p3 p4 x y z autocontinue`` separated by tabs,
  x/y in degrees; item 0 is the home position. MAVProxy and Mission Planner send every line,
  home included.
* QGroundControl ``.plan``: ``mission.items`` of SimpleItem; the home position is
  ``mission.plannedHomePosition`` and is not an item. QGC sends home as item 0 only to
  ArduPilot; to any other autopilot (this one reports MAV_AUTOPILOT_GENERIC) it sends the items
  alone, renumbered from 0, with current = 1 on the first. The reader returns exactly that.

The file readers (``load_*``) refuse a file with no mission items (a home position alone is
none): an upload of nothing would clear the stored mission, which ``autopilot-mission clear``
does on purpose. Every reader refuses more than :data:`~autopilot.mavlink.mission_items.MAX_ITEMS`
items (the vehicle's limit, far below what MISSION_COUNT's 16 bits can say), a file over
:data:`~autopilot_tools.ground.missionfile.checks.MAX_FILE_BYTES`, and nesting deeper than
:data:`~autopilot_tools.ground.missionfile.checks.MAX_NESTING` (YAML aliases count as
what they expand to).

Degrees become degE7 by truncating ``degrees * 1e7`` toward zero, which is what MAVProxy
(``int(x * 1e7)``) and QGC (a double converted to int32) do before sending. The writers print a
coordinate half a degE7 unit away from zero (an eighth decimal 5), so that truncation gives back
exactly the stored integer.
"""

from __future__ import annotations

from pathlib import Path

from autopilot.errors import MissionError
from autopilot.mavlink.mission_items import MissionItem
from autopilot_tools.ground.missionfile.checks import a_mission, read_mission_text
from autopilot_tools.ground.missionfile.plan import dump_plan, parse_plan
from autopilot_tools.ground.missionfile.wpl import (
    WPL_PREFIX,
    dump_waypoints,
    looks_like_wpl_item,
    parse_waypoints,
)
from autopilot_tools.ground.missionfile.yamlfile import dump_yaml_mission, parse_yaml_mission

WAYPOINTS, PLAN, YAML = "waypoints", "plan", "yaml"


def mission_format(text: str, name: str = "") -> str:
    """Which reader a file needs: by its content, and by its name where the content is broken.

    ``QGC WPL`` on the first line is waypoint text and a JSON object a .plan, whatever the
    name. Otherwise a ``.waypoints`` or ``.plan`` name, or a first line of twelve numbers (a
    waypoint file without its header), picks that reader so that its error says what is wrong;
    anything else is the project's YAML.
    """
    if text.startswith(WPL_PREFIX):
        return WAYPOINTS
    if text.lstrip().startswith("{"):
        return PLAN
    suffix = Path(name).suffix.lower()
    if suffix == ".waypoints":
        return WAYPOINTS
    if suffix == ".plan":
        return PLAN
    first = next((line for line in text.splitlines() if line.strip()), "")
    return WAYPOINTS if looks_like_wpl_item(first) else YAML


def load_mission(path: str | Path) -> tuple[MissionItem, ...]:
    """Read a mission in any supported format (:func:`mission_format`).

    A malformed file raises MissionFileError naming the file, the line (text formats) or the
    field path (.plan), and the reason.
    """
    name = str(path)
    text = read_mission_text(path)
    kind = mission_format(text, name)
    if kind == WAYPOINTS:
        return a_mission(parse_waypoints(text, name), name)
    if kind == PLAN:
        return a_mission(parse_plan(text, name), name)
    return parse_yaml_mission(text, name)


SUFFIXES = {".yaml": YAML, ".yml": YAML, ".plan": PLAN, ".waypoints": WAYPOINTS}
"""What a file to write is by its name."""


def output_format(path: str | Path) -> str:
    """The format a file of this name is written in; an unknown extension is a MissionError
    naming the ones there are."""
    suffix = Path(path).suffix.lower()
    if suffix not in SUFFIXES:
        found = f"extension {suffix!r}" if suffix else "no extension"
        raise MissionError(
            f"{path}: {found}; a mission file is .yaml (or .yml), .plan or .waypoints"
        )
    return SUFFIXES[suffix]


def dump_mission(items: tuple[MissionItem, ...], kind: str) -> str:
    """The text of ``items`` as a file of format ``kind``; a MissionError names the one thing
    about them that this format cannot carry (a round trip through it would change them)."""
    dump = {YAML: dump_yaml_mission, PLAN: dump_plan, WAYPOINTS: dump_waypoints}[kind]
    return dump(items)


def write_mission(path: str | Path, items: tuple[MissionItem, ...]) -> Path:
    """Write ``items`` to ``path`` in the format its extension names (:func:`output_format`);
    nothing is written when they cannot be (:func:`dump_mission`)."""
    text = dump_mission(items, output_format(path))
    out = Path(path)
    out.write_text(text, encoding="utf-8")
    return out
