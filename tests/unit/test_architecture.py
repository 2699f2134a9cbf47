"""What the import contracts cannot see: the pure core names no MAVLink value, and the vehicle's
package carries nothing that only the tools use."""

from __future__ import annotations

import ast

from tests.support import ROOT

CORE = ROOT / "autopilot" / "core"
PROTOCOL_PREFIXES = ("MAV_", "MAVLINK_", "MISSION_STATE_", "MISSION_MODE_")


def _names(tree: ast.AST) -> set[str]:
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            found.add(node.id)
        elif isinstance(node, ast.Attribute):
            found.add(node.attr)
        elif isinstance(node, ast.alias):
            found.add(node.asname or node.name)
    return found


def test_the_core_names_no_mavlink_value() -> None:
    """Domain values in the core, protocol values at the edge: no MAV_* constant is defined,
    imported or used in autopilot/core (docstrings may name them)."""
    offenders = {}
    for path in sorted(CORE.rglob("*.py")):
        names = {n for n in _names(ast.parse(path.read_text())) if n.startswith(PROTOCOL_PREFIXES)}
        if names:
            offenders[str(path.relative_to(ROOT))] = sorted(names)
    assert not offenders, f"MAVLink values in the pure core: {offenders}"


def test_the_check_sees_a_mavlink_value() -> None:
    tree = ast.parse("MAV_MISSION_ACCEPTED = 0\nresult = mavlink2.MAV_RESULT_DENIED\n")
    assert {"MAV_MISSION_ACCEPTED", "MAV_RESULT_DENIED"} <= _names(tree)
