"""The drag-aware formulation: blocking (B1), prediction (B3), the QP against an exact solver,
the Kalman filter, the hold without noise bias, handover and fallback (docs/model.md, (B))."""

from __future__ import annotations

import dataclasses

import daqp
import numpy as np
import pytest
from scipy.linalg import expm

from autopilot.config import VehicleConfig
from autopilot.config.control import Tuning
from autopilot.core.control.controller import Controller
from autopilot.core.control.drag_aware.blocks import (
    ROLLOUT_MAX_WINDOW,
    block_starts,
    rollout_windows,
)
from autopilot.core.control.drag_aware.kalman import N_ESTIMATE, DragKalman
from autopilot.core.control.drag_aware.model import RigidBodyModel
from autopilot.core.control.drag_aware.problem import BlockedProblem
from autopilot.core.control.formulation import ControllerState
from autopilot.core.vehicle.params import ParamTable
from autopilot.errors import ModelError
from autopilot.mavlink.mission_items import waypoint
from sitl.closed_loop import RunOutcome, closed_loop

EXACT_TOL_N = 1e-6
"""The required agreement of the first move against an exact solver (DAQP, cold)."""
BIAS_GOAL_M = 0.002
"""The goal on the hold's mean depth error with 1 cm depth noise."""
PREDICTION_TOL_M = 1e-9
BOUND_TOL_N = 1e-9
GUARD_BETWEEN_CHECKS_M = 2e-3
"""How far the plan may pass the guard between two of its checks (a rollout window apart)."""


@pytest.fixture(scope="module")
def tuning(config: VehicleConfig) -> Tuning:
    return config.controller.tunings["drag_aware"]


def offline(config: VehicleConfig) -> VehicleConfig:
    """No wall-clock cap on the solver, so a loaded machine cannot change a test's flight."""
    solver = dataclasses.replace(config.controller.solver, time_limit_s=1.0)
    return dataclasses.replace(
        config, controller=dataclasses.replace(config.controller, solver=solver)
    )


@pytest.mark.parametrize(("np_", "nc"), [(1, 1), (10, 1), (10, 10), (60, 8), (148, 9), (300, 30)])
def test_blocks_span_the_horizon_from_one_sample_and_grow(np_: int, nc: int) -> None:
    starts = block_starts(np_, nc)
    lengths = np.diff(starts)
    assert starts[0] == 0 and starts[-1] == np_ and len(lengths) == nc
    assert np.all(lengths >= 1)
    assert lengths[0] == 1 or nc == 1, "the first move is one sample's"
    if nc > 2:  # geometric growth, up to rounding of one sample
        assert np.all(np.diff(lengths) >= -1)
        assert lengths[-1] > lengths[0] or np_ == nc
    windows = rollout_windows(starts)
    assert set(starts) <= set(windows), "rollout windows refine the blocks"
    assert np.max(np.diff(windows)) <= ROLLOUT_MAX_WINDOW


def test_blocking_needs_ordered_horizons() -> None:
    with pytest.raises(ModelError, match="Np"):
        block_starts(4, 5)


def test_the_model_is_the_zero_order_hold_of_eqs_1_and_2(config: VehicleConfig) -> None:
    """A, B, E against e^(A_c h) built independently, heave as a double integrator with drag."""
    v = config.vehicle
    model = RigidBodyModel.from_vehicle(v, 0.1, 0.0)
    m, inertia = v.mass_heave_kg, v.inertia_pitch_kg_m2
    h = 0.1
    np.testing.assert_allclose(model.A[:2, :2], [[1.0, h], [0.0, 1.0]], atol=1e-15)
    np.testing.assert_allclose(model.B[:2, 0], [h * h / (2 * m), h / m], rtol=1e-12)
    np.testing.assert_allclose(model.E[:2, 0], model.B[:2, 0], rtol=1e-12)
    pitch = np.array([[0.0, 1.0], [-v.z_g_m * v.weight_n / inertia, 0.0]])
    np.testing.assert_allclose(model.A[2:, 2:], expm(pitch * h), rtol=1e-12)
    assert model.heave_drag == pytest.approx(0.5 * v.rho_kg_m3 * v.ref_area_m2 * v.c_dw)


