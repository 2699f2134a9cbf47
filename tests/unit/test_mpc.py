"""Oracle tests of the constrained MPC: (13), (15), (17)–(18), exactness, feasibility, silence."""

from __future__ import annotations

import dataclasses
import time

import daqp
import numpy as np
import pytest

from autopilot.config import VehicleConfig
from autopilot.config.control import Limits, SolverSettings, Tuning
from autopilot.core.control.controller import Controller
from autopilot.core.control.formulation import make_mpc
from autopilot.core.control.model import design_model
from autopilot.core.control.mpc import ConstrainedMPC, MpcProblem, prediction_matrices
from autopilot.core.control.qp_osqp import OsqpSolver
from autopilot.errors import ModelError
from tests.support.plants import LinearPlant

ACCURACY_N = 1e-3
"""The required agreement of the applied first move against the exact QP optimum."""
BOUND_TOL_N = 1e-9
"""How far floating point may put an applied thrust past a bound."""
ACTIVE_TOL_N = 1e-5
"""How close to an active bound OSQP's solution lands at the configured tolerance (1e-6)."""
OSQP_DEFAULTS = {"eps_abs": 1e-3, "eps_rel": 1e-3}


def exact_solution(
    mpc: ConstrainedMPC | MpcProblem, x: np.ndarray, r: np.ndarray, u_prev: np.ndarray
) -> np.ndarray:
    """The exact QP optimum from DAQP, an active-set solver independent of OSQP."""
    if isinstance(mpc, ConstrainedMPC):
        assert isinstance(mpc.problem, MpcProblem)
        mpc = mpc.problem
    q, lower, upper = (v.copy() for v in mpc.qp_vectors(x, r, u_prev))
    solution, _, exitflag, _ = daqp.solve(mpc.H, q, mpc.constraints, upper, lower)
    assert exitflag == 1, f"DAQP failed with exit flag {exitflag}"
    residual = mpc.constraints @ solution
    assert np.all(residual >= lower - 1e-9) and np.all(residual <= upper + 1e-9)
    return np.asarray(solution)


def mpc_for(config: VehicleConfig, name: str, **solver: float) -> ConstrainedMPC:
    settings = dataclasses.replace(config.controller.solver, **solver)
    model = design_model(config.vehicle, config.controller.sample_time_s)
    return make_mpc(model, config.controller.tunings[name], config.limits, settings)


def problem_of(mpc: ConstrainedMPC) -> MpcProblem:
    assert isinstance(mpc.problem, MpcProblem)
    return mpc.problem


@pytest.mark.parametrize(("np_", "nc"), [(1, 1), (5, 1), (5, 5), (12, 4), (60, 8)])
def test_prediction_matrices_blocks(config: VehicleConfig, np_: int, nc: int) -> None:
    model = design_model(config.vehicle, 0.1)
    F, Phi = prediction_matrices(model, np_, nc)
    A, B, C = model.A, model.B, model.C
    assert F.shape == (2 * np_, 6) and Phi.shape == (2 * np_, 2 * nc)
    for i in range(1, np_ + 1):
        np.testing.assert_allclose(F[2 * (i - 1) : 2 * i], C @ np.linalg.matrix_power(A, i))
        for j in range(1, nc + 1):
            block = Phi[2 * (i - 1) : 2 * i, 2 * (j - 1) : 2 * j]
            if j <= i:
                expected = C @ np.linalg.matrix_power(A, i - j) @ B
                np.testing.assert_allclose(block, expected, rtol=1e-12, atol=1e-15)
            else:
                assert not block.any()


def test_horizons_must_be_ordered(config: VehicleConfig) -> None:
    model = design_model(config.vehicle, 0.1)
    with pytest.raises(ModelError, match="Np"):
        prediction_matrices(model, 4, 5)
    with pytest.raises(ModelError, match="Np"):
        prediction_matrices(model, 4, 0)


def test_prediction_is_the_model_rolled_forward(config: VehicleConfig) -> None:
    """Y = F x + Φ ΔU (12) equals simulating (8)–(9) with the planned moves."""
    mpc = problem_of(mpc_for(config, "aggressive"))
    model = mpc.model
    rng = np.random.default_rng(7)
    x0 = rng.normal(0.0, 0.1, 6)
    moves = rng.normal(0.0, 1.0, (mpc.tuning.nc, 2))
    predicted = mpc.F @ x0 + mpc.Phi @ moves.ravel()
    x = x0.copy()
    for i in range(mpc.tuning.np):
        x = model.A @ x + model.B @ (moves[i] if i < mpc.tuning.nc else np.zeros(2))
        np.testing.assert_allclose(predicted[2 * i : 2 * i + 2], model.C @ x, atol=1e-10)


