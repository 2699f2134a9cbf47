"""One row of figures per closed-loop run, for campaigns: tracking, thrust, limits, disturbances.

Pure functions over the run log (:class:`autopilot.runlog.Sample`). Depth is positive down.
Column names carry units; ``_i`` columns are per set-point (mission order), ``_j`` per buoyancy
step (time order). NaN means "does not apply" (no step at this set-point, no disturbance in the
scenario); ``inf`` means "never happened" (never settled, never recovered), so that a minimum
over runs never picks it.

Tracking, per set-point, as :mod:`~autopilot_tools.analysis.summary` computes it from the
measured depth:

* ``overshoot_m_i``, ``settle_s_i`` (into the ±band for good), ``hold_error_m_i`` (mean true
  depth error over the last 20 s of the hold);
* ``overshoot_max_m``, ``settle_total_s`` (the sum; inf when a set-point never settled or the
  mission did not complete) and ``ss_error_max_m`` (the largest |hold error|).

Thrust, over the samples flown armed (the first sample, before the operator arms, is left out)
and both thrusters:

* ``peak_u_n``, ``rms_u_n`` and ``rms_du_n`` (N per sample);
* ``energy_n_rev`` = ∫ (|T_f||n_f| + |T_r||n_r|) dt with n in rev/s, from the commanded thrust
  and rpm. For a propeller, shaft power is P = 2π n Q and Q/T = D K_Q/K_T, so this is the shaft
  energy divided by the unknown constant 2π D K_Q/K_T: a proxy to compare runs, not joules.
  Electrical energy adds motor and ESC losses the simulator does not have.

Limits:

* ``limit_share``: share of samples with a thruster on (17) or (18) (:func:`summary.limit_share`);
* ``violations``: samples whose applied u or Δu lies beyond (17)–(18) by more than
  :data:`VIOLATION_TOL_N` — zero for a controller that holds the limits;
* ``clip_max_share``, ``clip_min_share``, ``rate_share``: share of samples where the PID baseline's
  demand was cut by the amplitude limit above, below, or by the rate limit (0 for the MPC,
  whose moves are within the limits by construction).

Failsafes: ``completed`` (1 when the mission finished in time), ``failed_solves`` (samples whose
QP was not solved), ``failsafe_latched`` (1 when the run latched a failsafe: the offline loop
flies the vehicle's own control sample, failsafes included, so this is what the vehicle would
have done; the campaign row names which in its ``failsafe`` column), and
``solve_us_max``/``step_us_max``, the worst OSQP solve and the worst whole control sample,
with ``slow_solves``, the samples whose solve took longer than the vehicle's budget (its
config's ``solver.time_limit_s``). These three are wall-clock figures of the machine that ran
the campaign and of its load, not of the run's parameters; campaigns give the solver a longer
cap than the vehicle (``solver_time_limit_s``), so that a slow solve is counted here instead of
changing the flight.

Disturbance rejection, per buoyancy step j at t_j, over the window from t_j to the end of the
set-point being flown at t_j, against the simulator's true depth (no sensor noise):

* ``dist_peak_m_j``: the largest |z − set-point|;
* ``dist_recovery_s_j``: from t_j until |z − set-point| ≤ band for the rest of the window
  (0 if it never left, inf if the window ends outside);
* ``dist_held_j``: 1 if the vehicle was inside the band at t_j (the step hit a hold), else 0;
* ``dist_peak_max_m`` and ``dist_recovery_max_s`` over the steps.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from autopilot.config.control import Limits
from autopilot.config.simulator import BuoyancyStep
from autopilot.core.vehicle.mission import DEFAULT_BAND_M, Setpoint
from autopilot.runlog import Sample
from autopilot_tools.analysis.summary import LIMIT_TOL_N, TIME_TOL_S, limit_share, summarise
from autopilot_tools.pid import CLIP_MAX, CLIP_MIN, RATE

VIOLATION_TOL_N = LIMIT_TOL_N
SOLVED = "solved"
DISARMED = "DISARMED"
"""The run log's mode before the operator arms."""

Row = dict[str, float]

SUMMARY_METRICS = (
    "completed",
    "duration_s",
    "overshoot_max_m",
    "settle_total_s",
    "ss_error_max_m",
    "peak_u_n",
    "rms_u_n",
    "rms_du_n",
    "energy_n_rev",
    "limit_share",
    "violations",
    "clip_max_share",
    "clip_min_share",
    "rate_share",
    "failed_solves",
    "failsafe_latched",
    "solve_us_max",
    "step_us_max",
    "slow_solves",
    "dist_peak_max_m",
    "dist_recovery_max_s",
)
PER_SETPOINT = ("overshoot_m", "settle_s", "hold_error_m")
PER_STEP = ("dist_peak_m", "dist_recovery_s", "dist_held")


def metric_columns(n_setpoints: int, n_steps: int) -> tuple[str, ...]:
    """Every metric column for missions of up to n_setpoints and up to n_steps buoyancy steps."""
    per_sp = tuple(f"{name}_{i}" for i in range(n_setpoints) for name in PER_SETPOINT)
    per_step = tuple(f"{name}_{j}" for j in range(n_steps) for name in PER_STEP)
    return SUMMARY_METRICS + per_sp + per_step


def _max(values: Sequence[float]) -> float:
    finite = [v for v in values if not math.isnan(v)]
    return max(finite) if finite else math.nan