def simulate(problem: BlockedProblem, x_in: np.ndarray, levels: np.ndarray) -> np.ndarray:
    """(B3) by brute force: (B2) stepped sample by sample, each window's remainder held."""
    model, tuning = problem.model, problem.tuning
    starts, windows = problem.starts, problem.rollout.window_of_sample
    x = x_in[:4].copy()
    d = x_in[4:6]
    remainders = x_in[6:]
    outputs = []
    for j in range(tuning.np):
        block = int(np.searchsorted(starts, j, side="right")) - 1
        u = levels[2 * block : 2 * block + 2]
        g = np.array([-model.surplus_n + d[0] + remainders[windows[j]], d[1]])
        x = model.A @ x + model.B @ u + model.E @ g
        outputs.append([x[0], x[2]])
    return np.array(outputs)


def test_the_prediction_is_the_model_stepped_forward(config: VehicleConfig, tuning: Tuning) -> None:
    model = RigidBodyModel.from_vehicle(config.vehicle, 0.1, 0.05)
    problem = BlockedProblem(model, tuning, config.limits)
    rng = np.random.default_rng(3)
    x_in = np.concatenate(
        [
            rng.normal(0, [1.0, 0.2, 0.05, 0.02]),
            rng.normal(0, [2.0, 0.3]),
            rng.normal(0, 3.0, problem.rollout.windows),
        ]
    )
    levels = rng.uniform(0.7, 10.0, 2 * tuning.nc)
    predicted = problem.predicted_outputs(x_in, np.append(levels, 0.0))
    np.testing.assert_allclose(predicted, simulate(problem, x_in, levels), atol=PREDICTION_TOL_M)


def test_the_cost_is_the_simulated_tracking_error_and_moves(
    config: VehicleConfig, tuning: Tuning
) -> None:
    """½zᵀHz + qᵀz differs between two plans by exactly what (B5) gives by simulation."""
    model = RigidBodyModel.from_vehicle(config.vehicle, 0.1, 0.05)
    problem = BlockedProblem(model, tuning, config.limits)
    rng = np.random.default_rng(4)
    x_in = np.concatenate(
        [[1.0, 0.0, 0.0, 0.0, 0.5, 0.0], rng.normal(0, 1.0, problem.rollout.windows)]
    )
    r, u_prev = np.array([2.5, 0.0]), np.array([2.0, 2.5])
    q, _, _ = (v.copy() for v in problem.qp_vectors(x_in, r, u_prev))
    weights = np.asarray(tuning.output_weights)

    def by_simulation(levels: np.ndarray) -> float:
        error = simulate(problem, x_in, levels) - r
        changes = np.diff(np.concatenate([u_prev, levels]).reshape(-1, 2), axis=0)
        return float(np.sum(weights * error**2) + tuning.r_w * np.sum(changes**2))

    def by_qp(levels: np.ndarray) -> float:
        z = np.append(levels, 0.0)
        return float(0.5 * z @ problem.H @ z + q @ z)

    a, b = rng.uniform(0.7, 10.0, (2, 2 * tuning.nc))
    assert by_qp(a) - by_qp(b) == pytest.approx(by_simulation(a) - by_simulation(b), rel=1e-9)


def test_the_sample_vectors_are_the_whole_maps_product(
    config: VehicleConfig, tuning: Tuning
) -> None:
    """qp_vectors multiplies only the rows that vary; the rest must be what M whole gives.

    M [x_in; r; u(k−1); 1] with the widened levels of an out-of-range u(k−1) and the guard
    rows of the direction not flown opened, over holds, descents, ascents and out-of-range thrust.
    """
    model = RigidBodyModel.from_vehicle(config.vehicle, 0.1, 0.05)
    problem = BlockedProblem(model, tuning, config.limits)
    n, nu, checks = problem.n_variables, 2 * tuning.nc, problem.rollout.windows
    rng = np.random.default_rng(5)
    seen = {"descent": 0, "ascent": 0, "widened": 0}
    for k in range(600):
        x = np.concatenate(
            [
                [rng.uniform(0.0, 4.0), rng.choice([-1.0, 0.0, 1.0]) * rng.uniform(0.0, 0.4)],
                rng.normal(0, [0.05, 0.02, 2.0, 0.3]),
                rng.normal(0, 3.0, checks),
            ]
        )
        r = np.array([rng.uniform(0.0, 4.0), rng.normal(0, 0.05)])
        u_prev = rng.uniform(-1.0, 12.0, 2) if k % 4 == 0 else rng.uniform(0.7, 10.0, 2)
        q, lower, upper = (v.copy() for v in problem.qp_vectors(x, r, u_prev))
        whole = problem.vector_map @ np.concatenate([x, r, u_prev, [1.0]])
        rows = len(lower)
        want_q, want_l, want_u = whole[:n], whole[n : n + rows], whole[n + rows :]
        outside = (u_prev < config.limits.u_min_n) | (u_prev > config.limits.u_max_n)
        if np.any(outside):
            seen["widened"] += 1
            reach = np.repeat(np.arange(1.0, tuning.nc + 1.0), 2)
            tiled = np.tile(u_prev, tuning.nc)
            lo, hi, du_lo, du_hi = (
                np.tile(bound, tuning.nc)
                for bound in (
                    config.limits.u_min_n,
                    config.limits.u_max_n,
                    config.limits.du_min_n,
                    config.limits.du_max_n,
                )
            )
            want_l[:nu] = np.minimum(lo, tiled + reach * du_hi)
            want_u[:nu] = np.maximum(hi, tiled + reach * du_lo)
        down, up = slice(n + nu, n + nu + checks), slice(n + nu + checks, rows)
        toward = r[0] - x[0]
        if x[1] > 0.02 and toward > 0.0:
            seen["descent"] += 1
        else:
            want_u[down] = 1e30
        if x[1] < -0.02 and toward < 0.0:
            seen["ascent"] += 1
        else:
            want_u[up] = 1e30
        for got, want in ((q, want_q), (lower, want_l), (upper, want_u)):
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    assert min(seen.values()) > 50, seen


