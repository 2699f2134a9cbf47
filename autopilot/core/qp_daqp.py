"""The constrained MPC of section 3 solved by DAQP, an exact dual active-set QP solver.

Same QP as :class:`autopilot.core.mpc.ConstrainedMPC` (``MpcProblem`` builds it): the Nc·m move
bounds (18) go to DAQP as simple bounds, the Nc·m cumulative rows (17) as general constraints.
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
argue for DAQP. It is not the default only because daqp is a test and bench extra, not a runtime
dependency, and because OSQP stops itself at ``time_limit_s`` while DAQP is checked afterwards.
Making it the default is one config line once daqp is in the runtime dependencies.
"""

from __future__ import annotations

import math

import daqp
import numpy as np

from autopilot.config import Limits, SolverSettings, Tuning
from autopilot.core.model import StateSpace
from autopilot.core.mpc import MpcProblem, Plan, Vector
from autopilot.errors import SolverError

# DAQP exit flags (its api constants) mapped to the names a Plan reports; OSQP's names where
# the meaning is the same.
_EXIT_NAMES = {
    2: "solved_soft",
    1: "solved",
    -1: "primal_infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "max_iter_reached",
    -5: "non_convex",
    -6: "overdetermined_initial_set",
}
_OPTIMAL = 1


class DaqpMPC(MpcProblem):
    """The constrained MPC solved by DAQP, set up once; solve once per sample."""

    def __init__(
        self, model: StateSpace, tuning: Tuning, limits: Limits, settings: SolverSettings
    ) -> None:
        super().__init__(model, tuning, limits)
        self.settings = settings
        n_var = self.n_variables
        if not hasattr(daqp, "Model"):  # the reusable workspace came after daqp 0.5
            raise SolverError("the DAQP backend needs daqp.Model (daqp 0.11 is known to work)")
        self._daqp = daqp.Model()
        # The bound vectors hold the simple bounds first, so only the cumulative rows are in A.
        flag, _ = self._daqp.setup(
            self.H, self._q, self.constraints[n_var:], self._upper, self._lower
        )
        if flag < 0:
            raise SolverError(f"DAQP setup failed with exit flag {flag}")
        self._daqp.settings = {"iter_limit": settings.max_iter}
        self._time_limit_s = settings.time_limit_s

    def solve(self, x: Vector, r: Vector, u_prev: Vector) -> Plan:
        """Solve the QP for estimate x(k), set-point r(k) = (depth, pitch) and u(k−1)."""
        q, lower, upper = self.qp_vectors(x, r, u_prev)
        solver = self._daqp
        solver.update(f=q, bupper=upper, blower=lower)
        solution, _, exitflag, info = solver.solve()  # a fresh array on every solve: ours
        iterations = int(info["iterations"])
        solve_time = float(info["solve_time"])
        if exitflag != _OPTIMAL:
            name = _EXIT_NAMES.get(exitflag, f"daqp_exit_{exitflag}")
            return Plan(False, name, None, None, iterations, solve_time)
        if solve_time > self._time_limit_s:
            return Plan(False, "time_limit_reached", None, None, iterations, solve_time)
        if not math.isfinite(solution @ solution):
            return Plan(False, "non_finite_solution", None, None, iterations, solve_time)
        moves = np.asarray(solution, dtype=float).reshape(self.tuning.nc, self.n_inputs)
        return Plan(True, "solved", self.clip_move(solution, u_prev), moves, iterations, solve_time)
