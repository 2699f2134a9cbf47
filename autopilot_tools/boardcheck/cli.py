"""``autopilot-board-check URL``: listen to a board for a few seconds and judge it by docs/board.md.

    autopilot-board-check udpout:127.0.0.1:14560          # the SITL (autopilot-sitl), real time
    autopilot-board-check serial:/dev/ttyUSB0:115200      # a real board

For ``--idle-s`` it answers every sample with 0 rpm, for ``--commanded-s`` with ``--rpm`` on both
thrusters and for ``--reverse-s`` with minus that (the propellers turn, both ways: bench, tank,
or propellers off), then sends no commands for ``--silent-s`` and watches the ESC timeout stop
them; ``--rpm 0`` never spins them and skips the command rules. It never releases the
drop-weight. One line per rule; exit status 0 when every rule holds, 1 when any is broken, 2 for
a bad option, config or URL.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import statistics
import sys
from collections.abc import Sequence
from dataclasses import asdict

from autopilot import cli
from autopilot.config import load_config
from autopilot.errors import AutopilotError, ConfigError, LinkError
from autopilot.linkurl import parse_url
from autopilot.resources import DEFAULT_CONFIG
from autopilot_tools.boardcheck.rules import FAIL, Expectations, Recording, Verdict, check
from autopilot_tools.boardcheck.session import Plan, Session

EXIT_CONFORMS, EXIT_BROKEN, EXIT_BAD_INPUT = 0, 1, 2


def _seconds(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = cli.parser("autopilot-board-check", __doc__, details=True)
    parser.add_argument("url", help="the board's link: udpout:HOST:PORT, serial:/dev/DEVICE:BAUD …")
    parser.add_argument(
        "--config",
        default=str(DEFAULT_CONFIG),
        help="vehicle config (YAML)",
    )
    parser.add_argument("--rpm", type=float, default=800.0, help="test speed, both ways (0: none)")
    parser.add_argument(
        "--idle-s", type=_seconds, default=1.0, help="seconds answering every sample with 0 rpm"
    )
    parser.add_argument(
        "--commanded-s", type=_seconds, default=3.0, help="seconds answering with --rpm"
    )
    parser.add_argument(
        "--reverse-s", type=_seconds, default=2.0, help="seconds answering with minus --rpm"
    )
    parser.add_argument(
        "--silent-s",
        type=_seconds,
        default=2.0,
        help="seconds sending no command, to watch the ESC timeout stop the thrusters",
    )
    parser.add_argument(
        "--esc-timeout-s",
        type=_seconds,
        help="the board's ESC timeout (default: the config's simulator.thruster.command_timeout_s)",
    )
    parser.add_argument("--json", action="store_true", help="the verdicts as JSON lines")
    return parser


def report(verdicts: Sequence[Verdict], rec: Recording) -> list[str]:
    lines = [
        f"{v.status:4}  {v.rule:16} {v.measured}"
        + (f"  [{v.requirement}]" if v.requirement else "")
        for v in verdicts
    ]
    if rec.answer_delays_s:
        ms = sorted(1000.0 * d for d in rec.answer_delays_s)
        lines.append(
            f"info  checker answered {len(ms)} samples in p50 {statistics.median(ms):.2f} ms, "
            f"max {ms[-1]:.2f} ms after they arrived"
        )
    if rec.other_sources:
        lines.append(f"info  {rec.other_sources} board messages from a second source ignored")
    broken = [v.rule for v in verdicts if v.status == FAIL]
    lines.append(f"board breaks {', '.join(broken)}" if broken else "board conforms")
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        config = load_config(args.config)
        parse_url(args.url)
    except (ConfigError, LinkError) as exc:
        print(f"autopilot-board-check: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    max_rpm = config.thrusters.max_rpm
    if not (math.isfinite(args.rpm) and 0.0 <= args.rpm <= max_rpm):
        print(f"autopilot-board-check: --rpm must be within 0..{max_rpm:g}", file=sys.stderr)
        return EXIT_BAD_INPUT
    svc = config.service
    plan = Plan(
        args.idle_s,
        args.commanded_s,
        args.reverse_s,
        args.silent_s,
        args.rpm,
        max_rpm,
        svc.system_id,
        svc.component_id,
    )
    expectations = Expectations(
        sample_period_s=config.controller.sample_time_s,
        command_timeout_s=args.esc_timeout_s or config.simulator.thruster.command_timeout_s,
        max_rpm=max_rpm,
    )
    try:
        rec = asyncio.run(Session(args.url, plan).run())
    except (AutopilotError, OSError) as exc:
        print(f"autopilot-board-check: {args.url}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    verdicts = check(rec, expectations)
    if args.json:
        for v in verdicts:
            print(json.dumps(asdict(v)))
    else:
        print("\n".join(report(verdicts, rec)))
    return EXIT_BROKEN if any(v.status == FAIL for v in verdicts) else EXIT_CONFORMS
