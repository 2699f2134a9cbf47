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

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from autopilot.config import VehicleConfig
from autopilot.config.control import Limits, SolverSettings, Tuning
from autopilot.core.control.disturbance import (
    DisturbanceFeedforward,
    DisturbanceParams,
    DisturbanceState,
)
from autopilot.core.control.drag_aware.kalman import (
    DragKalman,
    FilterState,
    paper_layout,
    velocities_from_paper,
)
from autopilot.core.control.drag_aware.model import RigidBodyModel
from autopilot.core.control.drag_aware.problem import BlockedProblem
from autopilot.core.control.model import StateSpace, design_model
from autopilot.core.control.mpc import ConstrainedMPC, MpcProblem, Plan
from autopilot.core.control.observer import Observer, observer_gain
from autopilot.core.control.qp import QpProblem, QpSolver
from autopilot.core.control.qp_osqp import OsqpSolver
from autopilot.core.control.thrusters import ThrustMap
from autopilot.errors import SolverError

Vector = NDArray[np.float64]
REPLAN_TOL_N = 2.0
"""A drag-aware pass whose plan departs from the thrust its drag was rolled out for by more than
this, in some rollout window's mean, is rolled out and solved again (up to ``iterations``): at a
set-point change, not in a hold, where noise moves the far blocks by a newton or so (with 0.5 N
nearly every sample of a tank test took two passes)."""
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


class _Paper:
    """Section 3: the MPC of (12)–(18) on the estimate of the observer (19)."""

    def __init__(self, controller: Controller, settings: SolverSettings) -> None:
        config = controller.config
        self.mpc = make_mpc(controller.model, controller.tuning, controller.limits, settings)
        self.observer = Observer(
            controller.model,
            observer_gain(controller.model, config.controller.q_ob, controller.tuning.r_o),
        )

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


