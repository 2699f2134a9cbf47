"""(B9) the drag-aware formulation's sample: correct the Kalman estimate with y(k), roll the drag
out along the last plan (B4), solve the blocked QP (B3)–(B6′) on DAQP, and predict with the move
applied (B7)–(B8) (pure; docs/model.md)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from autopilot.config.control import Limits, SolverSettings, Tuning
from autopilot.config.vehicle import VehicleParams
from autopilot.core.control.drag_aware.kalman import (
    DragKalman,
    FilterState,
    paper_layout,
    velocities_from_paper,
)
from autopilot.core.control.drag_aware.model import RigidBodyModel, Vector
from autopilot.core.control.drag_aware.problem import BlockedProblem
from autopilot.core.control.formulation import ControllerState, Work, make_solver
from autopilot.core.control.mpc import ConstrainedMPC, Plan
from autopilot.errors import SolverError

REPLAN_TOL_N = 2.0
"""A drag-aware pass whose plan departs from the thrust its drag was rolled out for by more than
this, in some rollout window's mean, is rolled out and solved again (up to ``iterations``): at a
set-point change, not in a hold, where noise moves the far blocks by a newton or so (with 0.5 N
nearly every sample of a tank test took two passes)."""


class DragAwareFormulation:
    """The drag-aware formulation of :mod:`autopilot.core.control.drag_aware`."""

    def __init__(
        self,
        vehicle: VehicleParams,
        sample_time_s: float,
        tuning: Tuning,
        limits: Limits,
        settings: SolverSettings,
    ) -> None:
        if tuning.drag_aware is None:
            raise SolverError("the drag_aware formulation needs its drag_aware settings")
        self.settings = tuning.drag_aware
        self.h = sample_time_s
        self.model = RigidBodyModel.from_vehicle(
            vehicle, self.h, self.settings.drag_slope_speed_m_s
        )
        self.problem = BlockedProblem(self.model, tuning, limits)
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
        # x_in = [x̂ (4); d̂_F; d̂_M − c_q|q̂|q̂; the windows' remainders] (BlockedProblem): the pitch
        # drag at the estimated rate is carried as a constant moment over the horizon.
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
