"""The solvers the benchmark replays the recorded QPs to: ours, CVXPY + OSQP, and do-mpc.

Each ``*_solver`` returns a factory of fresh solvers (see
:func:`autopilot_tools.bench.replay.replay`);
a solver maps one recorded :class:`Problem` to an :class:`Outcome` and is timed around that call
only. What each one times:

* **ours** — ``ConstrainedMPC.solve`` of the OSQP or DAQP backend: the QP vectors, the solve, the
  first-move clip and the Plan, exactly what the controller calls.
* **CVXPY + OSQP** — ``problem.solve`` of the same QP, min ½ zᵀHz + qᵀz s.t. l ≤ A z ≤ u, with
  q, l and u as CVXPY Parameters (DPP: the problem is compiled once and each solve re-uses OSQP's
  workspace warm). OSQP gets our settings (tolerances, no polishing, the termination settings of
  :data:`autopilot.core.control.qp_osqp.OSQP_SETTINGS`), so the difference is CVXPY's own cost.
  CVXPY splits the two-sided rows into 64 one-sided ones, so OSQP's iterations may differ. Setting
  the Parameter values is outside the timed call.
* **do-mpc** — ``MPC.make_step`` on the same MPC written the way do-mpc is used: a discrete
  model with the augmented state (8)–(9) plus u as a state bounded by (17), Δu as the input
  bounded by (18), the same horizon Np and weights, stage cost ‖y − r‖²_Q + r_w‖Δu‖² and
  terminal cost ‖y − r‖²_Q (the stage cost of x(k) is a constant). do-mpc has no control
  horizon, so a time-varying 0/1 mask multiplies Δu in the dynamics after move Nc: those moves
  have no effect, their r_w cost makes them 0, and the optimum over the first Nc moves is the
  same QP's. IPOPT (MUMPS) with do-mpc's defaults, output silenced. do-mpc's state bounds
  apply from x(k+1) on, which equals our amplitude rows unless u(k−1) is outside (17) by more
  than one rate step (our widened bounds); such samples are counted and left out.

The peers are optional benchmark extras, imported by these functions when called, never by the
runtime package, and used untyped.
"""

from __future__ import annotations

import contextlib
import io
import time
import warnings
from collections.abc import Callable
from importlib import import_module
from typing import Any

import numpy as np

from autopilot.config.control import SolverSettings
from autopilot.core.control.mpc import ConstrainedMPC, MpcProblem
from autopilot.core.control.qp import Vector
from autopilot.core.control.qp_osqp import OSQP_SETTINGS
from autopilot_tools.bench.replay import Outcome, Problem, SolveFn

SolverFactory = Callable[[], SolveFn]


def backend_solver(make_mpc: Callable[[], ConstrainedMPC]) -> SolverFactory:
    """One of our backends, through the same ``solve`` the controller calls."""

    def make() -> SolveFn:
        mpc = make_mpc()

        def solve(p: Problem) -> Outcome:
            plan = mpc.solve(p.x, p.r, p.u_prev)
            return Outcome(plan.du, plan.solve_time_s, plan.iterations)

        return solve

    return make


def _peer(module: str) -> Any:
    """Import an optional benchmark extra; their APIs are used untyped."""
    with warnings.catch_warnings():
        # do-mpc warns on import about its optional features (ONNX, OPC UA, PyTorch).
        warnings.simplefilter("ignore", UserWarning)
        return import_module(module)


def cvxpy_solver(mpc: MpcProblem, settings: SolverSettings) -> SolverFactory:
    """The same QP in CVXPY with Parameters for q, l, u, solved by OSQP with our settings."""
    cp = _peer("cvxpy")
    n = mpc.n_variables
    rows = mpc.constraints.shape[0]
    options: dict[str, Any] = {
        "eps_abs": settings.eps_abs,
        "eps_rel": settings.eps_rel,
        "max_iter": settings.max_iter,
        "time_limit": settings.time_limit_s,
        "polishing": False,
        **OSQP_SETTINGS,
    }

    def make() -> SolveFn:
        z = cp.Variable(n)
        q, lower, upper = cp.Parameter(n), cp.Parameter(rows), cp.Parameter(rows)
        A = mpc.constraints
        problem = cp.Problem(
            cp.Minimize(0.5 * cp.quad_form(z, cp.psd_wrap(mpc.H)) + q @ z),
            [A @ z >= lower, A @ z <= upper],
        )
        m = mpc.n_inputs

        def solve(p: Problem) -> Outcome:
            q.value, lower.value, upper.value = mpc.qp_vectors(p.x, p.r, p.u_prev)
            started = time.perf_counter()
            problem.solve(solver=cp.OSQP, warm_start=True, **options)
            elapsed = time.perf_counter() - started
            stats = problem.solver_stats
            own = float(stats.solve_time) if stats and stats.solve_time else float("nan")
            iters = int(stats.num_iters or 0) if stats else 0
            if problem.status != cp.OPTIMAL or z.value is None:
                return Outcome(None, own, iters, elapsed)
            return Outcome(np.array(z.value[:m]), own, iters, elapsed)

        return solve

    return make


