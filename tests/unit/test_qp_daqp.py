"""The DAQP backend: same QP and Plan as OSQP, chosen from the config, failures never applied."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
import pytest

from autopilot.config import VehicleConfig, load_config
from autopilot.config.control import SolverSettings
from autopilot.core.control.controller import Controller
from autopilot.core.control.formulation import make_mpc
from autopilot.core.control.model import design_model
from autopilot.core.control.mpc import ConstrainedMPC
from autopilot.core.control.qp import Vector
from autopilot.core.control.qp_daqp import DaqpSolver
from autopilot.core.control.qp_osqp import OsqpSolver
from autopilot.errors import ConfigError, SolverError
from tests.support import CONFIG_PATH
from tests.support.plants import LinearPlant

ACCURACY_N = 1e-3
"""The required agreement of the applied first move against the exact QP optimum."""
PLAN_TOL_N = 1e-3
"""How far apart the two backends' whole plans may be (OSQP's tolerance, not DAQP's)."""
BOUND_TOL_N = 1e-9


def daqp_settings(config: VehicleConfig, **changes: float) -> SolverSettings:
    return dataclasses.replace(config.controller.solver, backend="daqp", **changes)


def daqp_mpc(config: VehicleConfig, name: str, **changes: float) -> ConstrainedMPC:
    settings = daqp_settings(config, **changes)
    model = design_model(config.vehicle, config.controller.sample_time_s)
    mpc = make_mpc(model, config.controller.tunings[name], config.limits, settings)
    assert isinstance(mpc.solver, DaqpSolver)
    return mpc


def step_up_problem() -> tuple[Vector, Vector, Vector]:
    """A 2 m step up from 3 m: the floor of (17) is active along the horizon."""
    return np.concatenate([np.zeros(4), [3.0, 0.0]]), np.array([1.0, 0.0]), np.array([1.0, 1.0])


def test_the_config_picks_the_backend(config: VehicleConfig) -> None:
    assert config.controller.solver.backend == "osqp"
    assert isinstance(Controller(config).mpc.solver, OsqpSolver)
    chosen = Controller(config, solver=daqp_settings(config))
    assert isinstance(chosen.mpc.solver, DaqpSolver)


def test_an_unknown_backend_is_refused(config: VehicleConfig, tmp_path: Path) -> None:
    text = CONFIG_PATH.read_text().replace("    backend: osqp ", "    backend: cplex ")
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"controller\.solver\.backend.*cplex"):
        load_config(path)
    model = design_model(config.vehicle, 0.1)
    settings = dataclasses.replace(config.controller.solver, backend="cplex")
    with pytest.raises(SolverError, match="cplex"):
        make_mpc(model, config.active_tuning(), config.limits, settings)


def test_daqp_and_osqp_agree_over_a_closed_loop(
    config: VehicleConfig, linear_plant: LinearPlant
) -> None:
    """The DAQP controller flies the paper's set-points; OSQP solves every one of its QPs too."""
    tuning = config.controller.tunings["aggressive"]
    controller = Controller(config, tuning, solver=daqp_settings(config))
    osqp = make_mpc(controller.model, tuning, config.limits, config.controller.solver)
    state = controller.start(linear_plant.output())
    rng = np.random.default_rng(5)
    worst_first = worst_plan = 0.0
    on_limit = 0
    for k in range(1500):
        reference = np.array([1.0 if k < 500 else 3.0 if k < 1000 else 2.0, 0.0])
        y = linear_plant.output() + rng.normal(0.0, [0.01, 0.002])
        other = osqp.solve(state.estimate, reference, state.u_n)
        result, state = controller.step(state, y, reference)
        assert result.plan.ok and other.ok, (result.plan.status, other.status)
        assert result.plan.moves is not None and other.du is not None and other.moves is not None
        worst_first = max(worst_first, float(np.max(np.abs(result.du_n - other.du))))
        worst_plan = max(worst_plan, float(np.max(np.abs(result.plan.moves - other.moves))))
        on_limit += bool(
            np.any(np.isclose(result.u_n, 0.7, atol=1e-6))
            or np.any(np.isclose(np.abs(result.du_n), 2.0, atol=1e-6))
        )
        assert np.all(result.u_n >= 0.7 - BOUND_TOL_N) and np.all(result.u_n <= 10.0 + BOUND_TOL_N)
        linear_plant.step(result.u_n)
    assert worst_first <= ACCURACY_N
    assert worst_plan <= PLAN_TOL_N
    assert on_limit > 0, "the run must exercise an active constraint"


