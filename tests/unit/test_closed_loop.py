"""The controller in closed loop with the linear plant (no network): the paper's first step."""

from __future__ import annotations

import numpy as np

from autopilot.config import VehicleConfig
from autopilot.core.control.controller import Controller
from tests.support.plants import LinearPlant

STEADY_TOL_M = 1e-4
BOUND_TOL_N = 1e-9


def test_aggressive_dive_to_1m_settles_without_error_and_within_limits(
    config: VehicleConfig, linear_plant: LinearPlant
) -> None:
    controller = Controller(config, config.controller.tunings["aggressive"])
    state = controller.start(linear_plant.output())
    reference = np.array([1.0, 0.0])
    u_log, du_log, y_log = [], [], []
    for _ in range(900):  # 90 s
        result, state = controller.step(state, linear_plant.output(), reference)
        assert result.plan.ok and not result.fallback
        u_log.append(result.u_n)
        du_log.append(result.du_n)
        linear_plant.step(result.u_n)
        y_log.append(linear_plant.output())
    u, du, y = np.array(u_log), np.array(du_log), np.array(y_log)
    assert np.all(u >= 0.7 - BOUND_TOL_N) and np.all(u <= 10.0 + BOUND_TOL_N)
    assert np.all(np.abs(du) <= 2.0 + BOUND_TOL_N)
    assert abs(y[-1, 0] - 1.0) < STEADY_TOL_M, "the embedded integrator removes the W − B offset"
    assert abs(y[-1, 1]) < STEADY_TOL_M
    assert np.max(np.abs(y[-100:, 0] - 1.0)) < STEADY_TOL_M
    # Hover needs B − W = 4 N in total with no pitch moment: 0.55 T_f = 0.49 T_r.
    np.testing.assert_allclose(u[-1], [4.0 * 0.49 / 1.04, 4.0 * 0.55 / 1.04], atol=1e-3)
    assert np.min(u[:, 0]) < 0.7 + 1e-6 or np.max(du) > 2.0 - 1e-6, "a limit was active"


def test_failed_solves_fall_back_to_the_last_plan_then_degrade(
    config: VehicleConfig, linear_plant: LinearPlant
) -> None:
    controller = Controller(config, config.controller.tunings["aggressive"], max_fallback=3)
    state = controller.start(linear_plant.output())
    reference = np.array([1.0, 0.0])
    for _ in range(5):
        result, state = controller.step(state, linear_plant.output(), reference)
        linear_plant.step(result.u_n)
    assert state.last_moves is not None
    planned = state.last_moves.copy()
    broken = Controller(
        config,
        config.controller.tunings["aggressive"],
        solver=type(config.controller.solver)(
            eps_abs=1e-9, eps_rel=1e-9, max_iter=10, time_limit_s=0.02
        ),
        max_fallback=3,
    )
    outcomes = []
    for k in range(5):
        u_before = state.u_n
        result, state = broken.step(state, linear_plant.output(), reference)
        outcomes.append((result.plan.ok, result.fallback, result.degraded))
        if k < 3:
            np.testing.assert_allclose(result.du_n, broken.mpc.clip_move(planned[k], u_before))
        assert np.all(np.abs(result.du_n) <= 2.0 + BOUND_TOL_N)
        assert np.all(result.u_n >= 0.7 - BOUND_TOL_N) and np.all(result.u_n <= 10.0 + BOUND_TOL_N)
    assert outcomes == [(False, True, False)] * 3 + [(False, False, True)] * 2
