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

from autopilot.config.vehicle import VehicleParams
from autopilot.core.control.model import StateSpace, augment, discretise_zoh, linear_model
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


def scheduled_model(
    v: VehicleParams, plane: Plane, u_m_s: float, propeller_n: float, dt_s: float
) -> StateSpace:
    """The augmented discrete model (5)–(9) at the speed, as ``design_model`` is at rest."""
    return augment(discretise_zoh(plane_model(v, plane, u_m_s, propeller_n), dt_s))
