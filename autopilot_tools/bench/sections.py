"""The bench's sections: each measures one thing, against a named goal, and says what it measures.

A section is a function of the config and the options that returns its table lines (for the
terminal), its figures (one ``BENCH`` line each, and the page's tables) and notes.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass

from autopilot.config import VehicleConfig
from autopilot_tools.bench import e2e as bench_e2e
from autopilot_tools.bench.controller import controller_rows
from autopilot_tools.bench.envelope import ENVELOPE, envelope_rows
from autopilot_tools.bench.goals import (
    E2E_REAL_TIME_GOAL,
    FOOTPRINT_CPU_GOAL_PERCENT,
    FOOTPRINT_RSS_GOAL_MB,
    LOAD_P99_GOAL_MS,
    drag_aware_goal_lines,
    envelope_goal_lines,
    goal_lines,
)
from autopilot_tools.bench.rows import HEADER, LEGEND, table_line

E2E_RUNS = 3
FOOTPRINT_WINDOW_S = 30.0
LOAD_S = 300.0
"""Flying under load in a full run: 3000 samples at 10 Hz."""
QUICK_LOAD_S = 30.0


@dataclass(frozen=True)
class Options:
    steps: int
    """Closed-loop samples per tuning."""
    peer_steps: int
    """Of those, the samples replayed to do-mpc."""
    tunings: tuple[str, ...]
    peers: tuple[str, ...]
    load_s: float
    """How long the load section flies."""
    length: str
    """``full`` (the default counts), ``quick`` (``--quick``) or ``chosen`` (``--steps``)."""


@dataclass(frozen=True)
class SectionResult:
    table: list[str]
    figures: list[tuple[str, dict[str, object]]]
    """(kind, fields) of each BENCH line."""
    notes: list[str]


@dataclass(frozen=True)
class Section:
    title: str
    measures: str
    """What it measures and the goal it is held to, for the page."""
    run: Callable[[VehicleConfig, Options], SectionResult]


def progress(message: str) -> None:
    print(f"autopilot-bench: {message}", file=sys.stderr, flush=True)


def controller_section(config: VehicleConfig, options: Options) -> SectionResult:
    """Controller step in the closed loop, the same QPs to the peers, accuracy, both backends."""
    rows = []
    for name in options.tunings:
        if name == ENVELOPE:
            rows.extend(envelope_rows(config, options.steps, progress))
            continue
        rows.extend(
            controller_rows(
                config, name, options.steps, options.peer_steps, options.peers, progress
            )
        )
    goals = goal_lines(rows) + drag_aware_goal_lines(rows) + envelope_goal_lines(rows)
    notes = [
        f"goal at Np={g['np']}{' (' + str(g['tuning']) + ')' if 'tuning' in g else ''}: "
        f"{g['what']} = {g['value']:.4g} "
        f"(target {g['direction']} {g['target']:g}): {g['met']}".replace("_", " ")
        + (
            f" (against our QP solve alone: {g['value_vs_our_qp']:.4g})"
            if "value_vs_our_qp" in g
            else ""
        )
        for g in goals
    ]
    figures = [(r.kind, r.fields()) for r in rows] + [("goal", g) for g in goals]
    return SectionResult([HEADER, *(table_line(r) for r in rows)], figures, [*LEGEND, *notes])


def e2e_section(config: VehicleConfig, options: Options) -> SectionResult:
    """The tank test over MAVLink with the lockstep SITL and the daemon as processes."""
    progress(f"end to end: the lockstep tank test over MAVLink, {E2E_RUNS} runs")
    fields = bench_e2e.lockstep_mission(runs=E2E_RUNS)
    line = (
        f"end to end, lockstep tank test over UDP: {fields['sim_s']} s simulated in "
        f"{fields['wall_s']} s wall = {fields['median_sim_per_wall']}x real time "
        f"(median of {fields['runs']}, best {fields['best_sim_per_wall']}x; "
        f"goal >= {E2E_REAL_TIME_GOAL}x)"
    )
    return SectionResult([line], [("e2e_lockstep", fields)], [])


def footprint_section(config: VehicleConfig, options: Options) -> SectionResult:
    """Start to READY, RSS and CPU share flying at 10 Hz wall clock."""
    progress(f"footprint: the daemon at 10 Hz against the real-time SITL, {FOOTPRINT_WINDOW_S:g} s")
    fields = bench_e2e.footprint(window_s=FOOTPRINT_WINDOW_S)
    line = (
        f"footprint: READY=1 {fields['ready_s']} s after exec; flying depth hold at 10 Hz: "
        f"RSS {fields['rss_mb']} MB (goal <= {FOOTPRINT_RSS_GOAL_MB}), CPU "
        f"{fields['cpu_percent_of_one_core']} % of one core (goal <= {FOOTPRINT_CPU_GOAL_PERCENT})"
    )
    return SectionResult([line], [("footprint", fields)], [])


def load_section(config: VehicleConfig, options: Options) -> SectionResult:
    """10 Hz wall clock, a 10 000 datagram/s flood and a CPU hog."""
    progress(f"under load: {options.load_s:.0f} s flying with a flood and a CPU hog")
    fields = bench_e2e.under_load(seconds=options.load_s)
    line = (
        f"under load ({fields['seconds']:.0f} s, {fields['samples']} samples, flood "
        f"{fields['flood_datagrams_per_s']} datagrams/s, CPU hog, pinned {fields['pinned']}): "
        f"board→command lateness p50 {fields['lateness_p50_ms']} ms, p99 "
        f"{fields['lateness_p99_ms']} ms, max {fields['lateness_max_ms']} ms; "
        f"{fields['missed']} missed, {fields['unanswered']} unanswered "
        f"(goal: none missed, p99 <= {LOAD_P99_GOAL_MS} ms)"
    )
    return SectionResult([line], [("under_load", fields)], [])


SECTIONS: dict[str, Section] = {
    "controller": Section(
        "Controller step",
        "The controller step (the observer (19), the QP (12)–(18) and eq. (3)), timed around "
        "`Controller.step` in a closed loop against the nonlinear SITL vehicle flying the tank "
        "test's set-points over and over, for each tuning, with the OSQP backend (the default) "
        "and with DAQP. Then the QPs of the OSQP run, rebuilt exactly from its log, are "
        "replayed in order to each solver: our backends through `ConstrainedMPC.solve`, OSQP "
        "through its public API (`osqp-public`, the path the backend avoids), the same QP "
        "written in CVXPY and solved by OSQP with our settings, and the same MPC in do-mpc "
        "(CasADi + IPOPT), which gets the first samples only. Every first move is compared "
        "with the exact optimum (DAQP solved cold). A drag-aware tuning gets one row, its own "
        "step (Kalman filter, drag rollout, one or two DAQP solves). The envelope MPC gets a row "
        "per speed demand (0, 0.5 and 1.0 m/s): `EnvelopeController.step` in the offline "
        "flight loop, from rest to that speed and depth steps between 1 m and 2 m at it (the "
        "speed estimate, the model scheduled on it and its ZOH, the QP built and solved by DAQP "
        "cold, the observer and the speed loop). The goals, judged at the "
        "paper's longest horizon (Np = 100) and at each drag-aware tuning, keep the step a "
        "small fraction of the 0.1 s sample (the envelope's, which builds its QP each sample, "
        "within the vehicle's 0.02 s budget for one solve), exact where it matters, and "
        "faster than the usual ways of writing the same MPC.",
        controller_section,
    ),
    "e2e": Section(
        "End to end",
        "The paper's tank test over MAVLink UDP: the lockstep SITL and the daemon as separate "
        "processes, a pymavlink ground station uploading the mission, arming and starting it; "
        "simulated seconds per wall second from the start to MISSION_STATE_COMPLETE, median "
        f"and best of {E2E_RUNS} runs. The lockstep hand-off is serial, so this is the SITL's "
        "and the daemon's work per sample added up, MAVLink encoding and decoding included. "
        f"Goal: at least {E2E_REAL_TIME_GOAL}× real time.",
        e2e_section,
    ),
    "load": Section(
        "Under load",
        "The daemon holding depth at 10 Hz wall clock against the real-time SITL while a "
        "second process floods its ground-station port with PARAM_REQUEST_LIST datagrams "
        "(each asks for every parameter back) from 64 source ports and a busy loop holds the "
        "other core; the daemon and the SITL standing in for the board are pinned to one core, "
        "the hog and the flooder to the other, where the machine allows (`pinned`). Lateness "
        "is the wall time from the board publishing a sample to the daemon's command for it, "
        "as the SITL measures it; missed samples are gaps in the daemon's run log, unanswered "
        "ones those the board had to advance without a command. "
        f"{LOAD_S:.0f} s in a full run, {QUICK_LOAD_S:.0f} s with `--quick`. "
        f"Goal: no sample missed, lateness p99 within {LOAD_P99_GOAL_MS} ms.",
        load_section,
    ),
    "footprint": Section(
        "Footprint",
        "The daemon's time from exec to READY=1 on a real notify socket, as systemd reads it; "
        "then its peak resident set and its CPU share over "
        f"{FOOTPRINT_WINDOW_S:.0f} s of depth hold at 10 Hz wall clock against the real-time "
        f"SITL. Goals: within {FOOTPRINT_RSS_GOAL_MB} MB and {FOOTPRINT_CPU_GOAL_PERCENT} % of "
        "one core.",
        footprint_section,
    ),
}
