"""Constrained receding-horizon MPC of section 3: prediction (12)–(13), cost (14), limits (17)–(18).

The decision variable is ΔU of (10), Nc moves of m = 2 thrusters, move-major:
ΔU = [Δu_f(k), Δu_r(k), Δu_f(k+1), Δu_r(k+1), …]. With Q = diag(output weights) repeated
over the horizon, cost (14) is, up to a constant,

    J = ½ ΔUᵀ H ΔU + ΔUᵀ (G_x x(k) − G_r r(k)),
    H = 2(Φᵀ Q Φ + R̄),  G_x = 2 Φᵀ Q F,  G_r = 2 Φᵀ Q S,

where S stacks Np identity blocks (R_s = S r). The constraints hold on every move j = 0…Nc−1 of
the horizon and per thruster:

* rate (18): Δu_min ≤ Δu(k+j) ≤ Δu_max — a box on ΔU;
* amplitude (17): u_min ≤ u(k−1) + Σ_{i≤j} Δu(k+i) ≤ u_max — a lower-triangular block.

When u(k−1) lies outside [u_min, u_max] (start-up from rest, or limits changed at run time)
the amplitude bounds of move j are widened to what the rate limit can reach,
lo_j = min(u_min, u(k−1) + (j+1)Δu_max) and hi_j = max(u_max, u(k−1) + (j+1)Δu_min),
so the QP stays feasible and u slews back inside at the maximum allowed rate.

Three parts, so that another formulation (:mod:`autopilot.core.control.drag_aware`) can reuse
the rest:

* :class:`MpcProblem` builds the QP of one tuning and one set of limits, H and the constraint
  rows once, the vectors q, l, u per sample; it knows nothing of solvers;
* :class:`~autopilot.core.control.qp.QpSolver` is any solver of a QP of that shape, set up once,
  given new vectors per sample: :class:`autopilot.core.control.qp_osqp.OsqpSolver`,
  :class:`autopilot.core.control.qp_daqp.DaqpSolver`;
* :class:`ConstrainedMPC` puts a problem and a solver together and turns each solve into a
  :class:`Plan`.

OSQP is set up once per tuning; a sample changes only q, l and u and warm-starts from the
previous solution. The first move is accepted only when the solver reports "solved"; anything
else comes back as a :class:`Plan` with ``ok = False`` for the caller to handle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from autopilot.config.control import Limits, Tuning
from autopilot.core.control.model import StateSpace
from autopilot.core.control.qp import SOLVED, QpProblem, QpSolver, Vector
from autopilot.errors import ModelError


@dataclass(frozen=True)
class Plan:
    """One solve of the QP. ``du`` and ``moves`` are None unless ``ok``."""

    ok: bool
    status: str
    du: Vector | None
    """The first move Δu(k), per thruster (front, rear), N."""
    moves: NDArray[np.float64] | None
    """All Nc planned moves, shape (Nc, 2), N; row 0 is ``du``."""
    iterations: int
    solve_time_s: float
    """The solver's own solve time."""


def prediction_matrices(model: StateSpace, np_: int, nc: int) -> tuple[NDArray[Any], NDArray[Any]]:
    """F and Φ of (13) for the augmented model, for any Np ≥ Nc ≥ 1.

    Row block i (i = 1…Np) of F is C Aⁱ; block (i, j) of Φ is C A^(i−j) B for j ≤ i, else 0.
    """
    if not 1 <= nc <= np_:
        raise ModelError(f"need Np ≥ Nc ≥ 1, got Np={np_}, Nc={nc}")
    A, B, C = model.A, model.B, model.C
    q, m = model.n_outputs, model.n_inputs
    F = np.zeros((q * np_, model.n_states))
    markov = np.zeros((np_, q, m))  # C A^i B for i = 0 … Np−1
    power = np.eye(model.n_states)
    for i in range(np_):
        markov[i] = C @ power @ B
        power = A @ power
        F[q * i : q * (i + 1)] = C @ power
    Phi = np.zeros((q * np_, m * nc))
    for i in range(np_):
        for j in range(min(i + 1, nc)):
            Phi[q * i : q * (i + 1), m * j : m * (j + 1)] = markov[i - j]
    return F, Phi


