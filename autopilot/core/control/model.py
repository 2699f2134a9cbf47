"""The linear design model: eq. (4) with consistent signs, ZOH (5), and the augmented model (6)–(9).

Frame: z positive down, θ positive nose-up, thrust positive downward. State
x = [z, w, θ, q] (depth m, heave rate m/s, pitch rad, pitch rate rad/s), inputs
u = [T_vf, T_vr] (N), outputs y = [z, θ].

Derivation (written out in ``docs/model.md``):

* Heave, from eq. (2) with cos θ ≈ 1 and the quadratic drag replaced by a linear one:
  ẇ = (T_vf + T_vr)/m_z − ρV^(2/3)k_z/(2m_z)·w. The constant W − B is not in the linear model:
  the integrator embedded by (6)–(9) absorbs it. The printed (4) has +ρV^(2/3)k_z/(2m_z),
  which would be negative damping; drag opposes motion, so the sign is minus.
* Pitch, from eq. (1) with sin θ ≈ θ: a downward thrust ahead of the CG (x > 0) pitches the nose
  down, giving −x·T/I_y. The CG hangs z_g below the centre of buoyancy, so gravity acting at the
  CG gives the restoring moment −z_g·W·sin θ: q̇ = −(x_vf T_vf + x_vr T_vr)/I_y − z_g W/I_y·θ
  − ρV^(2/3)k_q/(2I_y)·q. This agrees with the printed (4) in the restoring term and corrects
  its damping sign; eq. (1) as printed has the restoring term's sign reversed (an unstable
  pendulum for z_g > 0), and the simulator uses the corrected form.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm

from autopilot.config.vehicle import VehicleParams
from autopilot.errors import ModelError

Matrix = NDArray[np.float64]

N_STATES = 4
N_INPUTS = 2
N_OUTPUTS = 2


@dataclass(frozen=True)
class StateSpace:
    """x' = A x + B u, y = C x (continuous, or discrete at ``dt_s`` when it is set)."""

    A: Matrix
    B: Matrix
    C: Matrix
    dt_s: float | None = None

    def __post_init__(self) -> None:
        n = self.A.shape[0]
        if self.A.shape != (n, n):
            raise ModelError(f"A must be square, got {self.A.shape}")
        if self.B.shape[0] != n:
            raise ModelError(f"B must have {n} rows, got {self.B.shape}")
        if self.C.shape[1] != n:
            raise ModelError(f"C must have {n} columns, got {self.C.shape}")
        for name in ("A", "B", "C"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ModelError(f"{name} has non-finite entries")

    @property
    def n_states(self) -> int:
        return int(self.A.shape[0])

    @property
    def n_inputs(self) -> int:
        return int(self.B.shape[1])

    @property
    def n_outputs(self) -> int:
        return int(self.C.shape[0])


def linear_model(v: VehicleParams) -> StateSpace:
    """Continuous-time model (4) with the damping signs of eqs. (1)–(2) (see module docstring)."""
    heave_damping = v.rho_kg_m3 * v.ref_area_m2 * v.k_z / (2.0 * v.mass_heave_kg)
    pitch_damping = v.rho_kg_m3 * v.ref_area_m2 * v.k_q / (2.0 * v.inertia_pitch_kg_m2)
    restoring = v.z_g_m * v.weight_n / v.inertia_pitch_kg_m2
    A = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [0.0, -heave_damping, 0.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [0.0, 0.0, -restoring, -pitch_damping],
        ]
    )
    B = np.array(
        [
            [0.0, 0.0],
            [1.0 / v.mass_heave_kg, 1.0 / v.mass_heave_kg],
            [0.0, 0.0],
            [-v.x_front_m / v.inertia_pitch_kg_m2, -v.x_rear_m / v.inertia_pitch_kg_m2],
        ]
    )
    C = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    return StateSpace(A, B, C)


def discretise_zoh(model: StateSpace, dt_s: float) -> StateSpace:
    """Eq. (5): A_m = e^(A_p h), B_m = ∫₀ʰ e^(A_p τ) dτ B_p, C_m = C_p, from one exponential."""
    if model.dt_s is not None:
        raise ModelError("model is already discrete")
    if not dt_s > 0.0:
        raise ModelError(f"sample time must be positive, got {dt_s}")
    n, m = model.n_states, model.n_inputs
    block = np.zeros((n + m, n + m))
    block[:n, :n] = model.A
    block[:n, n:] = model.B
    phi = expm(block * dt_s)
    return StateSpace(phi[:n, :n].copy(), phi[:n, n:].copy(), model.C.copy(), dt_s)


def augment(model: StateSpace) -> StateSpace:
    """Eqs. (6)–(9): state [Δx_m(k); y(k)], input Δu(k), output y(k); the embedded integrator."""
    if model.dt_s is None:
        raise ModelError("augment needs the discrete model of (5)")
    n, q = model.n_states, model.n_outputs
    A = np.zeros((n + q, n + q))
    A[:n, :n] = model.A
    A[n:, :n] = model.C @ model.A
    A[n:, n:] = np.eye(q)
    B = np.vstack([model.B, model.C @ model.B])
    C = np.hstack([np.zeros((q, n)), np.eye(q)])
    return StateSpace(A, B, C, model.dt_s)


def design_model(v: VehicleParams, dt_s: float) -> StateSpace:
    """The augmented discrete model that the MPC and the observer are designed on."""
    return augment(discretise_zoh(linear_model(v), dt_s))