def test_an_active_bound_is_met_with_equality(config: VehicleConfig) -> None:
    """A 3 m step down: the rate limit holds the first two moves at exactly 2 N."""
    mpc = daqp_mpc(config, "aggressive")
    plan = mpc.solve(np.zeros(6), np.array([3.0, 0.0]), np.array([2.0, 2.0]))
    assert plan.ok and plan.du is not None and plan.moves is not None
    np.testing.assert_allclose(plan.moves[:2], 2.0, atol=1e-9)
    u_path = 2.0 + np.cumsum(plan.moves, axis=0)
    assert np.max(u_path) == pytest.approx(10.0, abs=1e-9)


def test_every_plan_carries_status_iterations_and_time(config: VehicleConfig) -> None:
    mpc = daqp_mpc(config, "balanced")
    started = time.perf_counter()
    plan = mpc.solve(*step_up_problem())
    elapsed_s = time.perf_counter() - started
    assert plan.ok and plan.status == "solved"
    # Seconds, and of this call: not a bound on the machine's speed (that is the benchmark's).
    assert plan.iterations > 0 and 0.0 < plan.solve_time_s <= elapsed_s


def test_the_iteration_cap_is_a_failed_solve(config: VehicleConfig) -> None:
    """From a cold working set the step up needs more than 10 active-set iterations."""
    assert daqp_mpc(config, "aggressive").solve(*step_up_problem()).iterations > 10
    plan = daqp_mpc(config, "aggressive", max_iter=10).solve(*step_up_problem())
    assert not plan.ok
    assert plan.status == "max_iter_reached"
    assert plan.du is None and plan.moves is None


def test_an_infeasible_problem_is_reported_not_applied(config: VehicleConfig) -> None:
    """Bounds no move can meet: the first amplitude row asks for more than the rate limit."""
    mpc = daqp_mpc(config, "aggressive")
    problem = mpc.problem
    build = problem.qp_vectors

    def impossible(x: Vector, r: Vector, u_prev: Vector) -> tuple[Vector, Vector, Vector]:
        q, lower, upper = build(x, r, u_prev)
        first_amplitude = problem.n_variables
        lower[first_amplitude] = upper[first_amplitude] = 5.0  # Δu(k) = 5 N, but |Δu| ≤ 2 N
        return q, lower, upper

    problem.qp_vectors = impossible  # type: ignore[method-assign]
    plan = mpc.solve(*step_up_problem())
    assert not plan.ok
    assert plan.status == "primal_infeasible"
    assert plan.du is None and plan.moves is None


def test_a_solve_over_the_time_limit_is_a_failed_solve(config: VehicleConfig) -> None:
    plan = daqp_mpc(config, "aggressive", time_limit_s=1e-12).solve(*step_up_problem())
    assert not plan.ok
    assert plan.status == "time_limit_reached"
    assert plan.du is None


def test_a_failed_daqp_solve_makes_the_controller_fall_back(
    config: VehicleConfig, linear_plant: LinearPlant
) -> None:
    tuning = config.controller.tunings["aggressive"]
    good = Controller(config, tuning, solver=daqp_settings(config))
    state = good.start(linear_plant.output())
    for _ in range(5):
        result, state = good.step(state, linear_plant.output(), np.array([1.0, 0.0]))
        linear_plant.step(result.u_n)
    assert state.last_moves is not None
    planned = state.last_moves[0].copy()
    broken = Controller(config, tuning, solver=daqp_settings(config, time_limit_s=1e-12))
    u_before = state.u_n
    result, _ = broken.step(state, linear_plant.output(), np.array([1.0, 0.0]))
    assert not result.plan.ok and result.fallback and not result.degraded
    np.testing.assert_allclose(result.du_n, broken.mpc.clip_move(planned, u_before))


def test_daqp_prints_nothing(config: VehicleConfig, capfd: pytest.CaptureFixture[str]) -> None:
    mpc = daqp_mpc(config, "aggressive")
    for r in (1.0, 1.01, 3.0):
        plan = mpc.solve(np.concatenate([np.zeros(4), [1.0, 0.0]]), np.array([r, 0.0]), np.ones(2))
        assert plan.ok
    out, err = capfd.readouterr()
    assert out == "" and err == ""
