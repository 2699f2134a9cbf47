"""(B2) of the drag-aware MPC: the rigid body at θ ≈ 0 with buoyancy, quadratic drag and force
disturbances as a generalised force, and the sizes and array types the formulation shares."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from autopilot.config.vehicle import VehicleParams
from autopilot.core.control.model import (
    N_INPUTS,
    N_STATES,
    StateSpace,
    discretise_zoh,
    linear_model,
)

Vector = NDArray[np.float64]
Matrix = NDArray[np.float64]

N_X = N_STATES
"""Rigid-body states z, w, θ, q: the paper model's (1)–(2)."""
N_D = 2
"""Disturbance states d_F (N, down +) and d_M (N·m, nose-up +)."""
N_U = N_INPUTS


@dataclass(frozen=True)
class RigidBodyModel:
    """(B2) at sample time ``dt_s``: x(k+1) = A x + B u + E g, and the drag it moves into g."""

    A: Matrix
    B: Matrix
    E: Matrix
    dt_s: float
    mass_kg: float
    surplus_n: float
    """B − W of the config: positive is buoyant, a force up (−z)."""
    heave_drag: float
    """½ρV^(2/3)C_Dw, N/(m/s)²."""
    pitch_drag: float
    """½ρV^(2/3)C_Dq, N·m/(rad/s)²."""
    drag_slope: float
    """c_s of (B2): the linear heave damping inside A, N/(m/s)."""

    @classmethod
    def from_vehicle(
        cls, v: VehicleParams, dt_s: float, drag_slope_speed_m_s: float
    ) -> RigidBodyModel:
        area = 0.5 * v.rho_kg_m3 * v.ref_area_m2
        heave_drag, pitch_drag = area * v.c_dw, area * v.c_dq
        slope = 2.0 * heave_drag * drag_slope_speed_m_s
        m, inertia = v.mass_heave_kg, v.inertia_pitch_kg_m2
        Ac = np.zeros((N_X, N_X))
        Ac[0, 1] = Ac[2, 3] = 1.0
        Ac[1, 1] = -slope / m
        Ac[3, 2] = -v.z_g_m * v.weight_n / inertia  # the restoring moment of docs/model.md
        plant = linear_model(v)  # the thrust enters as in (4); the forces g as a second input
        Ec = np.array([[0.0, 0.0], [1.0 / m, 0.0], [0.0, 0.0], [0.0, 1.0 / inertia]])
        inputs = np.hstack([plant.B, Ec])
        discrete = discretise_zoh(StateSpace(Ac, inputs, plant.C), dt_s)  # (5), u and g held
        return cls(
            A=discrete.A,
            B=discrete.B[:, :N_U].copy(),
            E=discrete.B[:, N_U:].copy(),
            dt_s=dt_s,
            mass_kg=m,
            surplus_n=v.buoyancy_surplus_n,
            heave_drag=heave_drag,
            pitch_drag=pitch_drag,
            drag_slope=slope,
        )

    def drag_remainder(self, w_m_s: float) -> float:
        """The part of the heave drag that A does not hold: −c|w|w + c_s w, N (down +)."""
        return self.drag_slope * w_m_s - self.heave_drag * abs(w_m_s) * w_m_s
