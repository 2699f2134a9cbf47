"""Every dive failsafe end to end: a SITL fault at 3 m, the failsafe, the ascent, the surface.

Three real processes (the lockstep SITL, the daemon, a pymavlink ground station): the vehicle
flies a mission to 3 m, the SITL's fault starts on SIGUSR1 once it is there, and the test
asserts the failsafe's STATUSTEXT, each step of the emergency ascent the vehicle announces
(gentle → reverse thrust → drop-weight), that it stays armed in SURFACE, and that it reached the
surface in the SITL's truth (SIM_STATE's depth, logged in the run log's ``true_depth_m``).
Sizes are the config's ``simulator.faults`` (sitl/faults.py); a case that needs others writes
its own SITL config.
"""

from __future__ import annotations

import signal
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.mission_items import MAV_MISSION_ACCEPTED, waypoint
from autopilot.runlog import Sample
from tests.support import CONFIG_PATH
from tests.support.flight import Flight, flight

DIVE_M = 3.0
SETTLED_M = 0.03
SETTLED_CM_S = 1
"""Within 3 cm of 3 m and at most 1 cm/s (GLOBAL_POSITION_INT.vz): holding there, so that
each fault finds the vehicle in the same state whatever sample the signal lands on."""
SURFACE_DEPTH_M = 0.3
"""FS_SURF_DEPTH of the shipped config: shallower than this the vehicle is at the surface."""
SURFACE = 9
REVERSE = "reverse thrust"
DROP = "releasing the drop-weight"
ASCENT_STEPS = (REVERSE, DROP)
"""The ascent's announced steps after the gentle first one, in the only order they can come."""
FAILSAFE_TIMEOUT_S = 120.0
"""Wall time for a failsafe to latch: the temperature's takes 81 s of vehicle time, which the
lockstep SITL runs several times faster than real time even on a loaded machine."""
SURFACING_TIMEOUT_S = 120.0
"""Wall time for the ascent: at most 40 s of vehicle time from 3 m (docs/safety.md)."""


@dataclass(frozen=True)
class Case:
    """One fault, and what the vehicle must say and do about it."""

    fault: str
    """The SITL's ``--fault`` kind, started on SIGUSR1."""
    failsafes: tuple[tuple[str, str], ...]
    """(fault, words of its reason) of each failsafe that latches, the first one first."""
    steps: tuple[str, ...] = ()
    """The ascent steps (:data:`ASCENT_STEPS`) the physics makes necessary: each must come."""
    may: tuple[str, ...] = ()
    """Steps that may come as well: where the vehicle rises at about FS_ASC_RATE (0.1 m/s), the
    first window of the ascent falls on either side of it."""
    sizes: dict[str, float] = field(default_factory=dict)
    """``simulator.faults`` of the SITL's config that differ from the shipped ones."""


DEPTH = ("depth", "below the 3.80 m limit; surface")
CASES = {
    # 0.5 N/s of water: the gentle ascent slows as the vehicle gains weight; reverse thrust.
    "leak": Case("leak", (("leak", "leak detected; surface"),), (REVERSE,)),
    # Critical right after low: the ascent starts with reverse thrust, so no step is said.
    "battery-sag": Case(
        "battery-sag",
        (("battery", "below BATT_LOW_VOLT"), ("battery_critical", "below BATT_CRT_VOLT")),
    ),
    # 10 N heavier at 3 m: B − W = −6 N sinks it past FS_MAX_DEPTH at minimum thrust.
    "heavy": Case("heavy", (DEPTH,), (REVERSE,)),
    # B − W = 0: minimum thrust (0.7 N a thruster, downward) sinks it, slowly.
    "neutral": Case("heavy", (DEPTH,), (REVERSE,), sizes={"heavy_n": 4.0}),
    # One thruster stopped, the other at its minimum: about 0.1 m/s up.
    "thruster-stall-front": Case(
        "thruster-stall-front", (("thruster", "front thruster stalled"),), may=(REVERSE,)
    ),
    "thruster-reversed-rear": Case(
        "thruster-reversed-rear", (("thruster", "rear thruster reversed"),), may=(REVERSE,)
    ),
    # From hover the first window of the gentle ascent holds its start from rest: under 0.1 m/s.
    "temperature": Case(
        "temperature", (("temperature", "above FS_TEMP_MAX 45 degC; surface"),), may=(REVERSE,)
    ),
    # Every pressure sample 2 m off, deeper and shallower in turn: a run of glitches. The depth
    # it still accepts is 2 m off too (the first after bad data is taken as it comes), so the
    # ascent, judging that, goes through every step: the vehicle is at the surface in truth.
    "glitch-run": Case(
        "glitch",
        (("sensor", "depth jumped beyond 0.3 m in a sample 5 times in a row"),),
        (REVERSE, DROP),
        sizes={"glitch_period_s": 0.1},
    ),
}