class MoveClip:
    """The nearest move that meets (17)–(18) exactly, per thruster: the last guard on every move."""

    def __init__(self, limits: Limits) -> None:
        self._limits = tuple(
            zip(limits.du_min_n, limits.du_max_n, limits.u_min_n, limits.u_max_n, strict=True)
        )
        self._m = len(self._limits)

    def __call__(self, du: Vector, u_prev: Vector) -> Vector:
        """The move nearest ``du`` that meets (17)–(18), or slews toward (17) at full rate.

        Applied to every solution to remove a solver's tolerance-sized overshoot of a bound.
        """
        wanted_all, prev_all = du[: self._m].tolist(), u_prev.tolist()
        if self._m == 2:  # two thrusters, inside both limits: nearly every sample, in one test
            (wf, wr), (pf, pr) = wanted_all, prev_all
            (f_lo, f_hi, uf_lo, uf_hi), (r_lo, r_hi, ur_lo, ur_hi) = self._limits
            if (
                f_lo <= wf <= f_hi
                and uf_lo <= pf + wf <= uf_hi
                and r_lo <= wr <= r_hi
                and ur_lo <= pr + wr <= ur_hi
            ):
                return np.array(wanted_all)
        moves = []
        for wanted, prev, (du_lo, du_hi, u_lo, u_hi) in zip(
            wanted_all, prev_all, self._limits, strict=True
        ):
            # Inside both limits (nearly every sample) the move stands as it is.
            if du_lo <= wanted <= du_hi and u_lo <= prev + wanted <= u_hi:
                moves.append(wanted)
                continue
            move = min(max(wanted, du_lo), du_hi)
            low = min(u_lo, prev + du_hi)
            high = max(u_hi, prev + du_lo)
            moves.append(min(max(prev + move, low), high) - prev)
        return np.array(moves)