@pytest.mark.parametrize("name", ["aggressive", "balanced", "conservative"])
def test_without_active_constraints_the_solve_equals_eq15(config: VehicleConfig, name: str) -> None:
    mpc = mpc_for(config, name)
    qp = problem_of(mpc)
    x = np.concatenate([np.zeros(4), [1.0, 0.0]])
    r = np.array([1.02, 0.0])
    u_prev = np.array([5.0, 5.0])
    closed_form = qp.unconstrained(x, r)
    # Eq. (15) by hand, from F and Φ, to check unconstrained() itself.
    Q = np.diag(np.tile(config.controller.tunings[name].output_weights, mpc.tuning.np))
    Rs = np.tile(r, mpc.tuning.np)
    by_hand = np.linalg.solve(
        qp.Phi.T @ Q @ qp.Phi + mpc.tuning.r_w * np.eye(16), qp.Phi.T @ Q @ (Rs - qp.F @ x)
    )
    np.testing.assert_allclose(closed_form, by_hand, atol=1e-10)
    _, lower, upper = qp.qp_vectors(x, r, u_prev)
    rows = qp.constraints @ closed_form
    assert np.all(rows > lower + 0.1) and np.all(rows < upper - 0.1), "case must be unconstrained"
    plan = mpc.solve(x, r, u_prev)
    assert plan.ok and plan.moves is not None
    np.testing.assert_allclose(plan.moves.ravel(), closed_form, atol=ACCURACY_N)


def test_active_amplitude_and_rate_limits_are_met_with_equality(config: VehicleConfig) -> None:
    """A 3 m step down: the first moves ride the rate limit, the plan reaches u_max."""
    mpc = mpc_for(config, "aggressive")
    x = np.concatenate([np.zeros(4), [0.0, 0.0]])
    u_prev = np.array([2.0, 2.0])
    plan = mpc.solve(x, np.array([3.0, 0.0]), u_prev)
    assert plan.ok and plan.du is not None and plan.moves is not None
    np.testing.assert_allclose(plan.du, [2.0, 2.0], atol=ACTIVE_TOL_N)  # rate limit, met
    assert np.all(plan.du <= 2.0)  # and never exceeded once applied
    np.testing.assert_allclose(plan.moves[1], [2.0, 2.0], atol=ACTIVE_TOL_N)  # second move too
    u_path = u_prev + np.cumsum(plan.moves, axis=0)
    assert np.max(u_path) == pytest.approx(10.0, abs=ACTIVE_TOL_N)  # amplitude limit reached
    assert np.all(u_path <= 10.0 + ACTIVE_TOL_N) and np.all(
        np.abs(plan.moves) <= 2.0 + ACTIVE_TOL_N
    )
    exact = exact_solution(mpc, x, np.array([3.0, 0.0]), u_prev)
    np.testing.assert_allclose(plan.moves.ravel(), exact, atol=ACCURACY_N)


def test_limits_hold_on_every_move_of_the_horizon(config: VehicleConfig) -> None:
    """Constraints on moves 2…Nc, not only on the first: a wide limit box would show it."""
    mpc = mpc_for(config, "aggressive")
    x = np.concatenate([np.zeros(4), [3.0, 0.0]])
    u_prev = np.array([1.0, 1.0])
    plan = mpc.solve(x, np.array([1.0, 0.0]), u_prev)  # 2 m step up: wants u below u_min
    assert plan.ok and plan.moves is not None
    u_path = u_prev + np.cumsum(plan.moves, axis=0)
    assert np.all(u_path >= 0.7 - 1e-5)
    assert np.sum(np.isclose(u_path, 0.7, atol=1e-4)) >= 2 * mpc.tuning.nc - 2  # held on the floor
    # The same problem with limits on the first move only would go below the floor later on.
    unconstrained_path = u_prev + np.cumsum(
        problem_of(mpc).unconstrained(x, np.array([1.0, 0.0])).reshape(-1, 2), axis=0
    )
    assert np.min(unconstrained_path[1:]) < 0.7


