"""The targets the benchmarks are held to, and the controller's judged against its rows.

Every target keeps a 0.1 s control sample with a wide margin on a small vehicle computer. The
controller's are judged at Np = 100 (the paper's conservative tuning, its longest horizon) and at
each drag-aware tuning; each goal line carries its value, target and whether it is met.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from autopilot_tools.bench.rows import Row

ACCURACY_GOAL_N = 1e-3
"""The OSQP backend's first move within this of the exact optimum (DAQP solved cold)."""
GOAL_NP = 100
E2E_REAL_TIME_GOAL = 200
"""The lockstep tank test over MAVLink: at least this many simulated seconds per wall second."""
LOAD_P99_GOAL_MS = 5
"""Under a flood and a CPU hog: no sample missed, board-to-command lateness p99 within this."""
FOOTPRINT_RSS_GOAL_MB = 150
"""The daemon flying at 10 Hz: its resident set within this."""
FOOTPRINT_CPU_GOAL_PERCENT = 5
"""The daemon flying at 10 Hz: its share of one core within this."""
DRAG_AWARE_GOALS = (
    # (name, what it measures, target), at each drag-aware tuning: its step (a Kalman filter,
    # the drag rollout and one or two QPs) as fast at p99 as the paper's, and its first move
    # the exact optimum of the QP it poses.
    ("drag_aware_step_p99_us", "drag-aware controller step p99, µs", 150.0),
    ("drag_aware_first_move_error_n", "drag-aware first move vs exact, N", 1e-6),
)
ENVELOPE_GOAL = ("envelope_step_p99_us", "envelope controller step p99, µs")
"""At each speed the envelope is timed at: its step's p99 within the vehicle's budget for one
solve (``controller.solver.time_limit_s``, a fifth of the 0.1 s sample), since it builds and
solves its QP afresh every sample."""
GOALS = (
    # (name, what it measures, target, True when larger is better): the step well inside the
    # sample and exact where it matters, and faster than the usual ways of writing the MPC.
    ("step_median_us", "OSQP controller step median, µs", 50.0, False),
    ("step_p99_us", "OSQP controller step p99, µs", 150.0, False),
    ("first_move_error_n", "OSQP first move vs exact, N", ACCURACY_GOAL_N, False),
    ("dompc_ratio", "do-mpc median / ours", 300.0, True),
    ("cvxpy_ratio", "CVXPY median / ours", 30.0, True),
)


def drag_aware_goal_lines(rows: Sequence[Row]) -> list[dict[str, object]]:
    """The speed and accuracy goals at each drag-aware tuning."""
    lines: list[dict[str, object]] = []
    for row in rows:
        if row.extra.get("formulation") != "drag_aware":
            continue
        values = {
            "drag_aware_step_p99_us": float(np.percentile(row.wall_us, 99)),
            "drag_aware_first_move_error_n": row.max_error_n,
        }
        for key, words, target in DRAG_AWARE_GOALS:
            lines.append(_at_most(row, key, words, values[key], target))
    return lines


def goal_lines(rows: Sequence[Row]) -> list[dict[str, object]]:
    """The goals at Np = 100, each with its value and whether it is met."""
    at = [r for r in rows if r.tuning.np == GOAL_NP]
    if not at:
        return []
    loop = next(r for r in at if r.kind == "controller_step" and r.solver == "osqp")
    by_solver = {r.solver: r for r in at if r.kind == "qp_replay"}
    values: dict[str, float | None] = {
        "step_median_us": float(np.median(loop.wall_us)),
        "step_p99_us": float(np.percentile(loop.wall_us, 99)),
        "first_move_error_n": loop.max_error_n,
        "dompc_ratio": by_solver["do-mpc+ipopt"].ratio if "do-mpc+ipopt" in by_solver else None,
        "cvxpy_ratio": by_solver["cvxpy+osqp"].ratio if "cvxpy+osqp" in by_solver else None,
    }
    beside = {
        "dompc_ratio": by_solver.get("do-mpc+ipopt"),
        "cvxpy_ratio": by_solver.get("cvxpy+osqp"),
    }
    lines = []
    for key, words, target, larger_better in GOALS:
        value = values[key]
        if value is None:
            met = "not_run"
        elif larger_better:
            met = "yes" if value >= target else "no"
        else:
            met = "yes" if value <= target else "no"
        line: dict[str, object] = {
            "np": GOAL_NP,
            "name": key,
            "value": float("nan") if value is None else value,
            "target": target,
            "direction": ">=" if larger_better else "<=",
            "met": met,
            "what": words.replace(" ", "_"),
        }
        peer = beside.get(key)
        if peer is not None and "ratio_vs_our_qp" in peer.extra:
            line["value_vs_our_qp"] = peer.extra["ratio_vs_our_qp"]
        lines.append(line)
    return lines


def envelope_goal_lines(rows: Sequence[Row]) -> list[dict[str, object]]:
    """The envelope's step p99 against the solve budget, at each speed it was timed at."""
    lines: list[dict[str, object]] = []
    key, words = ENVELOPE_GOAL
    for row in rows:
        if row.extra.get("formulation") != "envelope":
            continue
        value = float(np.percentile(row.wall_us, 99))
        target = float(row.extra["budget_us"])  # type: ignore[arg-type]
        lines.append(_at_most(row, key, words, value, target))
    return lines


def _at_most(row: Row, key: str, words: str, value: float, target: float) -> dict[str, object]:
    """One goal line: ``value`` for ``row`` against an upper bound ``target``."""
    return {
        "tuning": row.tuning_name,
        "np": row.tuning.np,
        "name": key,
        "value": value,
        "target": target,
        "direction": "<=",
        "met": "yes" if value <= target else "no",
        "what": words.replace(" ", "_"),
    }