class MpcProblem:
    """The QP of section 3 for one tuning and one set of limits: matrices and sample vectors.

    It builds the problem only; :class:`ConstrainedMPC` solves it with a :class:`QpSolver`.
    """

    def __init__(self, model: StateSpace, tuning: Tuning, limits: Limits) -> None:
        if model.dt_s is None:
            raise ModelError("the MPC needs the discrete augmented model")
        self.model = model
        self.tuning = tuning
        self.limits = limits
        m, q = model.n_inputs, model.n_outputs
        nc, np_ = tuning.nc, tuning.np
        if len(tuning.output_weights) != q:
            raise ModelError(f"need {q} output weights, got {len(tuning.output_weights)}")
        self.F, self.Phi = prediction_matrices(model, np_, nc)
        Q = np.tile(np.asarray(tuning.output_weights, dtype=float), np_)
        PhiTQ = self.Phi.T * Q
        S = np.tile(np.eye(q), (np_, 1))
        self.H = 2.0 * (PhiTQ @ self.Phi + tuning.r_w * np.eye(m * nc))
        self._G = np.hstack([2.0 * PhiTQ @ self.F, -2.0 * PhiTQ @ S])  # q = G @ [x; r]

        def tiled(values: tuple[float, float]) -> Vector:
            return np.tile(np.asarray(values, dtype=float), nc)

        n_var = m * nc
        n_x = model.n_states
        self._u_min, self._u_max = tiled(limits.u_min_n), tiled(limits.u_max_n)
        du_min, du_max = tiled(limits.du_min_n), tiled(limits.du_max_n)
        steps = np.repeat(np.arange(1.0, nc + 1.0), m)
        # What the rate limit lets u(k+j) − u(k−1) reach after j+1 moves, down and up.
        self._reach_down = steps * du_min
        self._reach_up = steps * du_max
        # One matrix gives all the sample vectors: [q; l; u] = M [x; r; u(k−1); 1], laid out as q,
        # then l = [Δu_min; u_min − u(k−1)], then u = [Δu_max; u_max − u(k−1)], so that q, l and u
        # are contiguous views of one buffer and a sample costs one matrix-vector product.
        tile_u = np.tile(np.eye(m), (nc, 1))
        n_in = n_x + q + m
        vector_map = np.zeros((5 * n_var, n_in + 1))
        vector_map[:n_var, : n_x + q] = self._G
        vector_map[2 * n_var : 3 * n_var, n_x + q : n_in] = -tile_u
        vector_map[4 * n_var :, n_x + q : n_in] = -tile_u
        vector_map[:, n_in] = np.concatenate(
            [np.zeros(n_var), du_min, self._u_min, du_max, self._u_max]
        )
        self._vector_map = vector_map
        self._vectors = np.empty(5 * n_var)
        self._q = self._vectors[:n_var]
        self._lower = self._vectors[n_var : 3 * n_var]
        self._upper = self._vectors[3 * n_var :]
        self._lower_amp = self._vectors[2 * n_var : 3 * n_var]
        self._upper_amp = self._vectors[4 * n_var :]
        self._u_prev_tiled = np.empty(n_var)
        self._u_prev_rows = self._u_prev_tiled.reshape(nc, m)
        self._stacked = np.empty(n_in + 1)
        self._one = np.ones(1)
        # Per-thruster limits as floats for the scalar checks on the hot path.
        self._amplitude = tuple(zip(limits.u_min_n, limits.u_max_n, strict=True))
        self.clip_move = MoveClip(limits)
        self._initial = tuple(
            v.copy() for v in self.qp_vectors(np.zeros(n_x), np.zeros(q), np.zeros(m))
        )
        cumulative = np.kron(np.tril(np.ones((nc, nc))), np.eye(m))
        self.constraints = np.vstack([np.eye(n_var), cumulative])
        """Rows: the Nc·m moves (18), then the Nc·m cumulative sums u(k+j) − u(k−1) (17)."""
        self._n_var = n_var
        self._m = m
        self._nc = nc

    @property
    def n_variables(self) -> int:
        return self._n_var

    @property
    def n_inputs(self) -> int:
        return self._m

    def qp_vectors(self, x: Vector, r: Vector, u_prev: Vector) -> tuple[Vector, Vector, Vector]:
        """q, l and u of the QP for estimate x(k), set-point r(k) and applied input u(k−1).

        The arrays are the problem's own buffers, overwritten by the next call.
        """
        np.concatenate((x, r, u_prev, self._one), out=self._stacked)
        np.dot(self._vector_map, self._stacked, out=self._vectors)
        for value, (u_lo, u_hi) in zip(u_prev.tolist(), self._amplitude, strict=True):
            if not u_lo <= value <= u_hi:
                self._widen(u_prev)
                break
        return self._q, self._lower, self._upper

    def _widen(self, u_prev: Vector) -> None:
        """Amplitude bounds when u(k−1) is outside (17): what the rate limit can reach instead.

        min(u_min, u(k−1) + reach) − u(k−1) = min(u_min − u(k−1), reach), and likewise above.
        """
        self._u_prev_rows[:] = u_prev
        np.subtract(self._u_min, self._u_prev_tiled, out=self._lower_amp)
        np.minimum(self._lower_amp, self._reach_up, out=self._lower_amp)
        np.subtract(self._u_max, self._u_prev_tiled, out=self._upper_amp)
        np.maximum(self._upper_amp, self._reach_down, out=self._upper_amp)

    def initial_vectors(self) -> tuple[Vector, Vector, Vector]:
        q, lower, upper = self._initial
        return q.copy(), lower.copy(), upper.copy()

    def planned_moves(self, solution: Vector, u_prev: Vector) -> NDArray[np.float64]:
        """ΔU of (10) as Nc rows of moves: the solution is ΔU itself."""
        return solution.reshape(self._nc, self._m)

    def unconstrained(self, x: Vector, r: Vector) -> Vector:
        """Eq. (15): ΔU = (ΦᵀQΦ + R̄)⁻¹ ΦᵀQ (R_s − F x), the optimum with no active limit."""
        stacked = np.concatenate([x, r])
        return np.asarray(np.linalg.solve(self.H, -(self._G @ stacked)))


class ConstrainedMPC:
    """A QP problem and its solver: one :class:`Plan` per sample.

    The first move is accepted only when the solver reports "solved" with a finite solution, and
    is then clipped to (17)–(18) exactly; otherwise the Plan says why and carries no move.
    """

    def __init__(self, problem: QpProblem, solver: QpSolver) -> None:
        self.problem = problem
        self.solver = solver
        self.tuning = problem.tuning
        self.limits = problem.limits
        self.clip_move = problem.clip_move

    def solve(self, x: Vector, r: Vector, u_prev: Vector) -> Plan:
        """Solve the QP for the sample's inputs (estimate, set-point r(k), u(k−1))."""
        q, lower, upper = self.problem.qp_vectors(x, r, u_prev)
        result = self.solver.solve(q, lower, upper)
        solution = result.solution
        if solution is None:
            return Plan(False, result.status, None, None, result.iterations, result.solve_time_s)
        # One dot product is the cheapest finiteness test: NaN or inf anywhere makes it non-finite.
        if not math.isfinite(solution @ solution):
            return Plan(
                False, "non_finite_solution", None, None, result.iterations, result.solve_time_s
            )
        moves = self.problem.planned_moves(solution, u_prev)
        first = self.clip_move(moves[0], u_prev)
        return Plan(True, SOLVED, first, moves, result.iterations, result.solve_time_s)
