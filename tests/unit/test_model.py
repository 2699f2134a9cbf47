"""The design model: signs of (4), ZOH (5) against scipy, and the augmented model (6)–(9)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import cont2discrete

from autopilot.config import VehicleConfig
from autopilot.core.control.model import augment, design_model, discretise_zoh, linear_model
from autopilot.errors import ModelError

TOL = 1e-12


def test_damping_and_restoring_terms_are_stabilising(config: VehicleConfig) -> None:
    A = linear_model(config.vehicle).A
    assert A[1, 1] < 0.0, "heave damping must oppose w (printed (4) has the wrong sign)"
    assert A[3, 3] < 0.0, "pitch damping must oppose q"
    assert A[3, 2] < 0.0, "a CG below the CB must restore pitch"
    assert np.all(np.linalg.eigvals(A).real <= TOL)


def test_thrust_directions_follow_the_frame(config: VehicleConfig) -> None:
    B = linear_model(config.vehicle).B
    assert B[1, 0] > 0.0 and B[1, 1] > 0.0, "positive thrust pushes the vehicle down (z down)"
    assert B[3, 0] < 0.0, "front thrust down pitches the nose down"
    assert B[3, 1] > 0.0, "rear thrust down pitches the nose up"


def test_values_of_the_linear_model(config: VehicleConfig) -> None:
    v = config.vehicle
    A = linear_model(v).A
    assert A[1, 1] == pytest.approx(-1000.0 * 0.08 * 0.0862 / (2 * 167.5))
    assert A[3, 2] == pytest.approx(-v.z_g_m * 540.0 / 70.0)
    assert A[3, 3] == pytest.approx(-1000.0 * 0.08 * 0.0131 / (2 * 70.0))


def test_zoh_equals_scipy_cont2discrete(config: VehicleConfig) -> None:
    model = linear_model(config.vehicle)
    for dt in (0.1, 0.05, 1.0):
        ours = discretise_zoh(model, dt)
        Ad, Bd, Cd, _, _ = cont2discrete((model.A, model.B, model.C, np.zeros((2, 2))), dt, "zoh")
        np.testing.assert_allclose(ours.A, Ad, atol=TOL)
        np.testing.assert_allclose(ours.B, Bd, atol=TOL)
        np.testing.assert_allclose(ours.C, Cd, atol=TOL)
        assert ours.dt_s == dt


def test_augmented_model_structure(config: VehicleConfig) -> None:
    discrete = discretise_zoh(linear_model(config.vehicle), 0.1)
    aug = augment(discrete)
    Am, Bm, Cm = discrete.A, discrete.B, discrete.C
    np.testing.assert_array_equal(aug.A[:4, :4], Am)
    np.testing.assert_array_equal(aug.A[:4, 4:], np.zeros((4, 2)))
    np.testing.assert_allclose(aug.A[4:, :4], Cm @ Am)
    np.testing.assert_array_equal(aug.A[4:, 4:], np.eye(2))
    np.testing.assert_allclose(aug.B, np.vstack([Bm, Cm @ Bm]))
    np.testing.assert_array_equal(aug.C, np.hstack([np.zeros((2, 4)), np.eye(2)]))


def test_augmented_model_reproduces_the_plant_output(config: VehicleConfig) -> None:
    """Driving (8)–(9) with Δu gives the same y(k) as driving (5) with u = Σ Δu."""
    discrete = discretise_zoh(linear_model(config.vehicle), 0.1)
    aug = design_model(config.vehicle, 0.1)
    rng = np.random.default_rng(3)
    xm = np.zeros(4)
    xm_prev = np.zeros(4)
    u = np.zeros(2)
    x_aug = np.concatenate([xm - xm_prev, discrete.C @ xm])
    for _ in range(200):
        du = rng.normal(0.0, 0.5, 2)
        u = u + du
        xm_prev, xm = xm, discrete.A @ xm + discrete.B @ u
        x_aug = aug.A @ x_aug + aug.B @ du
        np.testing.assert_allclose(aug.C @ x_aug, discrete.C @ xm, atol=1e-9)


def test_model_errors(config: VehicleConfig) -> None:
    model = linear_model(config.vehicle)
    with pytest.raises(ModelError, match="positive"):
        discretise_zoh(model, 0.0)
    with pytest.raises(ModelError, match="discrete"):
        augment(model)
    with pytest.raises(ModelError, match="already discrete"):
        discretise_zoh(discretise_zoh(model, 0.1), 0.1)
