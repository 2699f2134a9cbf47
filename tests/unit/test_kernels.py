"""The drag-aware MPC's kernels (autopilot/core/control/drag_aware/kernels.py): both paths, compiled
(_kernels.c) and Python, against the formulas written out with numpy here, and against each
other bit for bit; (B4)'s rollout and (B7)–(B8)'s correction give the oracle's floats exactly,
the prediction its estimate exactly and its covariance to rounding (the oracle's J P Jᵀ goes
through BLAS); a malformed buffer is refused with a clear error instead of being read out of
bounds."""

from __future__ import annotations

import math
import os
import shutil
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from autopilot.config import VehicleConfig
from autopilot.config.control import Tuning
from autopilot.core.control.drag_aware import kernels
from autopilot.core.control.drag_aware.kalman import (
    N_ESTIMATE,
    N_HEAVE,
    PARAMETER_BOUND,
    PARAMETER_MEMORY_S,
    STATE_REGULARISATION,
    DragKalman,
    FilterState,
)
from autopilot.core.control.drag_aware.model import RigidBodyModel
from autopilot.core.control.drag_aware.problem import BlockedProblem

try:
    from autopilot.core.control.drag_aware import _kernels
except ImportError:
    _kernels = None  # type: ignore[assignment]

Kernels = dict[str, Callable[..., None]]
PYTHON: Kernels = {
    "rollout": kernels.rollout_py,
    "correct": kernels.correct_py,
    "predict": kernels.predict_py,
}
COMPILED: Kernels | None = (
    None
    if _kernels is None
    else {"rollout": _kernels.rollout, "correct": _kernels.correct, "predict": _kernels.predict}
)

CASES = 400
COVARIANCE_TOL = 1e-12
"""Relative: the oracle's J P Jᵀ goes through BLAS, which may order and fuse its sums."""


