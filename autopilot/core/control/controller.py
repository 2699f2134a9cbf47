"""One controller sample: the MPC of the tuning's formulation, its observer, eq. (16).

Per sample k, given the measurement y(k), the set-point r(k) and the input applied at k−1:

1. plan: solve the QP for ΔU from the estimate (section 3; or the drag-aware formulation of
   :mod:`autopilot.core.control.drag_aware`, which first corrects its Kalman estimate with y(k));
2. take its first move Δu(k) and apply u(k) = u(k−1) + Δu(k) (16) — or, when the solve failed,
   the next move of the last good plan, clipped to the limits (at most ``max_fallback`` samples;
   after that the result says ``degraded`` and the caller must go to its safe command);
3. advance the observer with y(k) and the Δu(k) actually applied.

The caller turns the u(k) it applies into thruster speeds by eq. (3), once
(:meth:`~autopilot.core.control.thrusters.ThrustMap.actuate`).

The formulation is the tuning's (``Tuning.formulation``): ``paper``, the default, is section 3 with
the observer (19), its QP on the backend that ``controller.solver.backend`` names (OSQP,
:mod:`autopilot.core.control.mpc`, or DAQP, :mod:`autopilot.core.control.qp_daqp`); ``drag_aware``
is solved by DAQP. Both return the same :class:`Plan` and keep the same :class:`ControllerState`, so
whatever builds a Controller from a Tuning flies either unchanged, and a tuning change at a sample
boundary hands the state over between them (:meth:`Controller.handover`).

Optionally (off by default) a disturbance feedforward (:mod:`autopilot.core.control.disturbance`)
adjusts the move of step 2 within the same limits before it is applied.

Everything here is pure: time is the sample index, the caller owns the state.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from autopilot.config import VehicleConfig
from autopilot.config.control import Limits, SolverSettings, Tuning
from autopilot.core.control.disturbance import (
    DisturbanceFeedforward,
    DisturbanceParams,
)
from autopilot.core.control.drag_aware.formulation import DragAwareFormulation
from autopilot.core.control.drag_aware.kalman import DragKalman, paper_layout
from autopilot.core.control.formulation import ControllerState, PaperFormulation
from autopilot.core.control.model import StateSpace, design_model
from autopilot.core.control.mpc import ConstrainedMPC, Plan
from autopilot.core.control.observer import Observer
from autopilot.core.control.thrusters import PlaneCommand, ThrustMap

Vector = NDArray[np.float64]


@dataclass(frozen=True)
class StepResult:
    """The output of one sample."""

    plan: Plan
    du_n: Vector
    u_n: Vector
    fallback: bool
    """True when the solve failed and the last good plan supplied Δu(k)."""
    degraded: bool
    """True when no good plan is left: the caller must apply its safe command."""
    plane: PlaneCommand | None = None
    """The propeller and sternplane commands of a controller of the vertical plane (the
    envelope MPC); None: the thrusters alone fly."""


def disturbance_option(config: VehicleConfig, tuning: Tuning) -> DisturbanceFeedforward | None:
    """The paper formulation's disturbance option as the tuning sets it, or None when off."""
    if tuning.dob_force_noise_n <= 0.0:
        return None
    params = DisturbanceParams(tuning.dob_force_noise_n, tuning.dob_depth_noise_m)
    return DisturbanceFeedforward(config.vehicle, config.controller.sample_time_s, params)


