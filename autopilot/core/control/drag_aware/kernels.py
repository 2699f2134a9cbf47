"""The drag-aware MPC's three float recursions: (B4)'s rollout and (B7)–(B8)'s Kalman correction
and prediction, compiled when the install built ``_kernels.c``, else in Python.

Both paths take the same arguments and write the same floats: each product is written in the
same order in both, the C is compiled without fused multiply-adds (setup.py), and the covariance
sums run in index order in both. ``tests/unit/test_kernels.py`` holds them to bit-for-bit equality.
:data:`IMPLEMENTATION` names the path in force, for the service's log and ``autopilot-bench``.

The Python path is the reference; the compiled one saves some microseconds of a sample, which
matters to the controller step's tail, never to a 0.1 s sample. A vehicle computer without a C
compiler installs and flies the same controller.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from autopilot.core.control.drag_aware.model import Matrix, Vector

__all__ = [
    "IMPLEMENTATION",
    "correct",
    "correct_py",
    "predict",
    "predict_py",
    "rollout",
    "rollout_py",
]

N_ESTIMATE = 8
N_HEAVE = 5
PREDICT_PARAMS = 21


def _check(name: str, buffer: Any, length: int, written: bool = False) -> None:
    """The checks the C makes of a buffer: float64, its length, and an output's contiguity."""
    if buffer.dtype != np.float64:
        raise TypeError(f"{name} must be a float64 array")
    if buffer.size != length:
        raise ValueError(f"{name} must hold {length} floats, not {buffer.size}")
    if written and not buffer.flags.c_contiguous:
        raise ValueError(f"{name} must be C-contiguous")


def rollout_py(
    w0_m_s: float,
    force_n: float,
    drag_error: float,
    mass_error: float,
    mass_kg: float,
    heave_drag: float,
    drag_slope: float,
    means_n: Vector,
    steps_s: Vector,
    out: Vector,
) -> None:
    """(B4): the drag remainder of each window, written to ``out`` (DragRollout.__call__)."""
    n = means_n.size
    _check("steps", steps_s, n)
    _check("out", out, n, written=True)
    means, steps = means_n.tolist(), steps_s.tolist()
    w = float(w0_m_s)
    inertia = mass_kg * (1.0 + mass_error)
    kappa = heave_drag * (1.0 + drag_error) / inertia
    drag_n = kappa * mass_kg
    share = mass_error / (1.0 + mass_error)
    remainder = []
    for mean, dt in zip(means, steps, strict=True):
        push = mean + force_n
        damping = kappa * abs(w)
        following = w + dt * (push / inertia - damping * w) / (1.0 + 2.0 * dt * damping)
        mid = 0.5 * (w + following)
        remainder.append(drag_slope * mid - drag_n * abs(mid) * mid - share * push)
        w = following
    out[:] = remainder


def _clamp(x: float, bound: float) -> float:
    """Python's min(max(x, −bound), bound), which the C spells out."""
    return min(max(x, -bound), bound)


def correct_py(
    estimate: Vector,
    covariance: Matrix,
    y_depth_m: float,
    y_pitch_rad: float,
    r_z: float,
    g0: float,
    g1: float,
    g2: float,
    bound: float,
    out_estimate: Vector,
    out_covariance: Matrix,
) -> None:
    """(B7)–(B8)'s correction with y(k), written to the two outputs (DragKalman.correct)."""
    _check("estimate", estimate, N_ESTIMATE)
    _check("covariance", covariance, N_HEAVE * N_HEAVE)
    _check("out_estimate", out_estimate, N_ESTIMATE, written=True)
    _check("out_covariance", out_covariance, N_HEAVE * N_HEAVE, written=True)
    x = estimate.tolist()
    P = covariance.ravel().tolist()
    s = P[0] + r_z
    innovation = y_depth_m - x[0]
    gain = [P[5 * i] / s for i in range(N_HEAVE)]
    k = [g * innovation for g in gain]
    pitch = y_pitch_rad - x[2]
    corrected = [P[5 * i + j] - gain[i] * P[5 * j] for i in range(N_HEAVE) for j in range(N_HEAVE)]
    out_estimate[:] = (
        x[0] + k[0],
        x[1] + k[1],
        x[2] + g0 * pitch,
        x[3] + g1 * pitch,
        x[4] + k[2],
        x[5] + g2 * pitch,
        _clamp(x[6] + k[3], bound),
        _clamp(x[7] + k[4], bound),
    )
    out_covariance.ravel()[:] = corrected