def record(controller: Controller, steps: int, seed: int) -> list[tuple[np.ndarray, ...]]:
    """The QPs a controller solves flying the tank test's first steps against the SITL."""
    problems: list[tuple[np.ndarray, ...]] = []
    solve = controller.mpc.solve

    def spy(x: np.ndarray, r: np.ndarray, u_prev: np.ndarray):  # type: ignore[no-untyped-def]
        problems.append((x.copy(), r.copy(), u_prev.copy()))
        return solve(x, r, u_prev)

    controller.mpc.solve = spy  # type: ignore[method-assign]
    config = controller.config
    sensors = dataclasses.replace(config.simulator.sensors, seed=seed)
    plant = dataclasses.replace(
        config, simulator=dataclasses.replace(config.simulator, sensors=sensors)
    )
    mission = (
        waypoint(0, 1.0, 20.0, 0.2),
        waypoint(1, 3.0, 20.0, 0.2),
        waypoint(2, 2.0, 20.0, 0.2),
    )
    for _ in closed_loop(plant, mission, controller=controller, max_duration_s=steps * 0.1):
        pass
    return problems


def test_the_first_move_equals_an_exact_solvers_on_recorded_problems(
    config: VehicleConfig, tuning: Tuning
) -> None:
    """Every QP of a flight (descent, braking, ascent, holds), solved cold by DAQP."""
    controller = Controller(offline(config), tuning)
    problems = record(controller, 1200, seed=7)
    problem = controller.mpc.problem
    fresh = Controller(offline(config), tuning).mpc  # the same warm-start history, replayed
    n = problem.n_variables
    worst, on_limit, guarded = 0.0, 0, 0
    for x, r, u_prev in problems:
        plan = fresh.solve(x, r, u_prev)
        assert plan.ok and plan.du is not None, plan.status
        q, lower, upper = (v.copy() for v in problem.qp_vectors(x, r, u_prev))
        solution, _, exitflag, _ = daqp.solve(problem.H, q, problem.constraints[n:], upper, lower)
        assert exitflag == 1
        exact = problem.clip_move(solution[:2] - u_prev, u_prev)
        worst = max(worst, float(np.max(np.abs(plan.du - exact))))
        on_limit += bool(np.any(np.isclose(u_prev + exact, 0.7)) or np.any(np.isclose(exact, 2.0)))
        guarded += bool(np.any(upper[n + 2 * tuning.nc :] < 1e29))
    assert worst <= EXACT_TOL_N
    assert on_limit > 50 and guarded > 50, "the flight must exercise the limits and the guard"


def fly(config: VehicleConfig, controller: Controller, mission: tuple, seed: int, seconds: float):  # type: ignore[no-untyped-def]
    sensors = dataclasses.replace(config.simulator.sensors, seed=seed)
    plant = dataclasses.replace(
        config, simulator=dataclasses.replace(config.simulator, sensors=sensors)
    )
    outcome: list[RunOutcome] = []
    return list(
        closed_loop(plant, mission, controller=controller, max_duration_s=seconds, outcome=outcome)
    )


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_hold_has_no_noise_bias(config: VehicleConfig, tuning: Tuning, seed: int) -> None:
    """1 cm depth noise, 2 m below the surface: the mean true depth error of the last minute."""
    assert config.simulator.sensors.depth_noise_m == pytest.approx(0.01)
    flown = fly(
        config, Controller(offline(config), tuning), (waypoint(0, 2.0, 300.0, 0.2),), seed, 150.0
    )
    samples = [s for s in flown if s.mission_seq >= 0]  # the first comes before arming
    last = [s.true_depth_m - s.depth_ref_m for s in samples if s.t_s >= 90.0]
    assert abs(float(np.mean(last))) <= BIAS_GOAL_M
    u = np.array([[s.u_front_n, s.u_rear_n] for s in samples])
    du = np.array([[s.du_front_n, s.du_rear_n] for s in samples])
    assert np.all(u >= 0.7 - BOUND_TOL_N) and np.all(u <= 10.0 + BOUND_TOL_N)
    assert np.all(np.abs(du) <= 2.0 + BOUND_TOL_N)


