"""OSQP (ADMM) as the :class:`~autopilot.core.control.qp.QpSolver` of an MPC's QP: set up once per
tuning, warm-started each sample with new q, l and u."""

from __future__ import annotations

import numpy as np
import osqp
import scipy.sparse as sp

from autopilot.config.control import SolverSettings
from autopilot.core.control.qp import SOLVED, QpProblem, QpResult, QpSolver, Vector
from autopilot.errors import SolverError

OSQP_STATUS_NAMES = {
    osqp.SolverStatus.OSQP_SOLVED: SOLVED,
    osqp.SolverStatus.OSQP_SOLVED_INACCURATE: "solved_inaccurate",
    osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE: "primal_infeasible",
    osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE: "primal_infeasible_inaccurate",
    osqp.SolverStatus.OSQP_DUAL_INFEASIBLE: "dual_infeasible",
    osqp.SolverStatus.OSQP_DUAL_INFEASIBLE_INACCURATE: "dual_infeasible_inaccurate",
    osqp.SolverStatus.OSQP_MAX_ITER_REACHED: "max_iter_reached",
    osqp.SolverStatus.OSQP_TIME_LIMIT_REACHED: "time_limit_reached",
    osqp.SolverStatus.OSQP_NON_CVX: "non_convex",
    osqp.SolverStatus.OSQP_SIGINT: "interrupted",
    osqp.SolverStatus.OSQP_UNSOLVED: "unsolved",
}
"""OSQP's own status constants (``osqp.SolverStatus``) and the names a Plan reports."""
OSQP_SETTINGS = {"check_termination": 10, "check_dualgap": False}
"""OSQP settings fixed for this problem class, beside the configured ones (see ConstrainedMPC)."""


class OsqpSolver(QpSolver):
    """OSQP (ADMM), set up once with the configured tolerances; per sample only q, l and u.

    ``public`` chooses the path of a sample. OSQP's public ``update``/``solve`` cost more than
    the solve itself on this small QP (``update`` clips l and u against OSQP_INFTY, looking the
    constant up on every call; ``solve`` copies every info field into a new namespace), so by
    default a sample calls the same two methods on the bound C++ solver that the public ones
    wrap. Both give the same solutions bit for bit (``tests/unit/test_mpc.py``); what the public
    path costs is the row ``osqp-public`` beside ``osqp`` in ``autopilot-bench --section
    controller`` (docs/benchmarks.md). The status is OSQP's own ``SolverStatus`` either way.
    """

    def __init__(self, problem: QpProblem, settings: SolverSettings, public: bool = False) -> None:
        self.settings = settings
        _, lower, upper = problem.initial_vectors()
        self._solver = osqp.OSQP()
        try:
            self._solver.setup(
                sp.csc_matrix(np.triu(problem.H)),
                np.zeros(problem.n_variables),
                sp.csc_matrix(problem.constraints),
                lower,
                upper,
                verbose=False,
                eps_abs=settings.eps_abs,
                eps_rel=settings.eps_rel,
                max_iter=settings.max_iter,
                time_limit=settings.time_limit_s,
                # Polishing stays off: OSQP 1.x prints "Polishing not needed" on stdout whenever
                # no bound is active, whatever `verbose` says (osqp/osqp#785), and it can accept a
                # polished point far outside tolerance (osqp/osqp#790). Tight ADMM tolerances
                # give the 1e-3 N first-move accuracy instead (tests/unit/test_mpc.py shows it).
                polishing=False,
                warm_starting=True,
                # OSQP_SETTINGS: termination is checked every 10 iterations instead of OSQP's 25:
                # a warm-started sample converges after a few tens of iterations at 1e-6, and
                # checked every 25 a solve that has converged at 30 runs on to 50. The extra
                # duality-gap criterion of OSQP 1.x is off: the primal and dual residuals at 1e-6
                # already hold the first move within 1e-5 N of the exact optimum, and the gap
                # costs a pass over the data at every check. The iterations and OSQP's own solve
                # time per tuning: docs/benchmarks.md.
                **OSQP_SETTINGS,
            )
        except Exception as exc:  # osqp raises ValueError or its own OSQPException
            raise SolverError(f"OSQP setup failed: {exc}") from exc
        self._bound = None if public else getattr(self._solver, "_solver", None)
        """The C++ solver that osqp.OSQP wraps (osqp 1.x), or None: the public path."""

    def solve(self, q: Vector, lower: Vector, upper: Vector) -> QpResult:
        """Update the vectors, solve warm from the last solution (see the class for the path)."""
        bound = self._bound
        if bound is not None:
            bound.update_data_vec(q, lower, upper)  # what OSQP.update calls
            bound.solve()
            info = bound.info
            solution = bound.solution.x  # a fresh array on every access: ours to keep
        else:
            self._solver.update(q=q, l=lower, u=upper)
            result = self._solver.solve(raise_error=False)
            info, solution = result.info, np.array(result.x, dtype=float)
        status = info.status_val  # SolverStatus is an IntEnum: either compares with it
        iterations, solve_time = int(info.iter), float(info.solve_time)
        if status != osqp.SolverStatus.OSQP_SOLVED:
            name = OSQP_STATUS_NAMES.get(status, f"osqp_status_{status}")
            return QpResult(name, None, iterations, solve_time)
        return QpResult(SOLVED, solution, iterations, solve_time)
