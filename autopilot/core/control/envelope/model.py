"""The design model at speed: eq. (4) with the vertical plane's terms, linearised about level
flight (θ = 0, w = 0, δ = 0) at the surge speed u and the propeller's thrust F_p.

From :mod:`autopilot.core.control.plane`, with s₁ = |u|, s₂ = u|u| and η = η(u):

    ẇ = [η (T_f + T_r) − (F_p + k_αZ s₂) θ − (c_z + k_αZ s₁) w − k_δZ s₂ δ] / m_z
    q̇ = [−η (x_f T_f + x_r T_r) + (k_αM s₂ − z_g W) θ + k_αM s₁ w − (c_q + c_qu s₁) q
          − k_δM s₂ δ] / I_y

c_z, c_q the linear damping of (4) (ρV^(2/3) k/2). At u = 0 and F_p = 0 this is
:func:`~autopilot.core.control.model.linear_model` with a column of zeros for δ: the tests hold
the two equal.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from autopilot.config.vehicle import VehicleParams
from autopilot.core.control.model import StateSpace, augment, linear_model
from autopilot.core.control.plane import Plane

N_INPUTS = 3
"""T_vf, T_vr (N) and δ (degrees)."""
FIN = 2
"""The sternplanes' column among the inputs."""


def plane_model(v: VehicleParams, plane: Plane, u_m_s: float, propeller_n: float) -> StateSpace:
    """The continuous model of the module docstring at speed ``u_m_s``."""
    hover = linear_model(v)
    eta = plane.efficiency(u_m_s)
    s1, s2 = abs(u_m_s), u_m_s * abs(u_m_s)
    A = hover.A.copy()
    A[1, 1] -= plane.hull_force_n * s1 / v.mass_heave_kg
    A[1, 2] -= (propeller_n + plane.hull_force_n * s2) / v.mass_heave_kg
    A[3, 1] += plane.hull_moment_n_m * s1 / v.inertia_pitch_kg_m2
    A[3, 2] += plane.hull_moment_n_m * s2 / v.inertia_pitch_kg_m2
    A[3, 3] -= plane.hull_damping_n_m_s * s1 / v.inertia_pitch_kg_m2
    B = np.zeros((4, N_INPUTS))
    B[:, :2] = hover.B * eta
    B[1, FIN] = -plane.fin_force_n * s2 / v.mass_heave_kg
    B[3, FIN] = -plane.fin_moment_n_m * s2 / v.inertia_pitch_kg_m2
    return StateSpace(A, B, hover.C)


TAYLOR_TERMS = 18
"""Terms of the exponential's series after scaling to a norm of at most 1/2: the remainder is
below 2⁻¹⁸/18! ≈ 6·10⁻²³ relative, far under double precision."""


def expm_small(matrix: NDArray[np.float64]) -> NDArray[np.float64]:
    """e^M by scaling and squaring a Taylor series: for the small matrices of (5), built every
    sample, a few products instead of SciPy's Padé set-up (ms per call on this machine)."""
    norm = float(np.abs(matrix).sum(axis=1).max())
    squarings = max(0, int(np.ceil(np.log2(norm))) + 1) if norm > 0.5 else 0
    scaled = matrix / 2.0**squarings
    result = np.eye(matrix.shape[0])
    term = np.eye(matrix.shape[0])
    for k in range(1, TAYLOR_TERMS + 1):
        term = term @ scaled / k
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


def scheduled_model(
    v: VehicleParams, plane: Plane, u_m_s: float, propeller_n: float, dt_s: float
) -> StateSpace:
    """The augmented discrete model (5)–(9) at the speed, as ``design_model`` is at rest (the
    exponential of (5) by :func:`expm_small`)."""
    continuous = plane_model(v, plane, u_m_s, propeller_n)
    n, m = continuous.n_states, continuous.n_inputs
    block = np.zeros((n + m, n + m))
    block[:n, :n] = continuous.A
    block[:n, n:] = continuous.B
    phi = expm_small(block * dt_s)
    discrete = StateSpace(phi[:n, :n].copy(), phi[:n, n:].copy(), continuous.C.copy(), dt_s)
    return augment(discrete)