def test_the_filter_learns_a_heavier_vehicle_with_less_drag(
    config: VehicleConfig, tuning: Tuning
) -> None:
    """After the first descent the estimates of μ and δ_c are near the truth, +10 % and −30 %."""
    v = config.vehicle
    vehicle = dataclasses.replace(v, mass_heave_kg=1.1 * v.mass_heave_kg, c_dw=0.7 * v.c_dw)
    plant = dataclasses.replace(config, vehicle=vehicle)
    controller = Controller(offline(config), tuning)
    states: list[ControllerState] = []
    step = controller.step

    def keep(state: ControllerState, y: np.ndarray, r: np.ndarray, speed: float = 0.0):  # type: ignore[no-untyped-def]
        result, following = step(state, y, r, speed)
        states.append(following)
        return result, following

    controller.step = keep  # type: ignore[method-assign]
    fly(plant, controller, (waypoint(0, 2.0, 30.0, 0.2),), 1, 40.0)
    learned = states[-1].kalman
    assert learned is not None
    assert learned.mass_error == pytest.approx(0.1, abs=0.05)
    assert learned.drag_error == pytest.approx(-0.3, abs=0.15)


def test_at_hover_the_filter_is_the_steady_state_kalman_filter(
    config: VehicleConfig, tuning: Tuning
) -> None:
    """Held at rest, the covariance stays the Riccati solution it started from (z, w, d_F)."""
    assert tuning.drag_aware is not None
    model = RigidBodyModel.from_vehicle(config.vehicle, 0.1, tuning.drag_aware.drag_slope_speed_m_s)
    kalman = DragKalman(model, tuning.drag_aware)
    state = kalman.initial(np.array([1.0, 0.0]))
    v = config.vehicle
    share = np.array([-v.x_rear_m, v.x_front_m]) / (v.x_front_m - v.x_rear_m)
    hover = v.buoyancy_surplus_n * share  # the buoyancy held with no pitch moment
    for _ in range(50):
        estimate, covariance = kalman.correct(state, np.array([1.0, 0.0]))
        state = kalman.predict(estimate, covariance, hover)
    np.testing.assert_allclose(
        state.covariance[:3, :3], kalman.steady_covariance[:3, :3], rtol=1e-6, atol=1e-14
    )
    assert len(state.estimate) == N_ESTIMATE
    np.testing.assert_allclose(state.estimate[[1, 3, 4, 5]], 0.0, atol=1e-9)


def test_handover_between_the_formulations_is_bumpless_in_a_hold(
    config: VehicleConfig, tuning: Tuning
) -> None:
    """Paper → drag-aware → paper, holding 1 m: the thrust moves by little at each swap."""
    paper = Controller(offline(config), config.controller.tunings["aggressive"])
    drag = Controller(offline(config), tuning)
    y, r = np.array([1.0, 0.0]), np.array([1.0, 0.0])
    hover = np.array([1.885, 2.115])  # B − W = 4 N split by the lever arms: no pitch moment
    state = paper.start(y, hover)
    for _ in range(100):
        result, state = paper.step(state, y, r)
    state = drag.handover(state)
    assert state.kalman is not None and state.fallback_count == 0
    result, state = drag.step(state, y, r)
    assert result.plan.ok and float(np.max(np.abs(result.du_n))) < 0.2
    state = paper.handover(state)
    assert state.kalman is None
    result, state = paper.step(state, y, r)
    assert result.plan.ok and float(np.max(np.abs(result.du_n))) < 0.2