def sitl_config(tmp_path: Path, sizes: dict[str, float]) -> Path:
    """The shipped config with ``simulator.faults`` changed as ``sizes`` says."""
    text = CONFIG_PATH.read_text(encoding="utf-8")
    for key, value in sizes.items():
        lines = [line for line in text.splitlines() if line.strip().startswith(f"{key}:")]
        assert len(lines) == 1, f"{key} is not one line of {CONFIG_PATH}"
        indent = lines[0][: len(lines[0]) - len(lines[0].lstrip())]
        text = text.replace(lines[0], f"{indent}{key}: {value}", 1)
    path = tmp_path / "sitl.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def dive(f: Flight) -> None:
    """A mission to 3 m, flown until the vehicle holds there."""
    gcs = f.gcs
    assert gcs.upload((waypoint(0, DIVE_M, 600.0),)) == MAV_MISSION_ACCEPTED
    assert gcs.arm(True) == mavlink2.MAV_RESULT_ACCEPTED
    assert gcs.mission_start() == mavlink2.MAV_RESULT_ACCEPTED
    there = gcs.wait(
        "GLOBAL_POSITION_INT",
        120.0,
        lambda m: abs(-m.relative_alt / 1000.0 - DIVE_M) < SETTLED_M and abs(m.vz) <= SETTLED_CM_S,
    )
    assert there is not None, f"never settled at {DIVE_M} m; {gcs.statustexts}"


def armed_in_surface(f: Flight) -> None:
    hb = f.gcs.wait(
        "HEARTBEAT",
        10.0,
        lambda m: m.type == mavlink2.MAV_TYPE_SUBMARINE and m.custom_mode == SURFACE,
    )
    assert hb is not None, f"not in SURFACE; {f.gcs.statustexts}"
    assert hb.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED, "disarmed while surfacing"


def surfaced_in_truth(f: Flight, timeout_s: float) -> list[Sample]:
    """The run log once the SITL's true depth is at the surface after the failsafe."""
    deadline = time.monotonic() + timeout_s

    def risen(rows: list[Sample]) -> bool:
        surfacing = [s for s in rows if s.mode == "SURFACE"]
        return bool(surfacing) and surfacing[-1].true_depth_m <= SURFACE_DEPTH_M

    while time.monotonic() < deadline:
        try:
            rows = f.run_log()
        except ValueError:  # the header not flushed yet
            rows = []
        if risen(rows):
            return rows
        f.gcs.wait("STATUSTEXT", 1.0)  # the run log is flushed once a second
    raise AssertionError(f"not at the surface in truth; {f.gcs.statustexts}")


def ascent_steps(texts: list[str]) -> list[str]:
    return [step for text in texts for step in ASCENT_STEPS if text.endswith(step)]