def predict_py(
    params: Vector,
    estimate: Vector,
    covariance: Matrix,
    front_n: float,
    rear_n: float,
    out_estimate: Vector,
    out_covariance: Matrix,
) -> None:
    """(B7)–(B8)'s prediction over one sample, written to the two outputs (DragKalman.predict).

    ``params`` is [h, m_z, c, B − W, pitch drag, memory, A_p (2×2), B_p (2×2), E_p (2), diag Q
    (5)]; the covariance is J P Jᵀ + Q, its upper triangle mirrored (symmetric by construction).
    """
    _check("params", params, PREDICT_PARAMS)
    _check("estimate", estimate, N_ESTIMATE)
    _check("covariance", covariance, N_HEAVE * N_HEAVE)
    _check("out_estimate", out_estimate, N_ESTIMATE, written=True)
    _check("out_covariance", out_covariance, N_HEAVE * N_HEAVE, written=True)
    c = params.tolist()
    h, mass, heave_drag, surplus, pitch_drag, memory = c[:6]
    pa, pb, pe, noise = c[6:10], c[10:14], c[14:16], c[16:21]
    z, w, theta, q, d_f, d_m, drag_error, mass_error = estimate.tolist()
    P = covariance.ravel().tolist()
    front, rear = float(front_n), float(rear_n)

    thrust = front + rear
    inertia = mass * (1.0 + mass_error)
    drag = heave_drag * (1.0 + drag_error)
    accel = (thrust - surplus + d_f - drag * abs(w) * w) / inertia
    moment = d_m - pitch_drag * abs(q) * q
    following = (
        z + h * w + 0.5 * h * h * accel,
        w + h * accel,
        pa[0] * theta + pa[1] * q + pb[0] * front + pb[1] * rear + pe[0] * moment,
        pa[2] * theta + pa[3] * q + pb[2] * front + pb[3] * rear + pe[1] * moment,
        d_f,
        d_m,
        memory * drag_error,
        memory * mass_error,
    )
    partial = (
        -2.0 * drag * abs(w) / inertia,
        1.0 / inertia,
        -heave_drag * abs(w) * w / inertia,
        -accel / (1.0 + mass_error),
    )
    half = 0.5 * h * h
    J = [0.0] * 25
    J[0] = 1.0
    J[1] = h + half * partial[0]
    J[5 + 1] = 1.0 + h * partial[0]
    for j in range(2, N_HEAVE):
        J[j] = half * partial[j - 1]
        J[5 + j] = h * partial[j - 1]
    J[5 * 2 + 2] = 1.0
    J[5 * 3 + 3] = memory
    J[5 * 4 + 4] = memory
    JP = [0.0] * 25
    for i in range(N_HEAVE):
        for j in range(N_HEAVE):
            total = 0.0
            for m in range(N_HEAVE):
                total += J[5 * i + m] * P[5 * m + j]
            JP[5 * i + j] = total
    Q = [0.0] * 25
    for i in range(N_HEAVE):
        for j in range(i, N_HEAVE):
            total = 0.0
            for m in range(N_HEAVE):
                total += JP[5 * i + m] * J[5 * j + m]
            Q[5 * i + j] = Q[5 * j + i] = total + (noise[i] if i == j else 0.0)
    out_estimate[:] = following
    out_covariance.ravel()[:] = Q


try:
    from autopilot.core.control.drag_aware._kernels import correct, predict, rollout

    IMPLEMENTATION = "compiled"
    """Which path the drag-aware MPC runs: ``compiled`` (_kernels.c) or ``Python``."""
except ImportError:  # built without a C compiler (setup.py): the Python path flies
    rollout, correct, predict = rollout_py, correct_py, predict_py
    IMPLEMENTATION = "Python"
