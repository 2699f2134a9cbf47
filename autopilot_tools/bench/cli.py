"""``autopilot-bench``: the controller beside its peers, end to end, under load, in one run.

``autopilot-bench`` (``make bench``) prints the machine it ran on, one table, and one
machine-readable line per figure::

    BENCH machine cpu=… cores=2 python=… kernels=compiled calib_python_loop_best_s=… …
    BENCH controller_step np=100 … solver=osqp median_us=… p99_us=… max_first_move_error_n=…
    BENCH qp_replay np=100 … solver=do-mpc+ipopt median_us=… ratio_vs_ours=…
    BENCH goal np=100 name=step_median_us value=… target=50 direction=<= met=yes
    BENCH controller_step np=140 … tuning=drag_aware solver=daqp formulation=drag_aware p99_us=…
    BENCH goal tuning=drag_aware np=140 name=drag_aware_step_p99_us value=… target=150 met=…
    BENCH controller_step np=90 … tuning=envelope_0.5_m/s solver=daqp formulation=envelope p99_us=…
    BENCH goal tuning=envelope_0.5_m/s np=90 name=envelope_step_p99_us value=… target=2e+04 met=…

``--markdown docs/benchmarks.md`` writes the same figures as a page, with the machine, its load,
the date, the code and a calibration above them (:mod:`autopilot_tools.bench.page`).

Sections (:mod:`autopilot_tools.bench.sections`), each against its goals
(:mod:`autopilot_tools.bench.goals`):

* ``controller`` — the controller step in a closed loop for each tuning, the same QPs replayed
  to both backends, OSQP's public API, CVXPY and do-mpc, and each first move against the exact
  optimum (:mod:`autopilot_tools.bench.controller`);
* ``e2e`` — the tank test over MAVLink, lockstep SITL and daemon as processes
  (:mod:`autopilot_tools.bench.e2e`);
* ``load`` — the daemon at 10 Hz wall clock under a datagram flood and a CPU hog;
* ``footprint`` — start to READY, RSS and CPU share at 10 Hz.

Not part of the tests, which assert behaviour and not speed: timings depend on the machine and
its load, which is why the machine line and the page carry both, and the calibration.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path

from autopilot import cli
from autopilot.config import VehicleConfig, load_config
from autopilot.errors import AutopilotError, ConfigError
from autopilot.resources import DEFAULT_CONFIG
from autopilot_tools.bench import machine as bench_machine
from autopilot_tools.bench.controller import PEERS
from autopilot_tools.bench.envelope import ENVELOPE
from autopilot_tools.bench.page import Run, render
from autopilot_tools.bench.rows import format_bench_line
from autopilot_tools.bench.sections import (
    LOAD_S,
    QUICK_LOAD_S,
    SECTIONS,
    Options,
    Section,
    SectionResult,
)

DEFAULT_STEPS = 5000
"""Closed-loop samples per tuning: enough for a p99 of 50 samples, over many set-point steps."""
DEFAULT_PEER_STEPS = 1000
"""Samples replayed to do-mpc, orders of magnitude slower than ours; CVXPY gets every sample."""
QUICK_STEPS = 600
QUICK_PEER_STEPS = 150


PEER_MODULES = {"cvxpy": "cvxpy", "dompc": "do_mpc"}
"""What each peer of ``--peers`` imports (the bench extra)."""


def _peer_missing(wanted: Sequence[str]) -> str | None:
    """Why a peer asked for cannot run, or None."""
    for peer in wanted:
        missing = cli.missing_extra(PEER_MODULES[peer], "bench", f"--peers {peer}")
        if missing is not None:
            return f"{missing} (or --peers '' to leave the peers out)"
    return cli.missing_extra("daqp", "bench", "the controller section's exact reference")


def build_parser() -> argparse.ArgumentParser:
    parser = cli.parser("autopilot-bench", __doc__)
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
    parser.add_argument(
        "--tuning",
        action="append",
        help=f"tuning, or {ENVELOPE!r} for the envelope MPC (default: all and the envelope)",
    )
    parser.add_argument(
        "--peers",
        default=",".join(PEERS),
        help="peers to replay the QPs to, comma-separated: cvxpy,dompc (empty for none)",
    )
    parser.add_argument("--section", action="append", choices=sorted(SECTIONS), help="default: all")
    parser.add_argument(
        "--markdown",
        type=Path,
        metavar="PATH",
        help="also write the figures as a page, with the machine, its load and the calibration "
        "(by convention docs/benchmarks.md)",
    )
    return parser


def benched(config: VehicleConfig, requested: Sequence[str] | None) -> tuple[str, ...] | str:
    """The rows to time, in order: each tuning asked for (default: the config's), the tunings of
    formulation envelope as one :data:`ENVELOPE` (its rows are the envelope MPC's, at speeds);
    or the first name that is neither."""
    tunings = config.controller.tunings
    flown = {n: ENVELOPE if t.formulation == "envelope" else n for n, t in tunings.items()}
    names = tuple(dict.fromkeys(flown.get(n, n) for n in (requested or tunings)))
    envelope = bool(config.controller.envelope and config.vertical_plane)
    unknown = [n for n in names if n not in flown.values() or (n == ENVELOPE and not envelope)]
    return unknown[0] if unknown else names


def _run_sections(
    chosen: Sequence[Section], config: VehicleConfig, options: Options
) -> list[tuple[Section, SectionResult]] | None:
    """Each section's result, or None once one could not measure (said on stderr)."""
    try:
        return [(section, section.run(config, options)) for section in chosen]
    except AutopilotError as exc:
        print(f"autopilot-bench: {exc}", file=sys.stderr)
        return None


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        config = load_config(args.config)
    except ConfigError as exc:
        print(f"autopilot-bench: {exc}", file=sys.stderr)
        return 2
    names = benched(config, args.tuning)
    if isinstance(names, str):
        print(f"autopilot-bench: unknown tuning {names!r}", file=sys.stderr)
        return 2
    wanted = tuple(p for p in args.peers.split(",") if p)
    bad = [p for p in wanted if p not in PEERS]
    if bad:
        print(f"autopilot-bench: unknown peer {bad[0]!r} (known: cvxpy, dompc)", file=sys.stderr)
        return 2
    sections = args.section or list(SECTIONS)
    if "controller" in sections and (missing := _peer_missing(wanted)):
        print(f"autopilot-bench: {missing}", file=sys.stderr)
        return 2
    peers = wanted
    notes: list[str] = []  # a peer asked for and missing stops the bench above
    steps, peer_steps = (
        (QUICK_STEPS, QUICK_PEER_STEPS) if args.quick else (DEFAULT_STEPS, DEFAULT_PEER_STEPS)
    )
    steps = steps if args.steps is None else args.steps
    peer_steps = peer_steps if args.peer_steps is None else args.peer_steps
    if steps < 1 or peer_steps < 1:
        print("autopilot-bench: --steps and --peer-steps must be positive", file=sys.stderr)
        return 2
    if args.markdown is not None and not args.markdown.parent.is_dir():
        print(f"autopilot-bench: {args.markdown}: no such directory", file=sys.stderr)
        return 2
    load_s = QUICK_LOAD_S if args.quick else LOAD_S
    full = (steps, peer_steps) == (DEFAULT_STEPS, DEFAULT_PEER_STEPS)
    length = "quick" if args.quick else "full" if full else "chosen"
    options = Options(steps, min(peer_steps, steps), names, peers, load_s, length)
    command = shlex.join(["autopilot-bench", *(sys.argv[1:] if argv is None else argv)])

    started = datetime.now().astimezone()
    machine = bench_machine.machine()
    before = bench_machine.snapshot()
    repeats = (
        bench_machine.QUICK_CALIBRATION_REPEATS if args.quick else bench_machine.CALIBRATION_REPEATS
    )
    calibration = bench_machine.calibrate(repeats)
    chosen = [SECTIONS[name] for name in sections]
    results = _run_sections(chosen, config, options)
    if results is None:
        return 1
    load = bench_machine.load_between(before, bench_machine.snapshot())

    machine_line = {
        **machine.fields(),
        **bench_machine.calibration_fields(calibration),
        **load.fields(),
        "bench_wall_s": load.wall_s,
    }
    lines = [format_bench_line("machine", machine_line)]
    lines += [format_bench_line(kind, f) for _, r in results for kind, f in r.figures]
    print(lines[0])
    for _, result in results:
        print("\n".join(result.table))
    for note in [n for _, r in results for n in r.notes] + notes:
        print(note)
    print("\n".join(lines[1:]))
    if args.markdown is not None:
        run = Run(command, started, machine, calibration, load, options, results, notes, lines)
        args.markdown.write_text(render(run))
        print(f"autopilot-bench: wrote {args.markdown}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
