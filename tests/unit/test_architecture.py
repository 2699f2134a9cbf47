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


EQ_3_CALLS = {"actuate", "rpm", "rpm_scalar"}
"""The methods that turn a thrust into rpm (eq. (3))."""


def _eq_3(tree: ast.AST) -> set[str]:
    found = {n for n in _names(tree) if n in ("ThrustMap", "thrust_map")}
    for node in ast.walk(tree):
        call = isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
        if call and node.func.attr in EQ_3_CALLS:  # type: ignore[attr-defined]
            found.add(node.func.attr)  # type: ignore[attr-defined]
    return found


def test_only_the_core_turns_thrust_into_rpm() -> None:
    """The board link and the rest of the service encode the core's command as it is: none of
    them reaches eq. (3) (tests/unit/test_offline.py counts one evaluation per sample)."""
    offenders = {}
    for package in ("service", "mavlink"):
        for path in sorted((ROOT / "autopilot" / package).rglob("*.py")):
            if "dialect" in path.parts:
                continue  # generated message classes
            names = _eq_3(ast.parse(path.read_text()))
            if names:
                offenders[str(path.relative_to(ROOT))] = sorted(names)
    assert not offenders, f"eq. (3) outside the core: {offenders}"


def test_the_eq_3_check_sees_a_conversion() -> None:
    tree = ast.parse("command = ctx.controller.thrust_map.actuate(u)\nn = m.rpm(t)\n")
    assert _eq_3(tree) == {"thrust_map", "actuate", "rpm"}
