"""DAQP, an exact dual active-set QP solver, behind :class:`autopilot.core.control.qp.QpSolver`.

Any :class:`autopilot.core.control.qp.QpProblem` (the paper's ``MpcProblem``, the drag-aware
``BlockedProblem``): its first ``n_variables`` constraint rows, the identity, go to DAQP as simple
bounds (for the paper's QP the Nc·m move bounds (18)), the rest as general constraints (the
Nc·m cumulative rows (17)).
DAQP factors H once at setup; a sample updates only the vectors and starts from the previous
working set (DAQP keeps it between solves), so a warm-started sample usually takes one or two
active-set iterations. The solution is exact up to DAQP's primal tolerance (1e-6 by default),
where OSQP's is exact up to its ADMM tolerance.

Failure is reported, never applied: only DAQP's exit flag 1 ("optimal") gives ``ok``. DAQP has
no wall-clock stop that this project relies on, so ``time_limit_s`` is checked against DAQP's
own solve time after the solve: a solve that took longer is reported as
``time_limit_reached`` and not applied, as OSQP's is. ``max_iter`` caps the active-set
iterations.

Why OSQP is still the default (``controller.solver.backend``). On the recorded closed loops of
``autopilot-bench`` DAQP is exact (first move within 1e-14 N of a cold DAQP solve, OSQP within
1e-5 N), its own solve takes about 1 µs against OSQP's 25–35 µs, its worst case over 5000
samples is 17 iterations, and the whole controller step costs about half of OSQP's. The figures
argue for DAQP. It is not the default for the paper's formulation because OSQP stops itself at
``time_limit_s`` while DAQP is checked afterwards; switching is one config line. The drag-aware
formulation (:mod:`autopilot.core.control.drag_aware`) uses DAQP by default (docs/model.md).
"""

from __future__ import annotations

import daqp
import numpy as np

from autopilot.config.control import SolverSettings
from autopilot.core.control.qp import SOLVED, QpProblem, QpResult, QpSolver, Vector
from autopilot.errors import SolverError

# DAQP exit flags (its api constants) mapped to the names a Plan reports; OSQP's names where
# the meaning is the same.
_EXIT_NAMES = {
    2: "solved_soft",
    1: SOLVED,
    -1: "primal_infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "max_iter_reached",
    -5: "non_convex",
    -6: "overdetermined_initial_set",
}
_OPTIMAL = 1


class DaqpSolver(QpSolver):
    """DAQP set up once on the problem's H and rows; solve once per sample."""

    def __init__(self, problem: QpProblem, settings: SolverSettings) -> None:
        self.settings = settings
        n_var = problem.n_variables
        simple = problem.constraints[:n_var]
        if not np.array_equal(simple, np.eye(n_var)):
            raise SolverError("DAQP needs the problem's first rows to be the simple bounds")
        if not hasattr(daqp, "Model"):  # the reusable workspace came after daqp 0.5
            raise SolverError("the DAQP backend needs daqp.Model (daqp 0.11 is known to work)")
        q, lower, upper = problem.initial_vectors()
        self._daqp = daqp.Model()
        # The bound vectors hold the simple bounds first, so only the general rows are in A.
        flag, _ = self._daqp.setup(problem.H, q, problem.constraints[n_var:], upper, lower)
        if flag < 0:
            raise SolverError(f"DAQP setup failed with exit flag {flag}")
        self._daqp.settings = {"iter_limit": settings.max_iter}
        self._time_limit_s = settings.time_limit_s

    def solve(self, q: Vector, lower: Vector, upper: Vector) -> QpResult:
        """Update the vectors and solve from the previous working set (DAQP keeps it)."""
        solver = self._daqp
        solver.update(f=q, bupper=upper, blower=lower)
        solution, _, exitflag, info = solver.solve()  # a fresh array on every solve: ours
        iterations = int(info["iterations"])
        solve_time = float(info["solve_time"])
        if exitflag != _OPTIMAL:
            name = _EXIT_NAMES.get(exitflag, f"daqp_exit_{exitflag}")
            return QpResult(name, None, iterations, solve_time)
        if solve_time > self._time_limit_s:
            return QpResult("time_limit_reached", None, iterations, solve_time)
        return QpResult(SOLVED, np.asarray(solution, dtype=float), iterations, solve_time)
