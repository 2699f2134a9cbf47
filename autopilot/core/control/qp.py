"""The QP between an MPC formulation and its solver: what a solver needs of the problem
(:class:`QpProblem`), what it returns (:class:`QpResult`), and a solver set up once and given new
vectors per sample (:class:`QpSolver`: :class:`~autopilot.core.control.qp_osqp.OsqpSolver`,
:class:`~autopilot.core.control.qp_daqp.DaqpSolver`)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from autopilot.config.control import Limits, Tuning

Vector = NDArray[np.float64]

SOLVED = "solved"
"""The status of an accepted solve, whatever the solver."""


class QpProblem(Protocol):
    """What a solver and :class:`~autopilot.core.control.mpc.ConstrainedMPC` need of an MPC's QP.

    The QP is min ½ zᵀ H z + qᵀ z subject to l ≤ [I; A] z ≤ u: the first ``n_variables`` rows of
    ``constraints`` are the identity (simple bounds on z), the rest general rows.
    """

    H: NDArray[np.float64]
    constraints: NDArray[np.float64]
    tuning: Tuning
    limits: Limits

    @property
    def n_variables(self) -> int: ...

    @property
    def n_inputs(self) -> int: ...

    def qp_vectors(self, x: Vector, r: Vector, u_prev: Vector) -> tuple[Vector, Vector, Vector]:
        """q, l and u for this sample (the problem's own buffers)."""
        ...

    def planned_moves(self, solution: Vector, u_prev: Vector) -> NDArray[np.float64]:
        """The per-sample moves Δu(k), Δu(k+1), … of a solution, shape (n, 2); row 0 is Δu(k)."""
        ...

    def clip_move(self, du: Vector, u_prev: Vector) -> Vector: ...

    def initial_vectors(self) -> tuple[Vector, Vector, Vector]:
        """Copies of q, l and u at rest, u(k−1) = 0: to set a solver up before the first sample."""
        ...


@dataclass(frozen=True)
class QpResult:
    """What a solver returns: the solution only when it reports success."""

    status: str
    """``solved``, or why not (the solver's own status, in OSQP's words where they exist)."""
    solution: Vector | None
    iterations: int
    solve_time_s: float
    """The solver's own solve time."""


class QpSolver(ABC):
    """A solver of one QP structure (H and the constraint rows fixed), new vectors per sample."""

    @abstractmethod
    def solve(self, q: Vector, lower: Vector, upper: Vector) -> QpResult:
        """Solve for this sample's vectors, warm-started from the previous solve."""
