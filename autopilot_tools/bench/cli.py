"""Benchmarks of issue 7: the controller beside its peers, on the same problems, in one run.

``autopilot-bench`` (``make bench``) prints the machine it ran on, one table, and one
machine-readable line per figure::

    BENCH machine cpu=… cores=2 python=… osqp=… loadavg_1m_start=… loadavg_1m_end=…
    BENCH controller_step np=100 … solver=osqp median_us=… p99_us=… max_first_move_error_n=…
    BENCH qp_replay np=100 … solver=do-mpc+ipopt median_us=… ratio_vs_ours=…
    BENCH goal np=100 name=step_median_us value=… target=50 direction=<= met=yes
    BENCH controller_step np=148 … tuning=drag_aware solver=daqp formulation=drag_aware p99_us=…
    BENCH goal tuning=drag_aware np=148 name=drag_aware_step_p99_us value=… target=150 met=…

Sections, each a function of the config and the options that returns table lines and figures:

* ``controller`` — items 1–3 of issue 7 (:mod:`autopilot_tools.bench.controller`);
* ``e2e`` — item 4: the tank test over MAVLink, lockstep SITL and daemon as processes
  (:mod:`autopilot_tools.bench.e2e`);
* ``load`` — item 5: the daemon at 10 Hz wall clock under a datagram flood and a CPU hog;
* ``footprint`` — item 6: start to READY, RSS and CPU share at 10 Hz.

Not part of the tests, which assert behaviour and not speed: timings depend on the machine and
its load (the ``loadavg`` fields say how busy it was). Run it more than once.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import platform
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

from autopilot.config import VehicleConfig, load_config
from autopilot.core.control.drag_aware import kernels
from autopilot.errors import ConfigError
from autopilot.resources import DEFAULT_CONFIG
from autopilot_tools.bench import e2e as bench_e2e
from autopilot_tools.bench.controller import PEERS, controller_rows
from autopilot_tools.bench.goals import drag_aware_goal_lines, goal_lines
from autopilot_tools.bench.rows import HEADER, LEGEND, table_line

DEFAULT_STEPS = 5000
"""Closed-loop samples per tuning (issue 7: at least 5000)."""
DEFAULT_PEER_STEPS = 1000
"""Samples replayed to do-mpc (about 25 ms each); CVXPY gets every sample."""
QUICK_STEPS = 600
QUICK_PEER_STEPS = 150
VERSIONED = ("numpy", "scipy", "osqp", "daqp", "cvxpy", "do-mpc", "casadi")


@dataclass(frozen=True)
class Options:
    steps: int
    peer_steps: int
    tunings: tuple[str, ...]
    peers: tuple[str, ...]


@dataclass(frozen=True)
class SectionResult:
    table: list[str]
    figures: list[tuple[str, dict[str, object]]]
    """(kind, fields) of each BENCH line."""
    notes: list[str]


def controller_section(config: VehicleConfig, options: Options) -> SectionResult:
    """Issue 7, items 1–3: controller step, the same QPs to the peers, accuracy, DAQP."""
    rows = []
    for name in options.tunings:
        rows.extend(
            controller_rows(
                config, name, options.steps, options.peer_steps, options.peers, _progress
            )
        )
    goals = goal_lines(rows) + drag_aware_goal_lines(rows)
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
    """Issue 7, item 4: the tank test over MAVLink with the lockstep SITL and the daemon."""
    _progress("end to end: the lockstep tank test over MAVLink, 3 runs")
    fields = bench_e2e.lockstep_mission(runs=3)
    line = (
        f"end to end, lockstep tank test over UDP: {fields['sim_s']} s simulated in "
        f"{fields['wall_s']} s wall = {fields['median_sim_per_wall']}x real time "
        f"(median of {fields['runs']}, best {fields['best_sim_per_wall']}x; goal >= 200x)"
    )
    return SectionResult([line], [("e2e_lockstep", fields)], [])


def footprint_section(config: VehicleConfig, options: Options) -> SectionResult:
    """Issue 7, item 6: start to READY, RSS and CPU share flying at 10 Hz wall clock."""
    _progress("footprint: the daemon at 10 Hz against the real-time SITL, 30 s")
    fields = bench_e2e.footprint(window_s=30.0)
    line = (
        f"footprint: READY=1 {fields['ready_s']} s after exec; flying depth hold at 10 Hz: "
        f"RSS {fields['rss_mb']} MB (goal <= 150), CPU {fields['cpu_percent_of_one_core']} % "
        "of one core (goal <= 5)"
    )
    return SectionResult([line], [("footprint", fields)], [])


def load_section(config: VehicleConfig, options: Options) -> SectionResult:
    """Issue 7, item 5: 10 Hz wall clock, a 10 000 datagram/s flood and a CPU hog, 300 s."""
    seconds = 30.0 if options.steps < DEFAULT_STEPS else 300.0
    _progress(f"under load: {seconds:.0f} s flying with a flood and a CPU hog")
    fields = bench_e2e.under_load(seconds=seconds)
    line = (
        f"under load ({fields['seconds']:.0f} s, {fields['samples']} samples, flood "
        f"{fields['flood_datagrams_per_s']} datagrams/s, CPU hog, pinned {fields['pinned']}): "
        f"board→command lateness p50 {fields['lateness_p50_ms']} ms, p99 "
        f"{fields['lateness_p99_ms']} ms, max {fields['lateness_max_ms']} ms; "
        f"{fields['missed']} missed, {fields['unanswered']} unanswered "
        "(goal: none missed, p99 <= 5 ms)"
    )
    return SectionResult([line], [("under_load", fields)], [])


SECTIONS: dict[str, Callable[[VehicleConfig, Options], SectionResult]] = {
    "controller": controller_section,
    "e2e": e2e_section,
    "load": load_section,
    "footprint": footprint_section,
}


def machine_fields() -> dict[str, object]:
    """CPU model, cores, Python, library versions and load: the context every figure needs."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    fields: dict[str, object] = {
        "cpu": f'"{cpu}"',
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "kernels": kernels.IMPLEMENTATION,
    }
    for package in VERSIONED:
        try:
            fields[package.replace("-", "_")] = metadata.version(package)
        except metadata.PackageNotFoundError:
            fields[package.replace("-", "_")] = "absent"
    return fields


