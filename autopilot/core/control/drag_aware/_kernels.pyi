"""Types of the compiled kernels of _kernels.c (built by setup.py); see that file."""

from autopilot.core.control.drag_aware.model import Matrix, Vector

def rollout(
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
) -> None: ...
def correct(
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
) -> None: ...
def predict(
    params: Vector,
    estimate: Vector,
    covariance: Matrix,
    front_n: float,
    rear_n: float,
    out_estimate: Vector,
    out_covariance: Matrix,
) -> None: ...