def test_applied_move_is_within_1e3_newton_of_the_exact_optimum_in_closed_loop(
    config: VehicleConfig, linear_plant: LinearPlant
) -> None:
    """Over the paper's set-point sequence on the linear plant, OSQP's first move vs DAQP."""
    controller = Controller(config, config.controller.tunings["aggressive"])
    state = controller.start(linear_plant.output())
    worst = 0.0
    active = 0
    rng = np.random.default_rng(11)
    for k in range(1500):
        reference = np.array([1.0 if k < 500 else 3.0 if k < 1000 else 2.0, 0.0])
        y = linear_plant.output() + rng.normal(0.0, [0.01, 0.002])
        exact = exact_solution(controller.mpc, state.estimate, reference, state.u_n)
        exact_first = controller.mpc.clip_move(exact[:2], state.u_n)
        result, state = controller.step(state, y, reference)
        assert result.plan.ok, result.plan.status
        worst = max(worst, float(np.max(np.abs(result.du_n - exact_first))))
        active += bool(np.any(np.isclose(result.u_n, [0.7, 10.0][0], atol=1e-6)))
        linear_plant.step(result.u_n)
    assert worst <= ACCURACY_N
    assert active > 0, "the run must exercise an active constraint"


def test_default_tolerances_miss_1e3_newton_and_configured_ones_meet_it(
    config: VehicleConfig,
) -> None:
    """Cold-started solves of random problems: OSQP's 1e-3 defaults err by more than 1e-3 N."""
    rng = np.random.default_rng(1)
    worst_default = worst_configured = 0.0
    for _ in range(200):
        x = np.concatenate(
            [rng.normal(0.0, [0.02, 0.01, 0.01, 0.005]), rng.uniform([0, -0.2], [4, 0.2])]
        )
        r = np.array([rng.uniform(0.0, 4.0), 0.0])
        u_prev = rng.uniform(0.7, 10.0, 2)
        exact_first = None
        for solver, name in ((OSQP_DEFAULTS, "default"), ({}, "configured")):
            mpc = mpc_for(config, "conservative", **solver)
            if exact_first is None:
                exact_first = mpc.clip_move(exact_solution(mpc, x, r, u_prev)[:2], u_prev)
            plan = mpc.solve(x, r, u_prev)
            assert plan.ok and plan.du is not None
            error = float(np.max(np.abs(plan.du - exact_first)))
            if name == "default":
                worst_default = max(worst_default, error)
            else:
                worst_configured = max(worst_configured, error)
    assert worst_default > ACCURACY_N
    assert worst_configured < ACCURACY_N / 10


@pytest.mark.parametrize(
    ("u_prev", "expected_path"),
    [
        (15.0, [13.0, 11.0]),  # above u_max = 10 (limits lowered at run time): down at −2 N/sample
        (-5.0, [-3.0, -1.0]),  # below u_min = 0.7: up at +2 N/sample
    ],
)
def test_outside_the_amplitude_limits_u_slews_back_at_the_maximum_rate(
    config: VehicleConfig, u_prev: float, expected_path: list[float]
) -> None:
    mpc = mpc_for(config, "balanced")
    x = np.concatenate([np.zeros(4), [2.0, 0.0]])
    previous = np.array([u_prev, u_prev])
    plan = mpc.solve(x, np.array([2.0, 0.0]), previous)
    assert plan.ok and plan.moves is not None, plan.status
    u_path = previous + np.cumsum(plan.moves, axis=0)
    np.testing.assert_allclose(u_path[:2, 0], expected_path, atol=1e-5)
    np.testing.assert_allclose(u_path[:2, 1], expected_path, atol=1e-5)
    assert np.all(np.abs(plan.moves) <= 2.0 + 1e-6)
    assert np.all((u_path[2:] >= 0.7 - 1e-5) & (u_path[2:] <= 10.0 + 1e-5)), "inside from move 3"


def test_limits_changed_at_run_time_keep_the_rate_limit(config: VehicleConfig) -> None:
    """A controller at 9 N given u_max = 4 N slews down 2 N per sample, never faster."""
    lowered = dataclasses.replace(config.limits, u_max_n=(4.0, 4.0))
    controller = Controller(config, limits=lowered)
    state = controller.start(np.array([1.0, 0.0]), np.array([9.0, 9.0]))
    history = [state.u_n.copy()]
    for _ in range(6):
        result, state = controller.step(state, np.array([1.0, 0.0]), np.array([3.0, 0.0]))
        assert result.plan.ok
        history.append(result.u_n.copy())
    steps = np.diff(np.array(history), axis=0)
    assert np.all(np.abs(steps) <= 2.0 + BOUND_TOL_N)
    np.testing.assert_allclose(np.array(history)[:3, 0], [9.0, 7.0, 5.0], atol=1e-6)
    assert np.all(np.array(history)[3:] <= 4.0 + BOUND_TOL_N)


