"""``autopilot-sitl identify``: fit the vehicle's model to logged runs and write it as config.

    autopilot-sitl identify RUN.csv FLIGHT.tlog … --config configs/delphin2.yaml \\
        --out fitted.yaml [--config-out vehicle.yaml] [--plot fit.png] [--ballast FILE:DN]

Prints every fitted value with its 95 % interval, as a parameter of the motion and as the config
key it becomes, and the residuals per channel. Exit status 0: fitted and written; 1: the fit did
not converge (the fragment is not written; the plot is, to see why); 2: a bad option, config or
log, named with the reason.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path

from autopilot import cli
from autopilot.config import VehicleConfig, load_config
from autopilot.errors import AutopilotError, ConfigError
from autopilot.resources import DEFAULT_CONFIG
from autopilot_tools.identify import FitOptions, IdentifyError
from autopilot_tools.identify.logs import Run, read_runs
from sitl.args import positive_float

EXIT_OK = 0
EXIT_NOT_CONVERGED = 1
EXIT_BAD_INPUT = 2


def ballast(text: str) -> tuple[str, float]:
    """``FILE:DN``: the run in FILE was flown with B − W larger by DN newtons (a known weight
    of DN/g kg taken off, or −DN/g kg hung on at the CG)."""
    path, sep, value = text.rpartition(":")
    try:
        change = float(value) if sep and path else math.nan
    except ValueError:
        change = math.nan
    if not math.isfinite(change):
        raise argparse.ArgumentTypeError(f"expected FILE:DN such as run2.csv:-1.96, got {text!r}")
    return path, change


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("logs", nargs="+", metavar="RUN.csv|FLIGHT.tlog", help="logged runs")
    parser.add_argument("--config", default=str(DEFAULT_CONFIG), help="base vehicle config")
    parser.add_argument("--out", required=True, help="config fragment to write (YAML)")
    parser.add_argument(
        "--config-out", help="also write the base config with the fitted sections (YAML)"
    )
    parser.add_argument("--plot", metavar="PNG", help="measured against re-simulated")
    parser.add_argument(
        "--ballast",
        type=ballast,
        action="append",
        default=[],
        metavar="FILE:DN",
        help="a run flown with B − W changed by a known DN N: a known force, so K_T is fitted",
    )
    parser.add_argument(
        "--thrust",
        choices=("auto", "measured", "commanded"),
        default="auto",
        help="thrust from ESC rpm (tlog) or from commands through the ESC model (default: "
        "measured where logged)",
    )
    defaults = FitOptions()
    parser.add_argument(
        "--segment-s",
        type=positive_float,
        default=defaults.segment_s,
        help=f"longest stretch simulated from one initial state (default {defaults.segment_s:g})",
    )
    parser.add_argument(
        "--surface-margin-m",
        type=positive_float,
        default=defaults.surface_margin_m,
        help=f"leave out samples shallower (default {defaults.surface_margin_m:g} m)",
    )
    parser.add_argument(
        "--no-pitch-offset", action="store_true", help="hold the pitch sensor's offset at 0"
    )
    parser.add_argument(
        "--keep-design-damping",
        action="store_true",
        help="write the config's k_z, k_q (the MPC's linear damping), not the fitted ones",
    )


def _load_runs(args: argparse.Namespace, config: VehicleConfig) -> list[Run]:
    seen: dict[Path, str] = {}
    for name in args.logs:
        real = Path(name).resolve()
        if real in seen:
            raise IdentifyError(f"{name}: the same log as {seen[real]}; it would count twice")
        seen[real] = name
    changes = {str(Path(p)): dn for p, dn in args.ballast}
    unknown = sorted(set(changes) - {str(Path(p)) for p in args.logs})
    if unknown:
        raise IdentifyError(f"--ballast names {unknown[0]}, which is not one of the logs")
    runs = []
    for name in args.logs:
        for run in read_runs(Path(name), config):
            runs.append(dataclasses.replace(run, ballast_n=changes.get(str(Path(name)), 0.0)))
    return runs


def identify(args: argparse.Namespace) -> int:
    # scipy and matplotlib load here, not with ``autopilot-sitl run``'s argument parser.
    from autopilot_tools.identify.fit import fit  # noqa: PLC0415
    from autopilot_tools.identify.fragment import (  # noqa: PLC0415
        fragment_text,
        key_comments,
        write_outputs,
    )
    from autopilot_tools.identify.report import (  # noqa: PLC0415
        config_table,
        config_values,
        physical_table,
        residual_table,
        summary,
    )

    if args.plot and (missing := cli.missing_extra("matplotlib", "plot", "--plot")):
        print(f"autopilot-sitl identify: {missing}", file=sys.stderr)
        return EXIT_BAD_INPUT
    started = time.perf_counter()
    try:
        config = load_config(args.config)
        runs = _load_runs(args, config)
        options = FitOptions(
            segment_s=args.segment_s,
            surface_margin_m=args.surface_margin_m,
            thrust=args.thrust,
            fit_pitch_offset=not args.no_pitch_offset,
        )
        result = fit(runs, config, options)
    except (IdentifyError, ConfigError) as exc:
        print(f"autopilot-sitl identify: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    converged = not result.message.startswith("The maximum number")
    vehicle, thrusters, derived = config_values(result, config, args.keep_design_damping)
    for line in summary(result):
        print(line)
    print("\nparameters of eqs. (1)-(3):")
    print("\n".join(physical_table(result)))
    print("\nas config:")
    print("\n".join(config_table(derived)))
    print("\nresiduals (measured minus re-simulated):")
    print("\n".join(residual_table(result)))
    if args.plot:
        from autopilot_tools.identify.plot import write_png  # noqa: PLC0415 - matplotlib is optional

        write_png(result, args.plot, f"identified from {len(runs)} runs")
        print(f"\nplot {args.plot}")
    if not converged:
        print("autopilot-sitl identify: the fit did not converge; nothing written", file=sys.stderr)
        return EXIT_NOT_CONVERGED
    header = [
        f"Fitted by autopilot-sitl identify from {', '.join(args.logs)}",
        f"on {time.strftime('%Y-%m-%d %H:%M')}, base config {args.config}.",
        "Residual RMS: "
        + ", ".join(
            f"{c.name} {c.residual_rms:.3g} (noise {c.noise_floor:.3g})" for c in result.channels
        ),
        "Paste both sections over the config's own (or use --config-out).",
    ]
    comments = key_comments(Path(args.config).read_text(encoding="utf-8"))
    text = fragment_text(vehicle, thrusters, derived, Path(args.config).name, header, comments)
    try:
        write_outputs(
            text,
            Path(args.out),
            Path(args.config),
            Path(args.config_out) if args.config_out else None,
        )
    except (AutopilotError, OSError) as exc:
        print(f"autopilot-sitl identify: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(f"\nwrote {args.out}" + (f" and {args.config_out}" if args.config_out else ""))
    print(f"done in {time.perf_counter() - started:.1f} s")
    return EXIT_OK