def format_bench_line(kind: str, fields: dict[str, object]) -> str:
    def cell(value: object) -> str:
        return f"{value:.4g}" if isinstance(value, float) else str(value).replace(" ", "_")

    parts = " ".join(f"{key}={cell(value)}" for key, value in fields.items())
    return f"BENCH {kind} {parts}"


def _progress(message: str) -> None:
    print(f"autopilot-bench: {message}", file=sys.stderr, flush=True)


def _peers_available(wanted: Sequence[str]) -> tuple[tuple[str, ...], list[str]]:
    modules = {"cvxpy": "cvxpy", "dompc": "do_mpc"}
    found, notes = [], []
    for peer in wanted:
        if importlib.util.find_spec(modules[peer]) is None:
            notes.append(f"{peer} is not installed (pip install -e '.[bench]'): left out")
        else:
            found.append(peer)
    return tuple(found), notes


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="autopilot-bench", description=__doc__.split("\n")[0])
    parser.add_argument("--config", default=str(DEFAULT_CONFIG), help="vehicle config (YAML)")
    parser.add_argument("--steps", type=int, help=f"closed-loop samples (default {DEFAULT_STEPS})")
    parser.add_argument(
        "--peer-steps", type=int, help=f"samples for do-mpc (default {DEFAULT_PEER_STEPS})"
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help=f"{QUICK_STEPS} samples, {QUICK_PEER_STEPS} for do-mpc: checks the bench runs",
    )
    parser.add_argument("--tuning", action="append", help="tuning to run (default: all)")
    parser.add_argument(
        "--peers",
        default=",".join(PEERS),
        help="peers to replay the QPs to, comma-separated: cvxpy,dompc (empty for none)",
    )
    parser.add_argument("--section", action="append", choices=sorted(SECTIONS), help="default: all")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        config = load_config(args.config)
    except ConfigError as exc:
        print(f"autopilot-bench: {exc}", file=sys.stderr)
        return 2
    names = tuple(args.tuning or config.controller.tunings)
    unknown = [n for n in names if n not in config.controller.tunings]
    if unknown:
        print(f"autopilot-bench: unknown tuning {unknown[0]!r}", file=sys.stderr)
        return 2
    wanted = tuple(p for p in args.peers.split(",") if p)
    bad = [p for p in wanted if p not in PEERS]
    if bad:
        print(f"autopilot-bench: unknown peer {bad[0]!r} (known: cvxpy, dompc)", file=sys.stderr)
        return 2
    if importlib.util.find_spec("daqp") is None:
        print(
            "autopilot-bench: needs daqp for the exact reference: pip install -e '.[bench]'",
            file=sys.stderr,
        )
        return 2
    peers, notes = _peers_available(wanted)
    steps, peer_steps = (
        (QUICK_STEPS, QUICK_PEER_STEPS) if args.quick else (DEFAULT_STEPS, DEFAULT_PEER_STEPS)
    )
    steps = steps if args.steps is None else args.steps
    peer_steps = peer_steps if args.peer_steps is None else args.peer_steps
    if steps < 1 or peer_steps < 1:
        print("autopilot-bench: --steps and --peer-steps must be positive", file=sys.stderr)
        return 2
    options = Options(steps, min(peer_steps, steps), names, peers)

    machine = machine_fields()
    machine["loadavg_1m_start"] = os.getloadavg()[0]
    started = time.perf_counter()
    results = [SECTIONS[name](config, options) for name in args.section or SECTIONS]
    machine["loadavg_1m_end"] = os.getloadavg()[0]
    machine["bench_wall_s"] = time.perf_counter() - started

    print(format_bench_line("machine", machine))
    for result in results:
        print("\n".join(result.table))
    for note in [n for r in results for n in r.notes] + notes:
        print(note)
    for result in results:
        for kind, fields in result.figures:
            print(format_bench_line(kind, fields))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