class _DragAware:
    """The drag-aware formulation of :mod:`autopilot.core.control.drag_aware`."""

    def __init__(self, controller: Controller, settings: SolverSettings) -> None:
        tuning = controller.tuning
        if tuning.drag_aware is None:
            raise SolverError("the drag_aware formulation needs its drag_aware settings")
        self.settings = tuning.drag_aware
        self.h = controller.config.controller.sample_time_s
        self.model = RigidBodyModel.from_vehicle(
            controller.config.vehicle, self.h, self.settings.drag_slope_speed_m_s
        )
        self.problem = BlockedProblem(self.model, tuning, controller.limits)
        self.mpc = ConstrainedMPC(self.problem, make_solver(self.problem, settings, "daqp"))
        self.kalman = DragKalman(self.model, self.settings)
        self._np = tuning.np
        self._x_in = np.empty(self.problem.n_in)
        self._remainder = self._x_in[6:]  # (B4)'s drag remainders, written there by the rollout

    def _state(self, base: ControllerState, kalman: FilterState) -> ControllerState:
        return replace(base, estimate=paper_layout(kalman.estimate, self.h), kalman=kalman)

    def start(self, y0: Vector, u0: Vector) -> ControllerState:
        kalman = self.kalman.initial(y0)
        return ControllerState(paper_layout(kalman.estimate, self.h), u0, kalman=kalman)

    def handover(self, state: ControllerState) -> ControllerState:
        """From the paper's formulation: its estimate, with d̂ that holds u(k−1) steady."""
        state = replace(state, fallback_count=0)
        if state.kalman is not None:
            return state
        y, velocity = velocities_from_paper(state.estimate, self.h)
        limits = self.problem.limits
        flying = all(
            lo <= u <= hi
            for u, lo, hi in zip(state.u_n, limits.u_min_n, limits.u_max_n, strict=True)
        )
        estimate = (
            self.kalman.from_balance(y, velocity, state.u_n)
            if flying
            else np.array([y[0], velocity[0], y[1], velocity[1], 0.0, 0.0, 0.0, 0.0])
        )
        kalman = FilterState(estimate, self.kalman.steady_covariance.copy())
        return self._state(state, kalman)

    def plan(self, state: ControllerState, y: Vector, reference: Vector) -> tuple[Plan, Work]:
        """Correct ξ̂ with y(k), roll the drag out (B4) along the last plan, solve (B3)–(B6)."""
        kalman = state.kalman if state.kalman is not None else self.kalman.initial(y)
        estimate, covariance = self.kalman.correct(kalman, y)
        x_in = self._x_in
        x_in[:6] = estimate[:6]
        q = float(estimate[3])
        x_in[5] -= self.model.pitch_drag * abs(q) * q
        w0, force = float(estimate[1]), float(estimate[4]) - self.model.surplus_n
        drag_error, mass_error = float(estimate[6]), float(estimate[7])
        plan: Plan | None = None
        rollout = self.problem.rollout
        means = rollout.window_means(state.u_n, state.last_moves)
        for passes in range(1, self.settings.iterations + 1):
            rollout(w0, means, force, drag_error, mass_error, out=self._remainder)
            trial = self.mpc.solve(x_in, reference, state.u_n)
            if not trial.ok:
                plan = trial if plan is None else plan  # a failed later pass keeps an earlier plan
                break
            plan = trial
            if passes == self.settings.iterations:
                break
            planned = rollout.window_means(state.u_n, trial.moves)
            if float(np.max(np.abs(planned - means))) <= REPLAN_TOL_N:
                break  # the plan flies the thrust the drag was rolled out for
            means = planned
        if plan is None:  # no pass (iterations < 1, which the config refuses)
            plan = Plan(False, "unsolved", None, None, 0, 0.0)
        return plan, (estimate, covariance)

    def advance(
        self, state: ControllerState, work: Work, y: Vector, u: Vector, du: Vector
    ) -> tuple[Vector, FilterState | None]:
        if work is None:
            raise SolverError("the drag_aware formulation advances only after its own plan")
        estimate, covariance = work
        kalman = self.kalman.predict(estimate, covariance, u)
        return paper_layout(kalman.estimate, self.h), kalman

    def applied(self, state: ControllerState, u: Vector, y: Vector) -> FilterState:
        kalman = state.kalman if state.kalman is not None else self.kalman.initial(y)
        estimate, covariance = self.kalman.correct(kalman, y)
        return self.kalman.predict(estimate, covariance, u)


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
        self._core: _Paper | _DragAware
        if self.tuning.formulation == "drag_aware":
            self._core = _DragAware(self, settings)
        else:
            self._core = _Paper(self, settings)
        self.mpc: ConstrainedMPC = self._core.mpc
        self.thrust_map = ThrustMap.from_config(config.thrusters, config.vehicle.rho_kg_m3)
        self.max_fallback = max_fallback
        if disturbance is None and self.tuning.formulation == "paper":
            disturbance = disturbance_option(config, self.tuning)
        self.disturbance = disturbance

    @property
    def observer(self) -> Observer:
        """The paper's observer (19); the drag-aware formulation has :attr:`kalman` instead."""
        if not isinstance(self._core, _Paper):
            raise AttributeError("the drag_aware formulation has no observer (19); see .kalman")
        return self._core.observer

    @property
    def kalman(self) -> DragKalman:
        """The drag-aware formulation's Kalman filter."""
        if not isinstance(self._core, _DragAware):
            raise AttributeError("the paper's formulation has no Kalman filter; see .observer")
        return self._core.kalman

    def start(self, y0: Vector, u0_n: Vector | None = None) -> ControllerState:
        """Initial state at y(0) with u(−1) = the thrust already applied (0 at rest)."""
        u0 = np.zeros(2) if u0_n is None else np.asarray(u0_n, dtype=float).copy()
        return self._core.start(np.asarray(y0, dtype=float), u0)

    def handover(self, state: ControllerState) -> ControllerState:
        """The state to continue with after a tuning or limit change.

        u(k−1) carries over, so the new QP slews from where the old one left off; so does the
        old plan, whose moves are clipped to the new limits if a fallback ever flies them. The
        estimate carries over within a formulation; between them it is converted.
        """
        return self._core.handover(state)

    def step(
        self, state: ControllerState, y: Vector, reference: Vector
    ) -> tuple[StepResult, ControllerState]:
        """One sample; ``y`` and ``reference`` are (depth m, pitch rad)."""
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

    def heave_rate(self, state: ControllerState) -> float:
        """The estimated heave rate ŵ(k), m/s: the drag-aware filter's own, else the depth
        increment of Δx̂_m (19) over h."""
        if state.kalman is not None:
            return float(state.kalman.estimate[1])
        return float(state.estimate[0]) / self.config.controller.sample_time_s

    def applied(self, state: ControllerState, u_n: Vector, y: Vector) -> ControllerState:
        """Advance the observer when the caller applied ``u_n`` itself (safe command, manual)."""
        u = np.asarray(u_n, dtype=float).copy()
        if isinstance(self._core, _DragAware):
            kalman = self._core.applied(state, u, y)
            return ControllerState(paper_layout(kalman.estimate, self._core.h), u, kalman=kalman)
        estimate = self._core.observer.update(state.estimate, y, u - state.u_n)
        return ControllerState(estimate, u)
