"""What every MPC formulation of the controller shares: the state it carries between samples, the
QP backends it is solved on, and the paper's formulation of section 3 (pure).

A formulation plans (:meth:`plan`: the QP's solution for this sample), advances its estimate
with the move actually applied (:meth:`advance`) and hands its state over to another
(:meth:`handover`); :class:`~autopilot.core.control.controller.Controller` does the rest the
same for each (eq. (16), the fallback on the last good plan, the disturbance option). The
drag-aware formulation is :mod:`autopilot.core.control.drag_aware.formulation`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from autopilot.config.control import Limits, SolverSettings, Tuning
from autopilot.core.control.disturbance import DisturbanceState
from autopilot.core.control.model import StateSpace
from autopilot.core.control.mpc import ConstrainedMPC, MpcProblem, Plan
from autopilot.core.control.observer import Observer, observer_gain
from autopilot.core.control.qp import QpProblem, QpSolver
from autopilot.core.control.qp_osqp import OsqpSolver
from autopilot.errors import SolverError

if TYPE_CHECKING:  # the drag-aware filter's state, carried here; its package builds on this one
    from autopilot.core.control.drag_aware.kalman import FilterState

Vector = NDArray[np.float64]
Work = tuple[Vector, NDArray[np.float64]] | None
"""What a formulation's plan step hands to its advance step (the drag-aware filter's ξ̂(k|k), P)."""


def make_solver(
    problem: QpProblem, settings: SolverSettings, backend: str | None = None
) -> QpSolver:
    """The QP solver ``backend`` (default: ``settings.backend``) names, set up on ``problem``."""
    name = settings.backend if backend is None else backend
    if name == "osqp":
        return OsqpSolver(problem, settings)
    if name == "daqp":
        try:
            from autopilot.core.control.qp_daqp import DaqpSolver  # noqa: PLC0415 - DAQP only when chosen
        except ImportError as exc:
            raise SolverError(f"QP backend 'daqp' needs the daqp package: {exc}") from exc
        return DaqpSolver(problem, settings)
    raise SolverError(f"unknown QP backend {name!r} (expected osqp or daqp)")


def make_mpc(
    model: StateSpace, tuning: Tuning, limits: Limits, settings: SolverSettings
) -> ConstrainedMPC:
    """The paper's constrained MPC on the QP backend that ``settings.backend`` names."""
    problem = MpcProblem(model, tuning, limits)
    return ConstrainedMPC(problem, make_solver(problem, settings))


@dataclass(frozen=True)
class ControllerState:
    """What the controller carries from one sample to the next."""

    estimate: Vector
    """x̂(k) = [Δx̂_m(k); ŷ(k)] of eq. (19). The drag-aware formulation keeps it too, from its own
    estimate (:func:`~autopilot.core.control.drag_aware.kalman.paper_layout`), so heave telemetry
    reads ``estimate[0] / h`` either way and a handover to the paper's formulation starts from
    it."""
    u_n: Vector
    """u(k−1), the thrust applied at the previous sample, (front, rear), N."""
    last_moves: NDArray[np.float64] | None = None
    """The remaining moves of the last good plan, one row per sample, for a failed solve."""
    fallback_count: int = 0
    """Consecutive samples run on the last good plan."""
    disturbance: DisturbanceState | None = None
    """The disturbance option's state, when it is on (None: it starts from the next y)."""
    kalman: FilterState | None = None
    """The drag-aware formulation's Kalman prediction ξ̂(k|k−1) and covariance (else None)."""


class PaperFormulation:
    """Section 3: the MPC of (12)–(18) on the estimate of the observer (19)."""

    def __init__(
        self,
        model: StateSpace,
        tuning: Tuning,
        limits: Limits,
        settings: SolverSettings,
        q_ob: float,
    ) -> None:
        self.mpc = make_mpc(model, tuning, limits, settings)
        self.observer = Observer(model, observer_gain(model, q_ob, tuning.r_o))

    def start(self, y0: Vector, u0: Vector) -> ControllerState:
        """x̂(0) = [0; y(0)] as section 3 prescribes."""
        return ControllerState(self.observer.initial(y0), u0)

    def handover(self, state: ControllerState) -> ControllerState:
        """The estimate and u(k−1) carry over (the paper's layout is kept by both formulations)."""
        return replace(state, fallback_count=0, kalman=None)

    def plan(self, state: ControllerState, y: Vector, reference: Vector) -> tuple[Plan, Work]:
        return self.mpc.solve(state.estimate, reference, state.u_n), None

    def advance(
        self, state: ControllerState, work: Work, y: Vector, u: Vector, du: Vector
    ) -> tuple[Vector, FilterState | None]:
        return self.observer.update(state.estimate, y, du), None
