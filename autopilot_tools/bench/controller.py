"""Bench section "controller": the controller step, and the same QPs solved by the peers.

For each tuning (the paper's Table 2: Np = 60, 80, 100 with Nc = 8 and their own r_w):

1. the closed loop against the nonlinear SITL vehicle, timing every controller step (observer
   update + QP + eq. (3)) with the OSQP backend, then again with the DAQP backend;
2. the QPs of the OSQP run, rebuilt exactly from its run log (:mod:`autopilot_tools.bench.replay`),
   solved by DAQP cold for the exact optimum, and replayed in order to each solver: our two
   backends, CVXPY + OSQP and do-mpc (:mod:`autopilot_tools.bench.peers`). do-mpc, orders of
   magnitude slower per sample, gets the first ``peer_steps`` samples (the descent to 1 m and the
   start of the 1 → 3 m step, with limits active about as often as over the whole run).

Each row reports median, p99 and max of its timed call, the solver's own reported time, its
iterations, the largest first-move error against the exact optimum over the samples it solved, how
often a constraint is active at the exact optimum in those samples, and its median over our OSQP
controller step's median on the same samples ("× ours"; the controller step also runs the observer
and eq. (3), so the ratio is conservative for the peers' QP-only calls). The row ``osqp-public``
replays the same QPs through OSQP's public ``update``/``solve`` instead of the bound solver the OSQP
backend calls: the figure behind that choice (autopilot/core/control/qp_osqp.py).

A drag-aware tuning (``formulation: drag_aware``) gets one row instead: its controller step in
the same closed loop (Kalman filter, drag rollout, one or two DAQP solves, eq. (3)), and its
recorded QPs solved by DAQP cold for the first-move error; the peers solve the paper's QP only.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from importlib import import_module

import numpy as np
from numpy.typing import NDArray

from autopilot.config import VehicleConfig
from autopilot.config.control import SolverSettings, Tuning
from autopilot.core.control.controller import Controller
from autopilot.core.control.formulation import make_mpc
from autopilot.core.control.model import design_model
from autopilot.core.control.mpc import ConstrainedMPC, MpcProblem, Plan
from autopilot.core.control.qp import Vector
from autopilot.core.control.qp_osqp import OsqpSolver
from autopilot_tools.bench.peers import SolverFactory, backend_solver, cvxpy_solver, dompc_solver
from autopilot_tools.bench.replay import (
    Exact,
    Problem,
    RecordedRun,
    exact_solutions,
    first_move_error,
    record_closed_loop,
    repeated_tank_test,
    replay,
)
from autopilot_tools.bench.rows import Row
from sitl.closed_loop import closed_loop

PEERS = ("cvxpy", "dompc")


def _share(exact: Exact, count: int) -> float:
    return float(np.mean(exact.active_rows[:count] > 0))


def _loop_row(
    tuning: Tuning, name: str, backend: str, run: RecordedRun, exact: Exact, ours: float
) -> Row:
    return Row(
        kind="controller_step",
        tuning=tuning,
        tuning_name=name,
        solver=backend,
        timed="Controller.step",
        wall_us=run.step_us,
        own_us=run.own_us,
        iterations=np.array([s.iterations for s in run.samples], dtype=float),
        max_error_n=first_move_error(run.solver_moves(), exact),
        active_share=_share(exact, len(run.samples)),
        ratio=float(np.median(run.step_us)) / ours,
        failed=run.failed,
        extra={
            "cpu_median_us": float(np.median(run.step_cpu_us)),
            "cpu_p99_us": float(np.percentile(run.step_cpu_us, 99)),
            "first_on_bound_share": float(np.mean(exact.first_on_bound)),
        },
    )


def controller_rows(
    config: VehicleConfig,
    name: str,
    steps: int,
    peer_steps: int,
    peers: Sequence[str],
    progress: Callable[[str], None],
) -> list[Row]:
    """All rows for one tuning."""
    tuning = config.controller.tunings[name]
    if tuning.formulation == "drag_aware":
        return [drag_aware_row(config, name, steps, progress)]
    osqp_settings = dataclasses.replace(config.controller.solver, backend="osqp")
    daqp_settings = dataclasses.replace(config.controller.solver, backend="daqp")
    progress(f"{name}: closed loop, OSQP")
    run = record_closed_loop(config, tuning, steps, osqp_settings)
    progress(f"{name}: closed loop, DAQP")
    run_daqp = record_closed_loop(config, tuning, steps, daqp_settings)

    model = design_model(config.vehicle, config.controller.sample_time_s)

    def mpc_for(settings: SolverSettings) -> Callable[[], ConstrainedMPC]:
        return lambda: make_mpc(model, tuning, config.limits, settings)

    reference = MpcProblem(model, tuning, config.limits)  # the QP itself, for the peers
    progress(f"{name}: exact solutions (DAQP, cold)")
    exact = exact_solutions(reference, run.problems)
    exact_daqp = exact_solutions(reference, run_daqp.problems)
    ours = float(np.median(run.step_us))
    rows = [
        _loop_row(tuning, name, "osqp", run, exact, ours),
        _loop_row(tuning, name, "daqp", run_daqp, exact_daqp, ours),
    ]

    def public_osqp() -> ConstrainedMPC:
        problem = MpcProblem(model, tuning, config.limits)
        return ConstrainedMPC(problem, OsqpSolver(problem, osqp_settings, public=True))

    replays: list[tuple[str, str, SolverFactory, int]] = [
        ("osqp", "mpc.solve", backend_solver(mpc_for(osqp_settings)), steps),
        ("osqp-public", "mpc.solve", backend_solver(public_osqp), steps),
        ("daqp", "mpc.solve", backend_solver(mpc_for(daqp_settings)), steps),
    ]
    if "cvxpy" in peers:
        replays.append(
            ("cvxpy+osqp", "Problem.solve", cvxpy_solver(reference, osqp_settings), steps)
        )
    widened = np.zeros(0, dtype=bool)
    if "dompc" in peers:
        count = min(peer_steps, steps)
        widened = _widened_mask(reference, run, count)
        replays.append(("do-mpc+ipopt", "MPC.make_step", dompc_solver(reference), count))
    our_qp_us: NDArray[np.float64] | None = None
    for solver, timed, factory, count in replays:
        progress(f"{name}: replay {solver} ({count} QPs)")
        problems = run.problems[:count]
        result = replay(factory, problems)
        window = dataclasses.replace(
            exact,
            first_moves=exact.first_moves[:count],
            active_rows=exact.active_rows[:count],
            first_on_bound=exact.first_on_bound[:count],
        )
        firsts = result.first_moves
        extra: dict[str, object] = {}
        if our_qp_us is not None:
            # The same call on both sides: our ConstrainedMPC.solve against the peer's solve.
            extra["ratio_vs_our_qp"] = float(np.median(result.wall_us)) / float(
                np.median(our_qp_us[:count])
            )
        if solver == "osqp":
            # The recording is faithful if OSQP, replayed from a fresh setup, repeats the run
            # bit for bit (after a solve the loop did not accept, the warm starts part ways).
            differs = np.any(firsts != run.applied_du[:count], axis=1) & run.accepted[:count]
            extra["replay_identical"] = "yes" if not differs.any() else "no"
            extra["replay_differing_samples"] = int(np.sum(differs))
        if solver.startswith("do-mpc"):
            extra["widened_samples_left_out"] = int(np.sum(widened))
            firsts = firsts.copy()
            firsts[widened] = np.nan
        rows.append(
            Row(
                kind="qp_replay",
                tuning=tuning,
                tuning_name=name,
                solver=solver,
                timed=timed,
                wall_us=result.wall_us,
                own_us=result.own_us,
                iterations=result.iterations.astype(float),
                max_error_n=first_move_error(firsts, window),
                active_share=_share(exact, count),
                ratio=float(np.median(result.wall_us)) / float(np.median(run.step_us[:count])),
                failed=result.failed,
                extra=extra,
            )
        )
        if solver == "osqp":
            our_qp_us = result.wall_us
    return rows


def drag_aware_row(
    config: VehicleConfig, name: str, steps: int, progress: Callable[[str], None]
) -> Row:
    """The drag-aware controller step over the closed loop, and its QPs against DAQP cold."""
    tuning = config.controller.tunings[name]
    progress(f"{name}: closed loop, drag-aware (DAQP)")
    run = record_closed_loop(config, tuning, steps, config.controller.solver)
    progress(f"{name}: its QPs again, recorded, and DAQP cold on each")
    controller = Controller(config, tuning)
    problems: list[Problem] = []
    solve = controller.mpc.solve

    def spy(x: Vector, r: Vector, u_prev: Vector) -> Plan:
        problems.append(Problem(x.copy(), r.copy(), u_prev.copy()))
        return solve(x, r, u_prev)

    controller.mpc.solve = spy  # type: ignore[method-assign]
    mission = repeated_tank_test(steps, config.controller.sample_time_s)
    h = config.controller.sample_time_s
    for _ in closed_loop(config, mission, controller=controller, max_duration_s=steps * h):
        pass
    fresh = Controller(config, tuning).mpc
    problem = fresh.problem
    n = problem.n_variables
    errors, active, solved = [], [], []
    daqp = import_module("daqp")
    for p in problems:
        plan = fresh.solve(p.x, p.r, p.u_prev)
        q, lower, upper = (v.copy() for v in problem.qp_vectors(p.x, p.r, p.u_prev))
        exact, _, flag, _ = daqp.solve(problem.H, q, problem.constraints[n:], upper, lower)
        if flag != 1 or plan.du is None:
            solved.append(False)
            continue
        solved.append(True)
        first = problem.clip_move(exact[:2] - p.u_prev, p.u_prev)
        errors.append(float(np.max(np.abs(plan.du - first))))
        rows = problem.constraints @ exact
        active.append(bool(np.any((rows <= lower + 1e-6) | (rows >= upper - 1e-6))))
    return Row(
        kind="controller_step",
        tuning=tuning,
        tuning_name=name,
        solver="daqp",
        timed="Controller.step",
        wall_us=run.step_us,
        own_us=run.own_us,
        iterations=np.array([s.iterations for s in run.samples], dtype=float),
        max_error_n=max(errors) if errors else float("nan"),
        active_share=float(np.mean(active)) if active else float("nan"),
        ratio=1.0,
        failed=run.failed,
        extra={
            "formulation": "drag_aware",
            "cpu_median_us": float(np.median(run.step_cpu_us)),
            "cpu_p99_us": float(np.percentile(run.step_cpu_us, 99)),
            "qps": len(problems),
            "exact_unsolved": int(np.sum(~np.array(solved))),
        },
    )


def _widened_mask(mpc: MpcProblem, run: RecordedRun, count: int) -> NDArray[np.bool_]:
    """Samples whose amplitude bounds are widened (u(k−1) far outside (17)): not do-mpc's QP."""
    mask = np.zeros(count, dtype=bool)
    plain_low = np.tile(np.asarray(mpc.limits.u_min_n), mpc.tuning.nc)
    plain_high = np.tile(np.asarray(mpc.limits.u_max_n), mpc.tuning.nc)
    n = mpc.n_variables
    for k, p in enumerate(run.problems[:count]):
        _, lower, upper = mpc.qp_vectors(p.x, p.r, p.u_prev)
        tiled = np.tile(p.u_prev, mpc.tuning.nc)
        mask[k] = not (
            np.allclose(lower[n:], plain_low - tiled) and np.allclose(upper[n:], plain_high - tiled)
        )
    return mask
