"""``autopilot-sitl simulate`` and ``autopilot-sitl plot``: the offline closed loop and its figure.

``simulate`` loads the vehicle config and a YAML mission, flies the mission in-process with
:func:`sitl.closed_loop.closed_loop` (core controller against the nonlinear eqs. (1)–(2), no
network), writes the run log and prints the per-set-point summary beside the paper's figures.
``--fault KIND@T`` gives the vehicle the SITL's faults (not the link's); a run with one that
latches a failsafe goes on until the vehicle is at the surface, and says when it was.
Exit status: 0 when the mission completed, 1 when it did not within ``--max-duration-s``,
2 when a config or mission file (or an option) is bad — the message names file, line, key
and reason, and no run starts.

``plot`` draws Figs. 4–6 from a run log (:mod:`autopilot_tools.analysis.plot`), with the
limits of the config dashed.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from autopilot import cli
from autopilot.config import VehicleConfig, load_config
from autopilot.errors import ConfigError, MissionError
from autopilot.mavlink.mission_items import (
    MAV_MISSION_ACCEPTED,
    MissionItem,
    check_mission,
    setpoints,
)
from autopilot.resources import DEFAULT_CONFIG, resolve_mission
from autopilot.runlog import RunLogWriter, Sample, read_run_log
from autopilot_tools.analysis.summary import format_summary, summarise
from autopilot_tools.ground.missionfile import load_mission
from sitl.args import add_buoyancy_step_argument, non_negative_int, positive_float, with_overrides
from sitl.closed_loop import DEFAULT_MAX_DURATION_S, RunOutcome, closed_loop
from sitl.faults import LINK_KINDS, ON_SIGNAL, FaultSet, add_fault_arguments

EXIT_COMPLETE = 0
EXIT_INCOMPLETE = 1
EXIT_BAD_INPUT = 2


def add_simulate_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--mission",
        default="tank_test",
        help="mission file (YAML, .waypoints or .plan), or the name of a packaged one "
        "(default: tank_test, the paper's tank test)",
    )
    parser.add_argument("--out", required=True, help="run log to write (CSV)")
    parser.add_argument("--tuning", help="tuning of the config to fly (default: its active one)")
    parser.add_argument("--config", default=str(DEFAULT_CONFIG), help="vehicle config (YAML)")
    parser.add_argument(
        "--seed", type=non_negative_int, help="sensor noise seed (default: the config's)"
    )
    add_buoyancy_step_argument(parser)
    add_fault_arguments(parser)
    parser.add_argument(
        "--max-duration-s",
        type=positive_float,
        default=DEFAULT_MAX_DURATION_S,
        help=f"give up after this much simulated time (default {DEFAULT_MAX_DURATION_S:g} s)",
    )
    parser.add_argument("--plot", metavar="PNG", help="also draw Figs. 4–6 of the run here")


def add_plot_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_log", metavar="RUN.csv", help="run log written by simulate")
    parser.add_argument("--out", required=True, help="PNG to write")
    parser.add_argument("--title", help="figure title (for example the tuning)")
    parser.add_argument(
        "--config", default=str(DEFAULT_CONFIG), help="vehicle config whose limits are dashed"
    )


def figure_title(name: str, config: VehicleConfig) -> str:
    """The caption of Figs. 4–6: the tuning and its parameters."""
    t = config.controller.tunings[name]
    if t.drag_aware is not None:
        margin_mm = t.drag_aware.overshoot_margin_m * 1e3
        return (
            f"{name}: drag-aware, Np = {t.np}, {t.nc} blocks, r_w = {t.r_w:g}, "
            f"guard {margin_mm:g} mm"
        )
    return f"{name}: Np = {t.np}, Nc = {t.nc}, r_w = {t.r_w:g}, r_o = {t.r_o:g}"


def _fail(command: str, message: object) -> int:
    print(f"autopilot-sitl {command}: {message}", file=sys.stderr)
    return EXIT_BAD_INPUT


def _load(args: argparse.Namespace) -> tuple[VehicleConfig, tuple[MissionItem, ...]] | str:
    """Config and mission, checked; or the message saying why they cannot be flown."""
    try:
        config = load_config(args.config)
        mission = load_mission(resolve_mission(args.mission))
    except (ConfigError, MissionError) as exc:
        return str(exc)
    tank_m = config.simulator.tank_depth_m
    max_speed = config.vehicle.max_speed_m_s
    result, index = check_mission(mission, tank_m, max_speed)
    if result != MAV_MISSION_ACCEPTED:
        return (
            f"{args.mission}: setpoints.{index}: rejected (MAV_MISSION_RESULT {result}); "
            f"set-points must lie between the surface and the tank floor at {tank_m} m, "
            f"speeds within 0..{max_speed:g} m/s (vehicle.max_speed_m_s)"
        )
    faults = FaultSet(tuple(args.fault))
    link = sorted(set(faults.kinds()) & LINK_KINDS)
    if link:
        return f"--fault {link[0]}: a fault of the link, flown by the SITL process only"
    if any(math.isinf(f.time_s) for f in faults.faults):
        return f"--fault: no {ON_SIGNAL} offline: give the time, KIND@T"
    if args.tuning is not None and args.tuning not in config.controller.tunings:
        defined = ", ".join(config.controller.tunings)
        return f"--tuning: unknown tuning {args.tuning!r} in {args.config} (defined: {defined})"
    return with_overrides(config, args.seed, args.buoyancy_step), mission


def simulate(args: argparse.Namespace) -> int:
    if args.plot and (missing := cli.missing_extra("matplotlib", "plot", "--plot")):
        return _fail("simulate", missing)
    loaded = _load(args)
    if isinstance(loaded, str):
        return _fail("simulate", loaded)
    config, mission = loaded
    name = args.tuning if args.tuning is not None else config.controller.tuning
    tuning = config.controller.tunings[name]
    out = Path(args.out)
    outcome: list[RunOutcome] = []
    samples: list[Sample] = []
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        with open(out, "w", encoding="utf-8", newline="") as stream:
            writer = RunLogWriter(stream)
            run = closed_loop(
                config,
                mission,
                tuning,
                max_duration_s=args.max_duration_s,
                clock=time.perf_counter,
                outcome=outcome,
                faults=FaultSet(tuple(args.fault)),
                until_surface=bool(args.fault),
            )
            for sample in run:
                writer.write(sample)
                samples.append(sample)
    except OSError as exc:
        return _fail("simulate", f"{out}: cannot write the run log: {exc}")
    bands = {sp.seq: sp.band_m for sp in setpoints(mission)}
    print(format_summary(summarise(samples, config.limits, bands), name, tuning))
    if args.plot:
        try:
            from autopilot_tools.analysis.plot import write_png  # noqa: PLC0415 - matplotlib is the plot extra

            write_png(samples, args.plot, config.limits, figure_title(name, config))
        except OSError as exc:
            return _fail("simulate", f"{args.plot}: cannot write the plot: {exc}")
    result = outcome[0]
    if result.failsafe is not None:
        print(f"FAILSAFE {result.failsafe} latched at t = {result.failsafe_t_s:.1f} s")
    if not math.isnan(result.surfaced_t_s):
        print(f"at the surface (true depth) at t = {result.surfaced_t_s:.1f} s")
    status = "complete" if result.complete else "NOT complete"
    print(
        f"mission {status} after {result.duration_s:.1f} s ({result.samples} samples); "
        f"run log {out}" + (f", plot {args.plot}" if args.plot else "")
    )
    return EXIT_COMPLETE if result.complete else EXIT_INCOMPLETE


def plot(args: argparse.Namespace) -> int:
    if missing := cli.missing_extra("matplotlib", "plot", "plot"):
        return _fail("plot", missing)
    try:
        limits = load_config(args.config).limits
    except ConfigError as exc:
        return _fail("plot", exc)
    try:
        samples = list(read_run_log(args.run_log))
    except OSError as exc:
        return _fail("plot", f"{args.run_log}: cannot read: {exc}")
    except (ValueError, TypeError, KeyError) as exc:
        return _fail("plot", f"{args.run_log}: not a run log: {exc}")
    if not samples:
        return _fail("plot", f"{args.run_log}: the run log has no samples")
    try:
        from autopilot_tools.analysis.plot import write_png  # noqa: PLC0415 - matplotlib is the plot extra

        write_png(samples, args.out, limits, args.title)
    except OSError as exc:
        return _fail("plot", f"{args.out}: cannot write: {exc}")
    print(f"wrote {args.out}")
    return 0