def test_a_failed_solve_flies_the_last_plans_next_move(
    config: VehicleConfig, tuning: Tuning
) -> None:
    controller = Controller(offline(config), tuning)
    state = controller.start(np.array([0.0, 0.0]))
    y, r = np.array([0.0, 0.0]), np.array([2.0, 0.0])
    for _ in range(5):
        result, state = controller.step(state, y, r)
    assert state.last_moves is not None and len(state.last_moves) == tuning.np - 1
    planned = state.last_moves[0].copy()
    broken_solver = dataclasses.replace(config.controller.solver, max_iter=10, time_limit_s=1e-12)
    broken = Controller(config, tuning, solver=broken_solver)
    u_before = state.u_n
    result, following = broken.step(state, y, r)
    assert not result.plan.ok and result.fallback and not result.degraded
    np.testing.assert_allclose(result.du_n, broken.mpc.clip_move(planned, u_before))
    assert following.kalman is not None and following.fallback_count == 1


def test_the_guard_keeps_the_planned_depth_within_the_margin(
    config: VehicleConfig, tuning: Tuning
) -> None:
    """Descending at 0.2 m/s 0.8 m above the set-point: no planned sample beyond r + margin."""
    assert tuning.drag_aware is not None
    controller = Controller(offline(config), tuning)
    problem = controller.mpc.problem
    assert isinstance(problem, BlockedProblem)
    state = controller.start(np.array([2.2, 0.0]), np.array([6.0, 6.0]))
    assert state.kalman is not None
    state = dataclasses.replace(
        state,
        kalman=dataclasses.replace(state.kalman, estimate=np.array([2.2, 0.2, 0, 0, 0, 0, 0, 0.0])),
    )
    result, _ = controller.step(state, np.array([2.2, 0.0]), np.array([3.0, 0.0]))
    assert result.plan.ok and result.plan.moves is not None
    levels = state.u_n + np.cumsum(result.plan.moves, axis=0)[list(problem.starts[:-1])]
    x_in = controller._core._x_in  # type: ignore[union-attr]
    depth = problem.predicted_outputs(x_in, np.append(levels.ravel(), 0.0))[:, 0]
    margin = tuning.drag_aware.overshoot_margin_m
    checked = depth[problem.rollout.ends - 1]  # the guard holds at each window's end exactly
    assert np.max(checked) <= 3.0 + margin + 1e-6
    assert np.max(depth) <= 3.0 + margin + GUARD_BETWEEN_CHECKS_M
    unguarded = dataclasses.replace(
        tuning, drag_aware=dataclasses.replace(tuning.drag_aware, overshoot_margin_m=10.0)
    )
    other = Controller(offline(config), unguarded)
    loose, _ = other.step(state, np.array([2.2, 0.0]), np.array([3.0, 0.0]))
    assert loose.plan.moves is not None
    loose_levels = state.u_n + np.cumsum(loose.plan.moves, axis=0)[list(problem.starts[:-1])]
    loose_depth = problem.predicted_outputs(x_in, np.append(loose_levels.ravel(), 0.0))[:, 0]
    assert np.max(loose_depth) > np.max(depth), "without the guard the plan overshoots further"


def test_the_parameters_build_the_full_drag_aware_tuning(config: VehicleConfig) -> None:
    """MPC_TUNING selects it with every MPC_DA_* value; MPC_FORM turns a paper tuning into one."""
    table = ParamTable(config)
    index = list(config.controller.tunings).index("drag_aware")
    values, reason = table.propose(table.defaults(), "MPC_TUNING", float(index))
    assert reason is None
    resolved, reason = table.build(values)
    assert reason is None and resolved is not None
    assert resolved.tuning == config.controller.tunings["drag_aware"]
    assert resolved.tuning_name == "drag_aware"
    values, reason = table.propose(values, "MPC_DA_OVER", 0.05)
    assert reason is None
    changed, _ = table.build(values)
    assert changed is not None and changed.tuning_name == "drag_aware*"
    assert changed.tuning.drag_aware is not None
    assert changed.tuning.drag_aware.overshoot_margin_m == pytest.approx(0.05)
    assert Controller(config, changed.tuning).mpc.problem.margin_m == pytest.approx(0.05)  # type: ignore[attr-defined]
    # A paper tuning has no drag-aware settings: MPC_FORM cannot make it one, as its file could not.
    _, refused = table.propose(table.defaults(), "MPC_FORM", 1.0)
    assert refused is not None and refused.startswith("MPC_FORM")
    # The drag-aware tuning flies the paper's formulation and back, keeping its settings.
    paper, reason = table.propose(values, "MPC_FORM", 0.0)
    assert reason is None
    back, _ = table.build(paper)
    assert back is not None and back.tuning.formulation == "paper"
    assert Controller(config, back.tuning).mpc.problem.__class__.__name__ == "MpcProblem"
    _, refused = table.propose(values, "MPC_DA_ITER", 9.0)
    assert refused is not None and "MPC_DA_ITER" in refused
