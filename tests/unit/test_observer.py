"""The observer of eq. (19): stable, its gain matches two independent computations, it converges."""

from __future__ import annotations

import control
import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from autopilot.config import VehicleConfig
from autopilot.core.control.model import design_model
from autopilot.core.control.observer import Observer, observer_gain
from autopilot.errors import ModelError

GAIN_TOL = 1e-8


@pytest.mark.parametrize("r_o", [10.0, 50.0, 1.0, 500.0])
def test_observer_error_dynamics_are_stable(config: VehicleConfig, r_o: float) -> None:
    model = design_model(config.vehicle, 0.1)
    gain = observer_gain(model, 1.0, r_o)
    radius = max(abs(np.linalg.eigvals(model.A - gain @ model.C)))
    assert radius < 1.0
    assert Observer(model, gain).spectral_radius == pytest.approx(radius)


def test_gain_agrees_with_python_control_dlqr_on_the_dual(config: VehicleConfig) -> None:
    model = design_model(config.vehicle, 0.1)
    gain = observer_gain(model, 1.0, 50.0)
    K_dual, _, _ = control.dlqr(model.A.T, model.C.T, np.eye(6), 50.0 * np.eye(2))
    # The dual LQR gain is (R + C P Cᵀ)⁻¹ C P Aᵀ; eq. (19)'s predictor gain is its transpose.
    np.testing.assert_allclose(gain, np.asarray(K_dual).T, atol=GAIN_TOL)


def test_gain_agrees_with_filterpys_steady_state_kalman_filter(config: VehicleConfig) -> None:
    """filterpy's Kalman filter iterated to steady state: the predictor gain is A K_filter."""
    model = design_model(config.vehicle, 0.1)
    kf = KalmanFilter(dim_x=6, dim_z=2)
    kf.F, kf.H = model.A.copy(), model.C.copy()
    kf.Q, kf.R = np.eye(6), 50.0 * np.eye(2)
    kf.P = np.eye(6)
    previous = None
    for _ in range(20000):
        kf.predict()
        kf.update(np.zeros(2))
        if previous is not None and np.max(np.abs(kf.K - previous)) < 1e-14:
            break
        previous = kf.K.copy()
    np.testing.assert_allclose(observer_gain(model, 1.0, 50.0), model.A @ kf.K, atol=1e-7)


def test_initial_estimate_is_zero_increment_and_measured_output(config: VehicleConfig) -> None:
    model = design_model(config.vehicle, 0.1)
    observer = Observer(model, observer_gain(model, 1.0, 50.0))
    np.testing.assert_array_equal(
        observer.initial(np.array([1.25, -0.02])), [0, 0, 0, 0, 1.25, -0.02]
    )


def test_estimate_converges_to_the_true_augmented_state(config: VehicleConfig) -> None:
    model = design_model(config.vehicle, 0.1)
    observer = Observer(model, observer_gain(model, 1.0, 10.0))
    rng = np.random.default_rng(5)
    x_true = np.array([0.01, 0.02, -0.005, 0.001, 1.0, 0.05])
    estimate = observer.initial(np.zeros(2))
    first_error = np.linalg.norm(estimate - x_true)
    for _ in range(600):
        du = rng.normal(0.0, 0.3, 2)
        y = model.C @ x_true
        estimate = observer.update(estimate, y, du)
        x_true = model.A @ x_true + model.B @ du
    assert np.linalg.norm(estimate - x_true) < 1e-6 * first_error


def test_bad_weights_and_shapes(config: VehicleConfig) -> None:
    model = design_model(config.vehicle, 0.1)
    with pytest.raises(ModelError, match="positive"):
        observer_gain(model, 1.0, 0.0)
    with pytest.raises(ModelError, match="gain"):
        Observer(model, np.zeros((6, 3)))
