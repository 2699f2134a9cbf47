"""Benchmark of the controller step (observer update + QP + eq. (3)) in a closed loop.

Runs the paper's tank-test set-points, repeated until ``--steps`` samples, against the
nonlinear SITL vehicle in-process, for each tuning, and times every controller step with
``time.perf_counter``. Beside it: OSQP's own reported solve time for the same solves, the
iterations, and how often a constraint was active. Prints a table and one machine-readable
line per case::

    BENCH controller_step tuning=conservative np=100 nc=8 steps=… median_us=… p99_us=… …

Not part of the tests: timings depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import gc
import os
import platform
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import osqp
import scipy

from autopilot.config import DEFAULT_CONFIG, VehicleConfig, load_config
from autopilot.core.mission import MissionItem, waypoint
from autopilot.errors import ConfigError
from sitl.simulate import closed_loop

TANK_TEST_DEPTHS_M = (1.0, 3.0, 2.0)
ACTIVE_TOL_N = 1e-6


def machine_description() -> str:
    """CPU model, cores, Python and library versions: the context every figure needs."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (
        f'cpu="{cpu}" cores={os.cpu_count()} python={platform.python_version()} '
        f"numpy={np.__version__} scipy={scipy.__version__} osqp={osqp.__version__}"
    )


def repeated_tank_test(steps: int, sample_time_s: float) -> tuple[MissionItem, ...]:
    """Enough repetitions of 1 → 3 → 2 m (60 s holds) to last ``steps`` samples."""
    per_item_s = 80.0  # a transit plus the 60 s hold, comfortably
    count = int(steps * sample_time_s / per_item_s) + len(TANK_TEST_DEPTHS_M)
    depths = [TANK_TEST_DEPTHS_M[i % len(TANK_TEST_DEPTHS_M)] for i in range(count)]
    return tuple(waypoint(i, d, 60.0, 0.2) for i, d in enumerate(depths))


def percentile_summary(values_us: np.ndarray) -> dict[str, float]:
    return {
        "median_us": float(np.median(values_us)),
        "p99_us": float(np.percentile(values_us, 99)),
        "max_us": float(np.max(values_us)),
    }


def bench_controller_step(config: VehicleConfig, name: str, steps: int) -> dict[str, object]:
    tuning = config.controller.tunings[name]
    mission = repeated_tank_test(steps, config.controller.sample_time_s)
    # A short untimed run first, so that imports, caches and allocator warm-up are not counted.
    for _ in closed_loop(config, mission, tuning, max_duration_s=20.0):
        pass
    gc.collect()
    samples = list(
        closed_loop(
            config,
            mission,
            tuning,
            max_duration_s=steps * config.controller.sample_time_s,
            clock=time.perf_counter,
        )
    )
    step = np.array([s.step_us for s in samples])
    osqp_us = np.array([s.solve_us for s in samples])
    u = np.array([[s.u_front_n, s.u_rear_n] for s in samples])
    du = np.array([[s.du_front_n, s.du_rear_n] for s in samples])
    lim = config.limits
    on_limit = (
        np.isclose(u, lim.u_min_n, atol=ACTIVE_TOL_N)
        | np.isclose(u, lim.u_max_n, atol=ACTIVE_TOL_N)
        | np.isclose(du, lim.du_min_n, atol=ACTIVE_TOL_N)
        | np.isclose(du, lim.du_max_n, atol=ACTIVE_TOL_N)
    ).any(axis=1)
    failed = sum(s.solver_status != "solved" for s in samples)
    result: dict[str, object] = {
        "tuning": name,
        "np": tuning.np,
        "nc": tuning.nc,
        "steps": len(samples),
    }
    result.update(percentile_summary(step))
    result.update({f"osqp_{k}": v for k, v in percentile_summary(osqp_us).items()})
    result["iter_median"] = float(np.median([s.iterations for s in samples]))
    result["active_share"] = float(np.mean(on_limit))
    result["failed_solves"] = failed
    return result


def format_bench_line(kind: str, fields: dict[str, object]) -> str:
    def cell(value: object) -> str:
        return f"{value:.4g}" if isinstance(value, float) else str(value)

    parts = " ".join(f"{key}={cell(value)}" for key, value in fields.items())
    return f"BENCH {kind} {parts}"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="autopilot-bench", description=__doc__.split("\n")[0])
    parser.add_argument("--config", default=str(DEFAULT_CONFIG), help="vehicle config (YAML)")
    parser.add_argument("--steps", type=int, default=3000, help="closed-loop samples per tuning")
    parser.add_argument("--tuning", action="append", help="tuning to run (default: all)")
    args = parser.parse_args(argv)
    try:
        config = load_config(args.config)
    except ConfigError as exc:
        print(f"autopilot-bench: {exc}", file=sys.stderr)
        return 2
    names = args.tuning or list(config.controller.tunings)
    unknown = [n for n in names if n not in config.controller.tunings]
    if unknown:
        print(f"autopilot-bench: unknown tuning {unknown[0]!r}", file=sys.stderr)
        return 2
    print(f"BENCH machine {machine_description()}")
    rows = [bench_controller_step(config, name, args.steps) for name in names]
    header = f"{'tuning':<13}{'Np':>4}{'Nc':>4}{'steps':>7}{'median µs':>11}{'p99 µs':>9}"
    header += f"{'max µs':>9}{'OSQP med µs':>13}{'OSQP p99 µs':>13}{'iter':>6}{'on limit':>10}"
    print(header)
    for r in rows:
        print(
            f"{r['tuning']!s:<13}{r['np']:>4}{r['nc']:>4}{r['steps']:>7}{r['median_us']:>11.1f}"
            f"{r['p99_us']:>9.1f}{r['max_us']:>9.1f}{r['osqp_median_us']:>13.1f}"
            f"{r['osqp_p99_us']:>13.1f}{r['iter_median']:>6.0f}{r['active_share']:>9.0%}"
        )
    for r in rows:
        print(format_bench_line("controller_step", r))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