class Controller:
    """The MPC controller of one tuning (and its formulation) and one set of limits."""

    def __init__(
        self,
        config: VehicleConfig,
        tuning: Tuning | None = None,
        limits: Limits | None = None,
        solver: SolverSettings | None = None,
        max_fallback: int = 5,
        disturbance: DisturbanceFeedforward | None = None,
    ) -> None:
        self.config = config
        self.tuning = tuning if tuning is not None else config.active_tuning()
        self.limits = limits if limits is not None else config.limits
        self.model: StateSpace = design_model(config.vehicle, config.controller.sample_time_s)
        settings = solver if solver is not None else config.controller.solver
        self._core: PaperFormulation | DragAwareFormulation
        if self.tuning.formulation == "drag_aware":
            self._core = DragAwareFormulation(
                config.vehicle, config.controller.sample_time_s, self.tuning, self.limits, settings
            )
        else:
            self._core = PaperFormulation(
                self.model, self.tuning, self.limits, settings, config.controller.q_ob
            )
        self.mpc: ConstrainedMPC = self._core.mpc
        self.thrust_map = ThrustMap.from_config(config.thrusters, config.vehicle.rho_kg_m3)
        self.max_fallback = max_fallback
        if disturbance is None and self.tuning.formulation == "paper":
            disturbance = disturbance_option(config, self.tuning)
        self.disturbance = disturbance

    @property
    def observer(self) -> Observer:
        """The paper's observer (19); the drag-aware formulation has :attr:`kalman` instead."""
        if not isinstance(self._core, PaperFormulation):
            raise AttributeError("the drag_aware formulation has no observer (19); see .kalman")
        return self._core.observer

    @property
    def kalman(self) -> DragKalman:
        """The drag-aware formulation's Kalman filter."""
        if not isinstance(self._core, DragAwareFormulation):
            raise AttributeError("the paper's formulation has no Kalman filter; see .observer")
        return self._core.kalman

    def start(self, y0: Vector, u0_n: Vector | None = None) -> ControllerState:
        """Initial state at y(0) with u(−1) = the thrust already applied (0 at rest)."""
        u0 = np.zeros(2) if u0_n is None else np.asarray(u0_n, dtype=float).copy()
        return self._core.start(np.asarray(y0, dtype=float), u0)

    def handover(self, state: Any) -> ControllerState:
        """The state to continue with after a tuning or limit change.

        u(k−1) carries over, so the new QP slews from where the old one left off; so does the
        old plan, whose moves are clipped to the new limits if a fallback ever flies them. The
        estimate carries over within a formulation; between them it is converted.
        """
        if not isinstance(state, ControllerState):  # the envelope MPC's: the thrusters' part
            inputs = np.asarray(state.u, dtype=float)
            state = ControllerState(np.asarray(state.estimate, dtype=float).copy(), inputs[:2])
        return self._core.handover(state)

    def step(
        self, state: ControllerState, y: Vector, reference: Vector, speed_m_s: float = 0.0
    ) -> tuple[StepResult, ControllerState]:
        """One sample; ``y`` and ``reference`` are (depth m, pitch rad); a hover formulation
        ignores the speed demand ``speed_m_s``."""
        plan, work = self._core.plan(state, y, reference)
        fallback = degraded = False
        if plan.ok and plan.moves is not None and plan.du is not None:
            du = plan.du
            remaining: NDArray[np.float64] | None = plan.moves[1:]
            count = 0
        elif (
            state.last_moves is not None
            and len(state.last_moves)
            and (state.fallback_count < self.max_fallback)
        ):
            du = self.mpc.clip_move(state.last_moves[0], state.u_n)
            remaining = state.last_moves[1:]
            count = state.fallback_count + 1
            fallback = True
        else:
            du = self.mpc.clip_move(np.zeros(2), state.u_n)
            remaining = None
            count = state.fallback_count + 1
            degraded = True
        extra = state.disturbance
        if self.disturbance is not None:
            du, extra = self.disturbance.adjust(extra, y, state.u_n, du, self.mpc.clip_move)
        u = state.u_n + du
        estimate, kalman = self._core.advance(state, work, y, u, du)
        result = StepResult(plan, du, u, fallback, degraded)
        return result, ControllerState(estimate, u, remaining, count, extra, kalman)

    def surge(self, state: ControllerState) -> float:
        """The surge speed estimate: none, the paper's and the drag-aware MPC only hover."""
        return 0.0

    def heave_rate(self, state: ControllerState) -> float:
        """The estimated heave rate ŵ(k), m/s: the drag-aware filter's own, else the depth
        increment of Δx̂_m (19) over h."""
        if state.kalman is not None:
            return float(state.kalman.estimate[1])
        return float(state.estimate[0]) / self.config.controller.sample_time_s

    def predicted(self, state: ControllerState) -> tuple[float, float]:
        """The output (depth m, pitch rad) the estimate predicts for this sample, before y(k):
        C x̂(k) of the observer (19), or the drag-aware filter's ξ̂(k|k−1)."""
        if state.kalman is not None:
            return float(state.kalman.estimate[0]), float(state.kalman.estimate[2])
        return float(state.estimate[4]), float(state.estimate[5])

    def resting(self, state: ControllerState, last: PlaneCommand) -> PlaneCommand | None:
        """No propeller or sternplanes to bring to rest: this controller only hovers."""
        return None

    def applied(
        self, state: ControllerState, u_n: Vector, y: Vector, plane: PlaneCommand | None = None
    ) -> ControllerState:
        """Advance the observer when the caller applied ``u_n`` itself (safe command, manual);
        ``plane`` is :meth:`resting`'s (none)."""
        u = np.asarray(u_n, dtype=float).copy()
        if isinstance(self._core, DragAwareFormulation):
            kalman = self._core.applied(state, u, y)
            return ControllerState(paper_layout(kalman.estimate, self._core.h), u, kalman=kalman)
        estimate = self._core.observer.update(state.estimate, y, u - state.u_n)
        return ControllerState(estimate, u)
