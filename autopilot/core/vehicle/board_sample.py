"""What the board reports at one control instant, what the control sample makes of it (depth and
the sensor checks, its step 2) and the run-log row it writes (its step 7). Pure, like
:mod:`autopilot.core.vehicle.sample`, which calls these."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from autopilot.config.failsafe import FailsafeParams
from autopilot.core.control.controller import StepResult
from autopilot.core.vehicle.failsafe import sensor_problem
from autopilot.core.vehicle.flight import Flight
from autopilot.core.vehicle.mission import Setpoint
from autopilot.core.vehicle.sensing import Repeats, depth_from_pressure
from autopilot.core.vehicle.surface import SurfaceSettings
from autopilot.runlog import Sample

Vector = NDArray[np.float64]


@dataclass(frozen=True)
class BoardSample:
    """What the board reported at one control instant, in its own time base."""

    t_ms: int
    """``time_boot_ms`` of the pressure reading (SCALED_PRESSURE2)."""
    press_hpa: float
    attitude_ms: int | None
    """``time_boot_ms`` of the latest ATTITUDE (None: none yet)."""
    pitch_rad: float
    pitch_rate_rad_s: float
    true_depth_m: float = math.nan
    """The simulator's truth (SIM_STATE), for the run log only; NaN on a real board."""
    true_pitch_rad: float = math.nan
    buoyancy_surplus_n: float = math.nan
    esc_rpm: tuple[float, float] = (math.nan, math.nan)
    """The ESCs' reported speeds (ESC_STATUS), for the run log only; NaN until one came."""


@dataclass(frozen=True)
class Measured:
    """A sample's depth and its sensor checks, before the state is rebuilt."""

    depth_m: float
    pressure_repeats: Repeats
    attitude_repeats: Repeats
    problem: str | None


def measure(
    bs: BoardSample,
    surface_hpa: float,
    settings: SurfaceSettings,
    fs: FailsafeParams,
    plausible_depth_m: float,
    pressure_repeats: Repeats,
    attitude_repeats: Repeats,
) -> Measured:
    """Depth from pressure and the sensor checks of the control sample's step 2."""
    depth = depth_from_pressure(
        bs.press_hpa, surface_hpa, settings.rho_kg_m3, settings.gravity_m_s2
    )
    age_s = (bs.t_ms - bs.attitude_ms) / 1000.0 if bs.attitude_ms is not None else math.inf
    pressure_repeats = pressure_repeats.observe((bs.press_hpa,), bs.t_ms)
    attitude_repeats = (
        attitude_repeats.observe((bs.pitch_rad, bs.pitch_rate_rad_s), bs.attitude_ms)
        if bs.attitude_ms is not None
        else attitude_repeats
    )
    problem = sensor_problem(
        depth, bs.pitch_rad, abs(age_s), fs.sensor_timeout_s, plausible_depth_m
    )
    if problem is None and fs.stuck_timeout_s > 0.0:
        problem = pressure_repeats.stuck("pressure", bs.t_ms, fs.stuck_timeout_s) or (
            attitude_repeats.stuck("attitude", bs.t_ms, fs.stuck_timeout_s)
        )
    return Measured(depth, pressure_repeats, attitude_repeats, problem)


def log_row(
    label: str,
    bs: BoardSample,
    flight: Flight,
    y: tuple[float, float],
    reference: Setpoint | None,
    u: tuple[float, float],
    rpm: tuple[float, float],
    result: StepResult | None,
    status: str,
    u_prev: tuple[float, float] | None = None,
) -> Sample:
    """The run-log row; ``du`` is the plan's, or with ``u_prev`` the change that was applied."""
    du: tuple[float, float] | Vector
    if result is not None:
        du = result.du_n
    elif u_prev is not None:
        du = (u[0] - u_prev[0], u[1] - u_prev[1])
    else:
        du = (0.0, 0.0)
    plan = result.plan if result is not None else None
    return Sample(
        t_s=bs.t_ms / 1000.0,
        depth_m=y[0],
        pitch_rad=y[1],
        pitch_rate_rad_s=bs.pitch_rate_rad_s,
        depth_ref_m=reference.depth_m if reference is not None else math.nan,
        pitch_ref_rad=reference.pitch_rad if reference is not None else math.nan,
        u_front_n=u[0],
        u_rear_n=u[1],
        du_front_n=float(du[0]),
        du_rear_n=float(du[1]),
        rpm_front=rpm[0],
        rpm_rear=rpm[1],
        solve_us=plan.solve_time_s * 1e6 if plan is not None else math.nan,
        solver_status=plan.status if plan is not None else status,
        mission_seq=reference.seq if reference is not None else -1,
        iterations=plan.iterations if plan is not None else 0,
        mode=flight.mode.name if flight.armed else "DISARMED",
        true_depth_m=bs.true_depth_m,
        true_pitch_rad=bs.true_pitch_rad,
        buoyancy_surplus_n=bs.buoyancy_surplus_n,
        tuning=label,
        esc_rpm_front=bs.esc_rpm[0],
        esc_rpm_rear=bs.esc_rpm[1],
    )
