"""(B7)–(B8) the drag-aware MPC's Kalman filter of the heave with the force and the relative errors
of mass and drag, and of the pitch with its moment; and its estimate in the paper's layout."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_are

from autopilot.config.control import DragAwareSettings
from autopilot.core.control.drag_aware import kernels
from autopilot.core.control.drag_aware.model import Matrix, RigidBodyModel, Vector

N_ESTIMATE = 8
"""ξ = [z, w, θ, q, d_F, d_M, δ_c, μ]."""
HEAVE = (0, 1, 4, 6, 7)
PITCH = (2, 3, 5)
"""ξ indices of the heave filter (z, w, d_F, δ_c, μ) and the pitch filter (θ, q, d_M)."""
STATE_REGULARISATION = 1e-8
"""Process noise variance per sample on the rigid-body states (0.1 mm, 0.1 mm/s, 0.1 mrad, …):
what the model leaves out besides the forces, and enough to keep the Riccati equation well posed."""


PARAMETER_MEMORY_S = 600.0
"""Correlation time of the mass and drag errors the filter estimates (B8): a learned error decays
toward the config's value over ten minutes, and its variance returns to the prior's."""
PARAMETER_BOUND = 0.5
"""The mass and drag estimates are kept within ±50 % of the config's values."""
N_HEAVE = 5
"""z, w, d_F, δ_c, μ."""


@dataclass(frozen=True)
class FilterState:
    """The Kalman filter's prediction ξ̂(k|k−1) and the heave covariance P(k|k−1)."""

    estimate: Vector
    """[z, w, θ, q, d_F, d_M, δ_c, μ]: δ_c, μ the relative errors of C_Dw and m_z."""
    covariance: Matrix
    """Of (z, w, d_F, δ_c, μ), 5×5; pitch runs on its steady-state gain (see DragKalman)."""

    @property
    def drag_error(self) -> float:
        return float(self.estimate[6])

    @property
    def mass_error(self) -> float:
        return float(self.estimate[7])


