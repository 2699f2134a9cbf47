"""``autopilot-sitl``: the simulated vehicle (default), the offline closed loop, and plots.

autopilot-sitl [run] [options]        the MAVLink SITL vehicle (sitl/board.py)
autopilot-sitl simulate …             the offline closed loop (offline.py)
autopilot-sitl plot RUN.csv …         Figs. 4–6 from a run log (offline.py)
autopilot-sitl sweep CAMPAIGN.yaml …  a campaign of offline runs (campaigns/sweep.py)
autopilot-sitl identify LOG … --out F  fit the model to logged runs (identify/cli.py)
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from autopilot import cli
from autopilot_tools import offline
from autopilot_tools.campaigns import sweep as campaign
from autopilot_tools.identify import cli as identification
from sitl import board as endpoint

SUBCOMMANDS = ("run", "simulate", "plot", "sweep", "identify")


def build_parser() -> argparse.ArgumentParser:
    parser = cli.parser("autopilot-sitl", __doc__, details=True)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    run_help = "the MAVLink SITL vehicle (the default command)"
    endpoint.add_arguments(cli.subcommand(sub, "run", run_help, endpoint.__doc__))
    simulate = cli.subcommand(sub, "simulate", "the offline closed loop", offline.__doc__)
    offline.add_simulate_arguments(simulate)
    offline.add_plot_arguments(cli.subcommand(sub, "plot", "draw Figs. 4-6 from a run log"))
    sweep = cli.subcommand(sub, "sweep", "run a campaign of offline runs", campaign.__doc__)
    campaign.add_arguments(sweep)
    identify_help = "fit the model to logged runs, write it as config"
    identify = cli.subcommand(sub, "identify", identify_help, identification.__doc__)
    identification.add_arguments(identify)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    if not args_list or args_list[0] not in (*SUBCOMMANDS, "-h", "--help", "--version"):
        args_list.insert(0, "run")
    args = build_parser().parse_args(args_list)
    handlers: dict[str, Callable[[argparse.Namespace], int]] = {
        "run": endpoint.run,
        "simulate": offline.simulate,
        "plot": offline.plot,
        "sweep": campaign.sweep,
        "identify": identification.identify,
    }
    return handlers[args.command](args)


if __name__ == "__main__":
    raise SystemExit(main())
