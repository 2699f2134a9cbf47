"""System identification: fit the model of eqs. (1)–(3) to logged runs (docs/identification.md).

``autopilot-sitl identify RUN.csv|FLIGHT.tlog … --config … --out fitted.yaml``: segmented
output-error least squares on the nonlinear equations, re-simulated with the simulator's own
rigid body (:mod:`sitl.vehicle`), 95 % intervals from the Jacobian, a config fragment the strict
loader accepts, and a figure of measured against re-simulated depth and pitch.

This module holds what the command line needs before it imports the fit (and with it scipy):
the error and the fit's options.
"""

from __future__ import annotations

from dataclasses import dataclass

from autopilot.errors import AutopilotError


class IdentifyError(AutopilotError):
    """Input the fit cannot use: a log that cannot be read, or too little of it to fit."""


@dataclass(frozen=True)
class FitOptions:
    segment_s: float = 20.0
    """Longest segment simulated from one initial state."""
    min_segment_s: float = 5.0
    surface_margin_m: float = 0.3
    """Samples shallower than this are left out: the hull feels the surface."""
    thrust: str = "auto"
    """``measured`` (ESC rpm), ``commanded`` (set-points through the ESC model), ``auto``:
    measured where the log has it."""
    fit_thrust_factor: bool | None = None
    """None: fit K_T when the runs include a known ballast change."""
    fit_pitch_offset: bool = True
    substeps: int | None = 2
    """RK4 steps per sample in the fit (None: the simulator's own). The rigid body's fastest
    motion, the pitch oscillation at ω ≈ 0.5 rad/s, makes 0.05 s steps exact to ~1e-8; the
    thrust is averaged over each step from the simulator's ESC substeps, so the impulse is the
    same (tests/unit/test_identify.py checks that the fit does not move with it)."""
    ftol: float = 1e-7
    """Stop when a step lowers the cost (χ²/2, about half the number of samples) by less than
    this fraction: the parameters are then within a few hundredths of a standard deviation
    of the optimum, well inside their intervals."""
    max_nfev: int = 60