def _beyond(values: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    outside = (values < low - VIOLATION_TOL_N) | (values > high + VIOLATION_TOL_N)
    return np.asarray(np.any(outside, axis=1))


def limit_metrics(
    samples: Sequence[Sample], limits: Limits, solve_budget_s: float = math.inf
) -> Row:
    """Thrust, limit and clipping figures of a whole run."""
    u = np.array([(s.u_front_n, s.u_rear_n) for s in samples], dtype=float)
    du = np.array([(s.du_front_n, s.du_rear_n) for s in samples], dtype=float)
    rpm = np.array([(s.rpm_front, s.rpm_rear) for s in samples], dtype=float)
    h = samples[1].t_s - samples[0].t_s if len(samples) > 1 else 0.0
    status = [s.solver_status for s in samples]
    beyond = _beyond(u, np.array(limits.u_min_n), np.array(limits.u_max_n)) | _beyond(
        du, np.array(limits.du_min_n), np.array(limits.du_max_n)
    )
    step_us = [s.step_us for s in samples if not math.isnan(s.step_us)]
    return {
        "peak_u_n": float(np.max(u)),
        "rms_u_n": float(np.sqrt(np.mean(u**2))),
        "rms_du_n": float(np.sqrt(np.mean(du**2))),
        "energy_n_rev": float(np.sum(np.abs(u) * np.abs(rpm) / 60.0) * h),
        "limit_share": limit_share(samples, limits),
        "violations": float(np.count_nonzero(beyond)),
        "clip_max_share": float(np.mean([CLIP_MAX in s for s in status])),
        "clip_min_share": float(np.mean([CLIP_MIN in s for s in status])),
        "rate_share": float(np.mean([RATE in s for s in status])),
        "failed_solves": float(sum(1 for s in status if s != SOLVED and not s.startswith("pid"))),
        "solve_us_max": float(max(s.solve_us for s in samples)),
        "slow_solves": float(sum(1 for s in samples if s.solve_us > solve_budget_s * 1e6)),
        "step_us_max": max(step_us) if step_us else math.nan,
    }


def disturbance_metrics(
    samples: Sequence[Sample], steps: Sequence[BuoyancyStep], bands_m: dict[int, float]
) -> Row:
    """Peak excursion and recovery after each buoyancy step (see the module docstring)."""
    row: Row = {}
    t = np.array([s.t_s for s in samples])
    for j, step in enumerate(steps):
        start = int(np.searchsorted(t, step.time_s - TIME_TOL_S))
        if start >= len(samples):
            row |= {f"dist_peak_m_{j}": math.nan, f"dist_recovery_s_{j}": math.nan}
            row[f"dist_held_{j}"] = math.nan
            continue
        seq = samples[start].mission_seq
        end = start
        while end < len(samples) and samples[end].mission_seq == seq:
            end += 1
        window = samples[start:end]
        band = bands_m.get(seq, DEFAULT_BAND_M)
        error = np.array([abs(s.true_depth_m - s.depth_ref_m) for s in window])
        outside = np.nonzero(error > band)[0]
        if len(outside) == 0:
            recovery = 0.0
        elif outside[-1] == len(window) - 1:
            recovery = math.inf
        else:
            recovery = window[outside[-1] + 1].t_s - step.time_s
        row[f"dist_peak_m_{j}"] = float(np.max(error))
        row[f"dist_recovery_s_{j}"] = recovery
        row[f"dist_held_{j}"] = 1.0 if error[0] <= band else 0.0
    peaks = [row[f"dist_peak_m_{j}"] for j in range(len(steps))]
    recoveries = [row[f"dist_recovery_s_{j}"] for j in range(len(steps))]
    row["dist_peak_max_m"] = _max(peaks)
    row["dist_recovery_max_s"] = _max(recoveries)
    return row


def run_metrics(
    samples: Sequence[Sample],
    plan: Sequence[Setpoint],
    limits: Limits,
    steps: Sequence[BuoyancyStep],
    completed: bool,
    failsafe: str | None,
    solve_budget_s: float = math.inf,
) -> Row:
    """Every metric of one run (the columns of :func:`metric_columns`, for this mission)."""
    if not samples:
        raise ValueError("a run with no samples has no metrics")
    bands = {sp.seq: sp.band_m for sp in plan}
    segments = summarise(samples, limits, bands)
    row: Row = {"completed": 1.0 if completed else 0.0, "duration_s": samples[-1].t_s}
    by_seq = {seg.seq: seg for seg in segments}
    settles: list[float] = []
    for i, sp in enumerate(plan):
        seg = by_seq.get(sp.seq)
        overshoot = seg.overshoot_m if seg is not None else math.nan
        settle = math.inf if seg is None or seg.settle_s is None else seg.settle_s
        row[f"overshoot_m_{i}"] = overshoot
        row[f"settle_s_{i}"] = settle
        row[f"hold_error_m_{i}"] = seg.hold_error_true_m if seg is not None else math.nan
        settles.append(settle)
    row["overshoot_max_m"] = _max([row[f"overshoot_m_{i}"] for i in range(len(plan))])
    row["settle_total_s"] = math.fsum(settles) if completed else math.inf
    errors = [abs(row[f"hold_error_m_{i}"]) for i in range(len(plan))]
    row["ss_error_max_m"] = _max(errors)
    armed = [s for s in samples if s.mode != DISARMED] or list(samples)
    row |= limit_metrics(armed, limits, solve_budget_s)
    row["failsafe_latched"] = 0.0 if failsafe is None else 1.0
    if steps:
        row |= disturbance_metrics(samples, steps, bands)
    else:
        row |= {"dist_peak_max_m": math.nan, "dist_recovery_max_s": math.nan}
    return row