def test_a_failed_solve_is_reported_and_not_applied(config: VehicleConfig) -> None:
    mpc = mpc_for(config, "conservative", max_iter=10)
    x = np.concatenate([np.zeros(4), [0.0, 0.0]])
    plan = mpc.solve(x, np.array([3.0, 0.0]), np.array([1.0, 1.0]))
    assert not plan.ok
    assert plan.status == "max_iter_reached"
    assert plan.du is None and plan.moves is None
    assert plan.iterations == 10


def test_every_plan_carries_status_iterations_and_time(config: VehicleConfig) -> None:
    mpc = mpc_for(config, "balanced")
    started = time.perf_counter()
    plan = mpc.solve(np.concatenate([np.zeros(4), [1.0, 0.0]]), np.array([2.0, 0.0]), np.ones(2))
    elapsed_s = time.perf_counter() - started
    assert plan.status == "solved" and plan.ok
    # Seconds, and of this call: not a bound on the machine's speed (that is the benchmark's).
    assert plan.iterations > 0 and 0.0 < plan.solve_time_s <= elapsed_s


def test_warm_start_cuts_iterations(config: VehicleConfig) -> None:
    """Re-solving a problem warm from its own solution takes fewer iterations than cold."""
    mpc = mpc_for(config, "balanced")
    x = np.concatenate([np.zeros(4), [3.0, 0.0]])
    args = (x, np.array([1.0, 0.0]), np.array([2.0, 2.0]))  # a 2 m step up: the floor is active
    cold = mpc.solve(*args)
    warm = mpc.solve(*args)
    assert cold.ok and warm.ok
    assert warm.iterations < cold.iterations


def test_solver_prints_nothing(config: VehicleConfig, capfd: pytest.CaptureFixture[str]) -> None:
    """Nothing on stdout or stderr, including the case with no active bound (osqp/osqp#785)."""
    mpc = mpc_for(config, "aggressive")
    x = np.concatenate([np.zeros(4), [1.0, 0.0]])
    for r in (1.0, 1.01, 3.0):
        assert mpc.solve(x, np.array([r, 0.0]), np.array([5.0, 5.0])).ok
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_the_paper_limits_are_per_thruster(config: VehicleConfig) -> None:
    limits = Limits((0.7, 0.7), (10.0, 3.0), (-2.0, -0.5), (2.0, 0.5))
    tuning = Tuning(np=30, nc=4, r_w=0.5, r_o=50.0, output_weights=(1.0, 1.0))
    settings = SolverSettings(eps_abs=1e-6, eps_rel=1e-6, max_iter=4000, time_limit_s=0.05)
    mpc = make_mpc(design_model(config.vehicle, 0.1), tuning, limits, settings)
    plan = mpc.solve(np.concatenate([np.zeros(4), [0.0, 0.0]]), np.array([3.0, 0.0]), np.ones(2))
    assert plan.ok and plan.moves is not None
    u_path = 1.0 + np.cumsum(plan.moves, axis=0)
    assert np.all(u_path[:, 1] <= 3.0 + 1e-5) and np.all(np.abs(plan.moves[:, 1]) <= 0.5 + 1e-5)
    assert np.max(np.abs(plan.moves[:, 0])) > 0.5 + 1e-3, "the front thruster has the wider limit"


def test_the_fast_osqp_path_solves_exactly_what_the_public_api_does(
    config: VehicleConfig, linear_plant: LinearPlant
) -> None:
    """The bound-object path of OsqpSolver (the default) against OSQP's public update/solve."""
    tuning = config.controller.tunings["conservative"]
    # No wall-clock cap that a loaded machine could hit on one path and not the other.
    settings = dataclasses.replace(config.controller.solver, time_limit_s=1.0)
    controller = Controller(config, tuning, solver=settings)
    problem = MpcProblem(controller.model, tuning, config.limits)
    public = OsqpSolver(problem, settings, public=True)
    assert public._bound is None and isinstance(controller.mpc.solver, OsqpSolver)
    assert controller.mpc.solver._bound is not None, "osqp 1.x has the bound solver"
    state = controller.start(linear_plant.output())
    for k in range(300):
        reference = np.array([1.0 if k < 150 else 3.0, 0.0])
        q, lower, upper = (
            v.copy() for v in problem.qp_vectors(state.estimate, reference, state.u_n)
        )
        other = public.solve(q, lower, upper)
        result, state = controller.step(state, linear_plant.output(), reference)
        assert other.solution is not None and result.plan.moves is not None
        np.testing.assert_array_equal(other.solution, result.plan.moves.ravel())
        linear_plant.step(result.u_n)