class DragKalman:
    """(B7)–(B9): the Kalman filter of the rigid body, its force disturbances and its parameters.

    Heave and pitch share no state, measurement or noise, so this is two filters. Heave is an
    extended Kalman filter of (z, w, d_F, δ_c, μ) with the measured depth: the true drag
    coefficient is C_Dw(1 + δ_c) and the true mass m_z(1 + μ), so an error in either is learned
    as what it is, a force that grows with w² or with the acceleration, instead of a constant
    force that the prediction would carry into the braking (the paper formulation's first
    error). δ_c and μ are first-order Gauss–Markov processes of correlation time
    :data:`PARAMETER_MEMORY_S`, whose stationary spread is the configured uncertainty: at hover
    they are unobservable and keep what was learned while moving. Pitch (θ, q, d_M), whose drag
    is small, runs on the steady-state gain of its hover model.
    """

    def __init__(self, model: RigidBodyModel, settings: DragAwareSettings) -> None:
        self.model = model
        self.settings = settings
        A, B, E = model.A, model.B, model.E
        h = model.dt_s
        self._pitch_a: list[list[float]] = A[2:, 2:].tolist()
        self._pitch_b: list[list[float]] = B[2:].tolist()
        self._pitch_e: list[float] = E[2:, 1].tolist()
        self._r_z = settings.depth_noise_m**2
        self._memory = math.exp(-h / PARAMETER_MEMORY_S)
        spread = 1.0 - self._memory**2
        self._noise = np.diag(
            [
                STATE_REGULARISATION,
                STATE_REGULARISATION,
                settings.force_noise_n**2,
                spread * settings.drag_uncertainty**2,
                spread * settings.mass_uncertainty**2,
            ]
        )
        # At hover: z, w, d_F are the double integrator with a force; δ_c, μ unobservable.
        heave = np.eye(3)
        heave[0, 1], heave[0, 2], heave[1, 2] = h, 0.5 * h * h / model.mass_kg, h / model.mass_kg
        steady = self._steady(heave, self._noise[:3, :3], self._r_z)
        self.steady_covariance = np.zeros((N_HEAVE, N_HEAVE))
        self.steady_covariance[:3, :3] = steady
        self.steady_covariance[3, 3] = settings.drag_uncertainty**2
        self.steady_covariance[4, 4] = settings.mass_uncertainty**2
        pitch_a = np.eye(3)
        pitch_a[:2, :2] = A[2:, 2:]
        pitch_a[:2, 2] = E[2:, 1]
        pitch_p = self._steady(
            pitch_a,
            np.diag([STATE_REGULARISATION, STATE_REGULARISATION, settings.moment_noise_n_m**2]),
            settings.pitch_noise_rad**2,
        )
        self.pitch_gain = pitch_p[:, 0] / (pitch_p[0, 0] + settings.pitch_noise_rad**2)
        """The steady current-estimate gain of (θ, q, d_M) from the pitch measurement."""
        g0, g1, g2 = self.pitch_gain.tolist()
        self._pitch_gains = (float(g0), float(g1), float(g2))
        # predict's constants in the order kernels.predict reads them.
        self._predict_params = np.concatenate(
            (
                [h, model.mass_kg, model.heave_drag, model.surplus_n, model.pitch_drag],
                [self._memory],
                A[2:, 2:].ravel(),
                B[2:].ravel(),
                E[2:, 1],
                np.diag(self._noise),
            ),
            dtype=float,
        )

    @staticmethod
    def _steady(A: Matrix, Q: Matrix, r: float) -> Matrix:
        """The steady prior covariance of a three-state filter measuring its first state."""
        C = np.array([[1.0, 0.0, 0.0]])
        return np.asarray(solve_discrete_are(A.T, C.T, Q, np.array([[r]])))

    def initial(self, y0: Vector) -> FilterState:
        """At rest at the measured depth and pitch, the config's model, the steady covariance."""
        estimate = np.zeros(N_ESTIMATE)
        estimate[0], estimate[2] = float(y0[0]), float(y0[1])
        return FilterState(estimate, self.steady_covariance.copy())

    def heave_acceleration(self, estimate: Vector, thrust_n: float) -> float:
        """(B7): ẇ = (F − (B − W) + d_F − c(1 + δ_c)|w|w) / (m_z(1 + μ)), m/s²."""
        m = self.model
        w, d_f, drag_error, mass_error = (float(estimate[i]) for i in (1, 4, 6, 7))
        force = thrust_n - m.surplus_n + d_f - m.heave_drag * (1.0 + drag_error) * abs(w) * w
        return force / (m.mass_kg * (1.0 + mass_error))

    def correct(self, state: FilterState, y: Vector) -> tuple[Vector, Matrix]:
        """ξ̂(k|k) and the heave P(k|k) from the prediction and the measurement y(k).

        Heave: the scalar update of (z, w, d_F, δ_c, μ) with the gain K = P[:, 0] / (P[0, 0] + r)
        and P − K S Kᵀ (the Joseph form's value for a scalar measurement, symmetric by
        construction), δ_c and μ kept within ±:data:`PARAMETER_BOUND`. Pitch: its steady gain on the
        pitch innovation. Computed by :func:`~autopilot.core.control.drag_aware.kernels.correct`.
        """
        estimate = np.empty(N_ESTIMATE)
        covariance = np.empty((N_HEAVE, N_HEAVE))
        g0, g1, g2 = self._pitch_gains
        kernels.correct(
            state.estimate,
            state.covariance,
            y[0],
            y[1],
            self._r_z,
            g0,
            g1,
            g2,
            PARAMETER_BOUND,
            estimate,
            covariance,
        )
        return estimate, covariance

    def predict(self, estimate: Vector, covariance: Matrix, u_n: Vector) -> FilterState:
        """ξ̂(k+1|k), P(k+1|k) with the thrust u(k) applied over the sample.

        (B7) one step: z' = z + h w + ½h² a, w' = w + h a with a of :meth:`heave_acceleration`,
        pitch by its rows of (B2) with the moment d_M − c_q|q|q, δ_c and μ decaying by their
        memory; P' = J P Jᵀ + Q with J = ∂(z', w', d_F', δ_c', μ')/∂(z, w, d_F, δ_c, μ).
        Computed by :func:`~autopilot.core.control.drag_aware.kernels.predict`.
        """
        following = np.empty(N_ESTIMATE)
        propagated = np.empty((N_HEAVE, N_HEAVE))
        kernels.predict(
            self._predict_params, estimate, covariance, u_n[0], u_n[1], following, propagated
        )
        return FilterState(following, propagated)

    def from_balance(self, y_m: Vector, velocity: Vector, u_n: Vector) -> Vector:
        """ξ̂ at ``y_m`` moving at (w, q) = ``velocity``, with d̂ such that ``u_n`` holds it steady.

        Used when the formulation takes over from another: bumpless in a hold.
        """
        m = self.model
        w, q = float(velocity[0]), float(velocity[1])
        estimate = np.zeros(N_ESTIMATE)
        estimate[:4] = (float(y_m[0]), w, float(y_m[1]), q)
        thrust = float(u_n[0] + u_n[1])
        estimate[4] = m.surplus_n - thrust + m.heave_drag * abs(w) * w
        # Pitch unaccelerated: the q row of (B2) with q' = q, solved for d_M.
        (_, _), (p10, p11) = self._pitch_a
        (_, _), (b10, b11) = self._pitch_b
        moment = q - p10 * float(y_m[1]) - p11 * q - b10 * float(u_n[0]) - b11 * float(u_n[1])
        estimate[5] = moment / self._pitch_e[1] + m.pitch_drag * abs(q) * q
        return estimate


def paper_layout(estimate: Vector, dt_s: float) -> Vector:
    """ξ̂ as the paper's x̂ = [Δx̂_m; ŷ] of (8)–(9), for readers of that layout (heave telemetry).

    Δz ≈ h·w and Δθ ≈ h·q over one sample; the accelerations' increments are left at zero.
    """
    return np.array(
        [dt_s * estimate[1], 0.0, dt_s * estimate[3], 0.0, estimate[0], estimate[2]], dtype=float
    )


def velocities_from_paper(estimate: Vector, dt_s: float) -> tuple[Vector, Vector]:
    """(ŷ, (w, q)) from the paper's x̂ = [Δx̂_m; ŷ]: the inverse of :func:`paper_layout`."""
    return np.array([estimate[4], estimate[5]]), np.array([estimate[0], estimate[2]]) / dt_s