@pytest.mark.parametrize("name", list(CASES))
def test_a_dive_fault_ends_at_the_surface(tmp_path: Path, name: str) -> None:
    case = CASES[name]
    sitl = ("--fault", f"{case.fault}@SIGUSR1")
    if case.sizes:
        sitl += ("--config", str(sitl_config(tmp_path, case.sizes)))
    with flight(tmp_path, sitl_extra=sitl) as f:
        dive(f)
        f.sitl.proc.send_signal(signal.SIGUSR1)
        first, words = case.failsafes[0]
        text = f.wait_text(f"FAILSAFE {first}:", FAILSAFE_TIMEOUT_S)
        assert words in text, text
        for fault, words in case.failsafes[1:]:
            assert words in f.wait_text(f"FAILSAFE {fault}:", FAILSAFE_TIMEOUT_S)
        armed_in_surface(f)
        for step in case.steps:
            f.wait_text(step, SURFACING_TIMEOUT_S)
        surfaced_in_truth(f, SURFACING_TIMEOUT_S)
        if DROP not in case.steps:  # measured at the surface, and said so; every step before it
            f.wait_text("at the surface", SURFACING_TIMEOUT_S)
        armed_in_surface(f)
        f.stop()
    texts = f.gcs.statustexts
    failsafes = [t.split(":")[0].removeprefix("FAILSAFE ") for t in texts if "FAILSAFE" in t]
    assert failsafes[0] == first, texts
    steps = ascent_steps(texts)
    assert steps == [s for s in ASCENT_STEPS if s in steps], f"in order, once each: {texts}"
    assert set(case.steps) <= set(steps) <= {*case.steps, *case.may}, texts
    rows = f.run_log()
    latched = next(i for i, s in enumerate(rows) if s.mode == "SURFACE")
    assert rows[latched - 1].true_depth_m > DIVE_M - 0.2, "the fault found the vehicle at 3 m"
    assert all(s.mode == "SURFACE" for s in rows[latched:]), "SURFACE to the end, armed"
    assert rows[-1].true_depth_m <= SURFACE_DEPTH_M, "at the surface in the SITL's truth"
    dropped = any(s.solver_status == "drop-weight" for s in rows[latched:])
    assert dropped == (DROP in steps), "the drop-weight released when said, only then"


GLITCHES = 2
"""Glitches watched (the shipped config: one every 5 s, 2 m deeper, then 2 m shallower)."""
BAND_M = 0.2
"""The mission item's band: the rejected glitches leave the vehicle inside it."""


def test_depth_glitches_are_rejected_reported_and_never_a_failsafe(tmp_path: Path) -> None:
    with flight(tmp_path, sitl_extra=("--fault", "glitch@SIGUSR1")) as f:
        dive(f)
        f.sitl.proc.send_signal(signal.SIGUSR1)
        for count in range(1, GLITCHES + 1):
            f.wait_text(f"({count} so far)", FAILSAFE_TIMEOUT_S)
        assert f.gcs.set_mode(SURFACE) == mavlink2.MAV_RESULT_ACCEPTED  # the operator ends it
        f.wait_text("at the surface", SURFACING_TIMEOUT_S)
        armed_in_surface(f)
        f.stop()
    texts = f.gcs.statustexts
    assert not [t for t in texts if "FAILSAFE" in t], texts
    glitched = [t for t in texts if t.startswith("depth glitch rejected")]
    assert "m after 3.0" in glitched[0] or "m after 2.9" in glitched[0], glitched
    rows = f.run_log()
    surfacing = next(i for i, s in enumerate(rows) if s.mode == "SURFACE")
    held = rows[:surfacing]
    jumps = [s for s in held if abs(s.depth_m - s.true_depth_m) > 1.0]
    assert len(jumps) >= GLITCHES, "the glitches reached the autopilot"
    first = held.index(jumps[0])
    assert all(abs(s.true_depth_m - DIVE_M) < BAND_M for s in held[first:]), "held through them"
    assert rows[-1].true_depth_m <= SURFACE_DEPTH_M, "at the surface in the SITL's truth"
