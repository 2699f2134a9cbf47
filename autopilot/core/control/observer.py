"""The predictor-form observer of eq. (19) on the augmented model (8)–(9).

x̂(k+1) = A x̂(k) + B Δu(k) + K_ob (y(k) − C x̂(k)), with x̂ = [Δx̂_m; ŷ].

The gain comes from discrete LQR duality (section 3): with P the stabilising solution of the
discrete algebraic Riccati equation for the pair (Aᵀ, Cᵀ) and weights Q_ob = q_ob·I,
R_ob = r_o·I, K_ob = A P Cᵀ (C P Cᵀ + R_ob)⁻¹, which is the transpose of the LQR gain of the dual
system scaled into predictor form; A − K_ob C then has all eigenvalues inside the unit circle.
A larger r_o trusts the measurement less and filters more noise. Initialisation as the paper
says: Δx̂_m(0) = 0 and ŷ(0) = y(0).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import solve_discrete_are

from autopilot.core.control.model import StateSpace
from autopilot.errors import ModelError

Vector = NDArray[np.float64]


def observer_gain(model: StateSpace, q_ob: float, r_o: float) -> NDArray[np.float64]:
    """K_ob of eq. (19) from the DARE of the dual system (Aᵀ, Cᵀ)."""
    if not (q_ob > 0.0 and r_o > 0.0):
        raise ModelError(f"observer weights must be positive, got q_ob={q_ob}, r_o={r_o}")
    A, C = model.A, model.C
    Q = q_ob * np.eye(model.n_states)
    R = r_o * np.eye(model.n_outputs)
    P = solve_discrete_are(A.T, C.T, Q, R)
    gain = A @ P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
    radius = float(max(abs(np.linalg.eigvals(A - gain @ C))))
    if not radius < 1.0:
        raise ModelError(f"observer is not stable: spectral radius of A − K C is {radius}")
    return np.asarray(gain)


class Observer:
    """Eq. (19) for a fixed gain; the estimate is a plain array owned by the caller."""

    def __init__(self, model: StateSpace, gain: NDArray[np.float64]) -> None:
        n, q, m = model.n_states, model.n_outputs, model.n_inputs
        if gain.shape != (n, q):
            raise ModelError(f"observer gain must be {n}×{q}, got {gain.shape}")
        self.model = model
        self.gain = gain
        self._n_dx = n - q
        self._closed = model.A - gain @ model.C
        # x̂(k+1) = [A − K C, B, K] [x̂(k); Δu(k); y(k)]: one matrix-vector product per sample.
        self._update_map = np.hstack([self._closed, model.B, gain])
        self._stacked = np.empty(n + m + q)

    @property
    def spectral_radius(self) -> float:
        return float(max(abs(np.linalg.eigvals(self._closed))))

    def initial(self, y0: Vector) -> Vector:
        """x̂(0) = [0; y(0)] as section 3 prescribes."""
        estimate = np.zeros(self.model.n_states)
        estimate[self._n_dx :] = y0
        return estimate

    def update(self, estimate: Vector, measurement: Vector, du: Vector) -> Vector:
        """x̂(k+1) from x̂(k), the measurement y(k) and the applied move Δu(k)."""
        np.concatenate((estimate, du, measurement), out=self._stacked)
        estimate_next: Vector = np.dot(self._update_map, self._stacked)
        return estimate_next