def _dompc_controller(mpc: MpcProblem) -> tuple[Any, dict[str, Vector]]:
    """do-mpc's MPC for the tuning of ``mpc`` and the dict its set-point is read from."""
    casadi, do_mpc = _peer("casadi"), _peer("do_mpc")
    tuning, limits, model = mpc.tuning, mpc.limits, mpc.model
    dm = do_mpc.model.Model("discrete", "SX")
    x = dm.set_variable("_x", "x", shape=(model.n_states, 1))
    u = dm.set_variable("_x", "u", shape=(model.n_inputs, 1))
    du = dm.set_variable("_u", "du", shape=(model.n_inputs, 1))
    mask = dm.set_variable("_tvp", "mask")
    ref = dm.set_variable("_tvp", "ref", shape=(model.n_outputs, 1))
    dm.set_rhs("x", casadi.DM(model.A) @ x + casadi.DM(model.B) @ (mask * du))
    dm.set_rhs("u", u + mask * du)
    dm.setup()
    error = casadi.DM(model.C) @ x - ref
    tracking = error.T @ casadi.DM(np.diag(tuning.output_weights)) @ error
    controller = do_mpc.controller.MPC(dm)
    controller.settings.n_horizon = tuning.np
    controller.settings.t_step = model.dt_s
    controller.settings.store_full_solution = False
    controller.settings.supress_ipopt_output()
    controller.settings.nlpsol_opts["record_time"] = True  # IPOPT's own wall time
    controller.set_objective(lterm=tracking + tuning.r_w * (du.T @ du), mterm=tracking)
    # do-mpc's rterm penalises changes of its input, here Δu(k) − Δu(k−1): not in (14). Set to
    # zero explicitly, or do-mpc warns and sleeps 2 s in setup.
    controller.set_rterm(du=0.0)
    controller.bounds["lower", "_u", "du"] = np.array(limits.du_min_n)
    controller.bounds["upper", "_u", "du"] = np.array(limits.du_max_n)
    controller.bounds["lower", "_x", "u"] = np.array(limits.u_min_n)
    controller.bounds["upper", "_x", "u"] = np.array(limits.u_max_n)
    template = controller.get_tvp_template()
    for k in range(tuning.np + 1):
        template["_tvp", k, "mask"] = 1.0 if k < tuning.nc else 0.0
    current = {"r": np.zeros(model.n_outputs)}

    def tvp(_t_now: float) -> Any:
        for k in range(tuning.np + 1):
            template["_tvp", k, "ref"] = current["r"]
        return template

    controller.set_tvp_fun(tvp)
    with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
        # CasADi 3.8 warns once about numpy interop inside do-mpc; not ours to fix.
        warnings.simplefilter("ignore", FutureWarning)
        controller.setup()
    return controller, current


def dompc_solver(mpc: MpcProblem) -> SolverFactory:
    """The same MPC in do-mpc (CasADi + IPOPT): Δu input, u a bounded state, model (8)–(9)."""

    def make() -> SolveFn:
        controller, current = _dompc_controller(mpc)
        initialised = False

        def solve(p: Problem) -> Outcome:
            nonlocal initialised
            x0 = np.concatenate([p.x, p.u_prev])
            current["r"] = p.r
            if not initialised:
                controller.x0 = x0
                controller.set_initial_guess()
                initialised = True
            started = time.perf_counter()
            first = controller.make_step(x0)
            elapsed = time.perf_counter() - started
            stats = controller.solver_stats
            own = float(stats.get("t_wall_total", float("nan")))
            iters = int(stats.get("iter_count", 0))
            if not stats.get("success", False):
                return Outcome(None, own, iters, elapsed)
            return Outcome(np.asarray(first, dtype=float).ravel(), own, iters, elapsed)

        return solve

    return make