@pytest.fixture(params=["Python", "compiled"])
def path(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> Iterator[Kernels]:
    """The kernels of one path, installed where the controller calls them."""
    chosen = PYTHON if request.param == "Python" else COMPILED
    if chosen is None:
        pytest.skip("the compiled kernels are not built in this environment")
    for name, function in chosen.items():
        monkeypatch.setattr(kernels, name, function)
    yield chosen


@pytest.fixture(scope="module")
def tuning(config: VehicleConfig) -> Tuning:
    return config.controller.tunings["drag_aware"]


@pytest.fixture(scope="module")
def problem(config: VehicleConfig, tuning: Tuning) -> BlockedProblem:
    return BlockedProblem(
        RigidBodyModel.from_vehicle(
            config.vehicle,
            config.controller.sample_time_s,
            tuning.drag_aware.drag_slope_speed_m_s if tuning.drag_aware else 0.1,
        ),
        tuning,
        config.limits,
    )


@pytest.fixture(scope="module")
def kalman(problem: BlockedProblem, tuning: Tuning) -> DragKalman:
    assert tuning.drag_aware is not None
    return DragKalman(problem.model, tuning.drag_aware)


def oracle_rollout(
    model: RigidBodyModel,
    steps: list[float],
    w: float,
    means: np.ndarray,
    force: float,
    drag_error: float,
    mass_error: float,
) -> np.ndarray:
    """DragRollout.__call__, written out."""
    inertia = model.mass_kg * (1.0 + mass_error)
    kappa = model.heave_drag * (1.0 + drag_error) / inertia
    drag_n, slope = kappa * model.mass_kg, model.drag_slope
    share = mass_error / (1.0 + mass_error)
    remainder = []
    for mean, dt in zip(means.tolist(), steps, strict=True):
        push = mean + force
        damping = kappa * abs(w)
        following = w + dt * (push / inertia - damping * w) / (1.0 + 2.0 * dt * damping)
        mid = 0.5 * (w + following)
        remainder.append(slope * mid - drag_n * abs(mid) * mid - share * push)
        w = following
    return np.array(remainder)


def oracle_correct(
    kalman: DragKalman, state: FilterState, y: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """DragKalman.correct, written out with numpy."""
    P = state.covariance
    column = P[:, 0]
    gain = column / (float(column[0]) + kalman.settings.depth_noise_m**2)
    k0, k1, k2, k3, k4 = (gain * (float(y[0]) - float(state.estimate[0]))).tolist()
    z, w, theta, q, d_f, d_m, drag_error, mass_error = state.estimate.tolist()
    g0, g1, g2 = kalman.pitch_gain.tolist()
    pitch = float(y[1]) - theta
    b = PARAMETER_BOUND
    estimate = np.array(
        [
            z + k0,
            w + k1,
            theta + g0 * pitch,
            q + g1 * pitch,
            d_f + k2,
            d_m + g2 * pitch,
            min(max(drag_error + k3, -b), b),
            min(max(mass_error + k4, -b), b),
        ]
    )
    return estimate, P - np.outer(gain, column)


def oracle_predict(
    kalman: DragKalman, estimate: np.ndarray, P: np.ndarray, u: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """DragKalman.predict, written out with numpy, its Jacobian built in full."""
    m = kalman.model
    h = m.dt_s
    z, w, theta, q, d_f, d_m, drag_error, mass_error = estimate.tolist()
    inertia = m.mass_kg * (1.0 + mass_error)
    drag = m.heave_drag * (1.0 + drag_error)
    accel = (float(u[0] + u[1]) - m.surplus_n + d_f - drag * abs(w) * w) / inertia
    (p00, p01), (p10, p11) = m.A[2:, 2:].tolist()
    (b00, b01), (b10, b11) = m.B[2:].tolist()
    e0, e1 = m.E[2:, 1].tolist()
    front, rear = float(u[0]), float(u[1])
    moment = d_m - m.pitch_drag * abs(q) * q
    memory = math.exp(-h / PARAMETER_MEMORY_S)
    following = np.array(
        [
            z + h * w + 0.5 * h * h * accel,
            w + h * accel,
            p00 * theta + p01 * q + b00 * front + b01 * rear + e0 * moment,
            p10 * theta + p11 * q + b10 * front + b11 * rear + e1 * moment,
            d_f,
            d_m,
            memory * drag_error,
            memory * mass_error,
        ]
    )
    partial = np.array(
        [
            -2.0 * drag * abs(w) / inertia,
            1.0 / inertia,
            -m.heave_drag * abs(w) * w / inertia,
            -accel / (1.0 + mass_error),
        ]
    )
    J = np.eye(N_HEAVE)
    J[3, 3] = J[4, 4] = memory
    J[0, 1:] = 0.5 * h * h * partial
    J[0, 1] += h
    J[1, 1:] = h * partial
    J[1, 1] += 1.0
    settings = kalman.settings
    spread = 1.0 - memory**2
    noise = np.diag(
        [
            STATE_REGULARISATION,
            STATE_REGULARISATION,
            settings.force_noise_n**2,
            spread * settings.drag_uncertainty**2,
            spread * settings.mass_uncertainty**2,
        ]
    )
    return following, J @ P @ J.T + noise


def random_covariance(rng: np.random.Generator) -> np.ndarray:
    root = rng.normal(size=(N_HEAVE, N_HEAVE)) * rng.uniform(1e-4, 1.0, size=N_HEAVE)
    return np.ascontiguousarray(root @ root.T + 1e-9 * np.eye(N_HEAVE))


def random_estimate(rng: np.random.Generator) -> np.ndarray:
    """Depths, speeds of both signs (the |w| branches), forces, and errors past the bound."""
    return np.array(
        [
            rng.uniform(0.0, 4.0),
            rng.uniform(-0.6, 0.6),
            rng.uniform(-0.3, 0.3),
            rng.uniform(-0.2, 0.2),
            rng.uniform(-20.0, 20.0),
            rng.uniform(-5.0, 5.0),
            rng.uniform(-0.7, 0.7),
            rng.uniform(-0.7, 0.7),
        ]
    )


def test_the_rollout_gives_the_oracles_floats(path: Kernels, problem: BlockedProblem) -> None:
    rollout = problem.rollout
    steps = [rollout.model.dt_s * n for n in np.diff([0, *rollout.ends.tolist()])]
    rng = np.random.default_rng(12)
    for _ in range(CASES):
        w0 = float(rng.uniform(-0.6, 0.6))
        means = rng.uniform(0.0, 20.0, size=rollout.windows)
        force = float(rng.uniform(-25.0, 25.0))
        errors = rng.uniform(-0.5, 0.5, size=2).tolist()
        expected = oracle_rollout(rollout.model, steps, w0, means, force, *errors)
        out = np.full(rollout.windows, np.nan)
        returned = rollout(w0, means, force, *errors, out=out)
        assert returned is out
        np.testing.assert_array_equal(out, expected)
        np.testing.assert_array_equal(rollout(w0, means, force, *errors), expected)


def test_the_correction_gives_the_oracles_floats(path: Kernels, kalman: DragKalman) -> None:
    rng = np.random.default_rng(13)
    clamped = 0
    for _ in range(CASES):
        state = FilterState(random_estimate(rng), random_covariance(rng))
        y = np.array([rng.uniform(0.0, 4.0), rng.uniform(-0.3, 0.3)])
        estimate, covariance = kalman.correct(state, y)
        expected_estimate, expected_covariance = oracle_correct(kalman, state, y)
        np.testing.assert_array_equal(estimate, expected_estimate)
        np.testing.assert_array_equal(covariance, expected_covariance)
        clamped += int(np.any(np.abs(estimate[6:]) == PARAMETER_BOUND))
    assert clamped > CASES // 10, "the bound on the mass and drag errors was exercised"


def test_the_kernels_may_write_over_their_inputs(
    path: Kernels, kalman: DragKalman, problem: BlockedProblem
) -> None:
    """An output that is its input's own buffer gets what a separate one would."""
    rng = np.random.default_rng(15)
    state = FilterState(random_estimate(rng), random_covariance(rng))
    y = np.array([1.5, 0.01])
    expected_estimate, expected_covariance = kalman.correct(state, y)
    estimate, P = state.estimate.copy(), state.covariance.copy()
    g0, g1, g2 = kalman.pitch_gain.tolist()
    r_z = kalman.settings.depth_noise_m**2
    path["correct"](estimate, P, y[0], y[1], r_z, g0, g1, g2, PARAMETER_BOUND, estimate, P)
    np.testing.assert_array_equal(estimate, expected_estimate)
    np.testing.assert_array_equal(P, expected_covariance)
    rollout = problem.rollout
    means = rng.uniform(0.0, 20.0, size=rollout.windows)
    expected = rollout(0.2, means, -3.0, 0.1, -0.1)
    np.testing.assert_array_equal(rollout(0.2, means, -3.0, 0.1, -0.1, out=means), expected)


def test_the_prediction_gives_the_oracles_estimate_and_covariance(
    path: Kernels, kalman: DragKalman
) -> None:
    rng = np.random.default_rng(14)
    for _ in range(CASES):
        estimate, P = random_estimate(rng), random_covariance(rng)
        u = rng.uniform(0.0, 10.0, size=2)
        state = kalman.predict(estimate, P, u)
        expected_estimate, expected_covariance = oracle_predict(kalman, estimate, P, u)
        np.testing.assert_array_equal(state.estimate, expected_estimate)
        scale = np.max(np.abs(expected_covariance))
        assert np.max(np.abs(state.covariance - expected_covariance)) <= COVARIANCE_TOL * scale
        np.testing.assert_array_equal(state.covariance, state.covariance.T)


def test_both_paths_give_the_same_floats(kalman: DragKalman, problem: BlockedProblem) -> None:
    """The compiled path and the Python path, bit for bit, on every kernel and output."""
    if COMPILED is None:
        pytest.skip("the compiled kernels are not built in this environment")
    rng = np.random.default_rng(16)
    rollout = problem.rollout
    for _ in range(CASES):
        args = (
            float(rng.uniform(-0.6, 0.6)),
            float(rng.uniform(-25.0, 25.0)),
            *rng.uniform(-0.5, 0.5, size=2).tolist(),
        )
        model = rollout.model
        constants = (model.mass_kg, model.heave_drag, model.drag_slope)
        means = rng.uniform(0.0, 20.0, size=rollout.windows)
        outs = [np.full(rollout.windows, np.nan) for _ in range(2)]
        for kernel, out in zip((PYTHON, COMPILED), outs, strict=True):
            kernel["rollout"](*args, *constants, means, rollout._steps, out)
        np.testing.assert_array_equal(outs[0], outs[1])
        estimate, P = random_estimate(rng), random_covariance(rng)
        y = (float(rng.uniform(0.0, 4.0)), float(rng.uniform(-0.3, 0.3)))
        gains = kalman.pitch_gain.tolist()
        u = rng.uniform(-2.0, 10.0, size=2).tolist()
        results = []
        for kernel in (PYTHON, COMPILED):
            e, c = np.empty(N_ESTIMATE), np.empty((N_HEAVE, N_HEAVE))
            kernel["correct"](estimate, P, *y, 1e-4, *gains, PARAMETER_BOUND, e, c)
            e2, c2 = np.empty(N_ESTIMATE), np.empty((N_HEAVE, N_HEAVE))
            kernel["predict"](kalman._predict_params, e, c, *u, e2, c2)
            results.append((e, c, e2, c2))
        for python, compiled in zip(*results, strict=True):
            np.testing.assert_array_equal(python, compiled)


def test_a_machine_with_a_compiler_builds_the_kernels() -> None:
    """The install compiled them where it could: the Python path is the fallback, not a silent
    loss of the compiled one."""
    compiler = os.environ.get("CC", "cc").split()[0]
    if shutil.which(compiler) is None:
        pytest.skip(f"no C compiler ({compiler}) on this machine")
    assert kernels.IMPLEMENTATION == "compiled"
    assert COMPILED is not None


@pytest.mark.parametrize("which", ["Python", "compiled"])
def test_malformed_buffers_are_refused(which: str, kalman: DragKalman) -> None:
    chosen = PYTHON if which == "Python" else COMPILED
    if chosen is None:
        pytest.skip("the compiled kernels are not built in this environment")
    correct, predict, rollout = chosen["correct"], chosen["predict"], chosen["rollout"]
    estimate = np.zeros(N_ESTIMATE)
    P = np.eye(N_HEAVE)
    out_e, out_p = np.empty(N_ESTIMATE), np.empty((N_HEAVE, N_HEAVE))
    args = (0.0, 0.0, 1e-4, 0.1, 0.1, 0.1, 0.5)
    with pytest.raises(ValueError, match="estimate must hold 8 floats, not 7"):
        correct(np.zeros(7), P, *args, out_e, out_p)
    with pytest.raises(TypeError, match="covariance must be a float64 array"):
        correct(estimate, np.eye(N_HEAVE, dtype=np.float32), *args, out_e, out_p)
    with pytest.raises(ValueError, match="C-contiguous"):
        correct(estimate, P, *args, out_e, np.zeros((N_HEAVE, N_HEAVE + 1))[:, :N_HEAVE])
    with pytest.raises((ValueError, BufferError), match=r"writable|read-only"):
        frozen = np.empty(N_ESTIMATE)
        frozen.flags.writeable = False
        correct(estimate, P, *args, frozen, out_p)
    with pytest.raises(TypeError):
        correct(estimate, P, *args, out_e)
    with pytest.raises((TypeError, ValueError)):  # not a float: C's TypeError, Python's float()
        predict(np.zeros(21), estimate, P, "front", 0.0, out_e, out_p)
    with pytest.raises(ValueError, match="params must hold 21 floats, not 20"):
        predict(np.zeros(20), estimate, P, 0.0, 0.0, out_e, out_p)
    with pytest.raises(ValueError, match="steps must hold 3 floats, not 2"):
        rollout(0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, np.zeros(3), np.zeros(2), np.zeros(3))
    with pytest.raises(ValueError, match="out must hold 3 floats, not 4"):
        rollout(0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, np.zeros(3), np.zeros(3), np.zeros(4))
