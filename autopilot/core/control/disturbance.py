"""Beyond the paper, off by default: a heave-force disturbance observer and its feedforward.

Why. The integrator that (6)–(9) embed removes a constant disturbance, such as a change of
buoyancy, without a steady error, but how fast it does so is set by the same move weight r_w
that shapes the set-point response: the conservative tuning (r_w = 8) takes twice as long as
the aggressive one to recover from a buoyancy step. The paper's observer (19) is not the
bottleneck (its poles lie at 0.76 and 0.90 per sample with r_o = 50, about a second). This
option estimates the disturbance force directly and adds the change in that estimate to the
move, so disturbance rejection no longer depends on r_w; set-point steps, where the estimate
stays near zero, are left to the MPC.

Frame: z positive down, F = T_f + T_r the total thrust (positive pushing down), d an unknown
extra force on the vehicle along +z (a vehicle that becomes 5 N lighter has d = −5 N).

Model per sample h (heave of eq. (2) at θ ≈ 0, with the assumed quadratic drag of the config):

    a(k)   = (F(k) − (B − W) − ½ρV^(2/3) C_Dw |w| w + d) / m_z
    z(k+1) = z + h w + ½ h² a,   w(k+1) = w + h a,   d(k+1) = d

A steady-state Kalman filter in current-estimate form, its gain from the discrete Riccati
equation of the model linearised at w = 0, with process noise only on d (a random walk of
``force_noise_n`` per sample) and measurement noise ``depth_noise_m`` on z. A larger
``force_noise_n`` reacts faster and passes more depth noise into the thrust.

Feedforward. Each sample the move gets −(d̂(k) − d̂(k−1)), split between the thrusters so that
it adds no pitch moment (T_f : T_r = −x_r : x_f), and the sum is clipped to (17)–(18) by the
MPC's own clip, so the limits hold exactly as without the option. What the limits cut from the
feedforward is not carried over: the MPC's integrator removes the rest, as it would without
the option.

Pure: time is the sample index, the caller owns the state.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import solve_discrete_are

from autopilot.config.vehicle import VehicleParams
from autopilot.errors import ModelError

Vector = NDArray[np.float64]
Clip = Callable[[Vector, Vector], Vector]
"""The MPC's ``clip_move(du, u_prev)``: the move nearest du that meets (17)–(18)."""

RICCATI_REGULARISATION = 1e-12
"""Added to the state weight so the Riccati equation stays well posed with noise on d only."""


@dataclass(frozen=True)
class DisturbanceParams:
    """The option's two design numbers."""

    force_noise_n: float = field(metadata={"gt": 0.0})
    """Random-walk standard deviation of d per sample, N: the speed of the estimate."""
    depth_noise_m: float = field(metadata={"gt": 0.0})
    """Standard deviation of the measured depth the filter assumes, m."""


@dataclass(frozen=True)
class DisturbanceState:
    """The filter's prediction for this sample and the estimate already compensated."""

    predicted: Vector
    """x̂(k|k−1) = (z m, w m/s, d N)."""
    compensated_n: float
    """d̂ whose change has already been added to the moves."""


def kalman_gain(mass_kg: float, dt_s: float, force_noise_n: float, depth_noise_m: float) -> Vector:
    """The current-estimate gain M = P Cᵀ (C P Cᵀ + R)⁻¹ for (z, w, d) measured through z."""
    if not (mass_kg > 0.0 and dt_s > 0.0 and force_noise_n > 0.0 and depth_noise_m > 0.0):
        raise ModelError(
            "disturbance observer needs positive mass, sample time and noise levels, got "
            f"{mass_kg}, {dt_s}, {force_noise_n}, {depth_noise_m}"
        )
    h = dt_s
    A = np.array([[1.0, h, 0.5 * h * h / mass_kg], [0.0, 1.0, h / mass_kg], [0.0, 0.0, 1.0]])
    C = np.array([[1.0, 0.0, 0.0]])
    Q = np.diag([0.0, 0.0, force_noise_n**2]) + RICCATI_REGULARISATION * np.eye(3)
    R = np.array([[depth_noise_m**2]])
    P = solve_discrete_are(A.T, C.T, Q, R)
    gain = P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
    return np.asarray(gain[:, 0])


class DisturbanceFeedforward:
    """The heave-force estimate and the move it adds; ``adjust`` is the controller's hook."""

    def __init__(self, vehicle: VehicleParams, dt_s: float, params: DisturbanceParams) -> None:
        self.params = params
        self.dt_s = dt_s
        self.mass_kg = vehicle.mass_heave_kg
        self.surplus_n = vehicle.buoyancy_surplus_n
        self.drag = 0.5 * vehicle.rho_kg_m3 * vehicle.ref_area_m2 * vehicle.c_dw
        self.gain = kalman_gain(self.mass_kg, dt_s, params.force_noise_n, params.depth_noise_m)
        span = vehicle.x_front_m - vehicle.x_rear_m
        self.share = np.array([-vehicle.x_rear_m / span, vehicle.x_front_m / span])
        """How a change of total thrust splits so that it adds no pitch moment; sums to 1."""

    def predict(self, estimate: Vector, thrust_n: float) -> Vector:
        """x̂(k+1|k) from x̂(k|k) and the total thrust applied at k."""
        z, w, d = (float(v) for v in estimate)
        h = self.dt_s
        a = (thrust_n - self.surplus_n - self.drag * abs(w) * w + d) / self.mass_kg
        return np.array([z + h * w + 0.5 * h * h * a, w + h * a, d])

    def adjust(
        self,
        state: DisturbanceState | None,
        y: Vector,
        u_prev_n: Vector,
        du_n: Vector,
        clip: Clip,
    ) -> tuple[Vector, DisturbanceState]:
        """The move to apply instead of ``du_n``, and the next state (None: start from y)."""
        if state is None:
            state = DisturbanceState(np.array([float(y[0]), 0.0, 0.0]), 0.0)
        innovation = float(y[0]) - float(state.predicted[0])
        estimate = state.predicted + self.gain * innovation
        d_now = float(estimate[2])
        move = clip(du_n - (d_now - state.compensated_n) * self.share, u_prev_n)
        thrust = float(np.sum(u_prev_n + move))
        return move, DisturbanceState(self.predict(estimate, thrust), d_now)
