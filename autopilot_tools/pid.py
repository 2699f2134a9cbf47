"""The PID baseline: a depth PID and a pitch PID mixed onto the two vertical thrusters.

This is the kind of controller the Delphin2 flew before MPC (section 2: gain-scheduled PID with
"a fixed value for the estimated buoyancy"; in hover there is one schedule point, so the gains
here are fixed). It has the same ``start``/``step`` shape as
:class:`autopilot.core.control.controller.Controller`, so the offline loop flies it unchanged.

Frame: z positive down, θ positive nose-up, thrust positive pushing the vehicle down.
Per sample k, with e_z = z_ref − z and e_θ = θ_ref − θ:

    F = F_ff + kp_z e_z + I_z − kd_z ż_f      heave force demand (N, down +)
    M =        kp_θ e_θ + I_θ − kd_θ θ̇_f      pitch moment demand (N·m, nose-up +)

* F_ff is the fixed buoyancy estimate B − W (what the thrusters must push at hover);
* the derivative acts on the measurement, not the error (no kick at a set-point step), through a
  first-order filter of time constant ``derivative_filter_s`` (the 1 cm depth noise
  differentiated at 10 Hz would otherwise be ±0.14 m/s);
* mixing by the lever arms of Table 1: T_f + T_r = F and −(x_f T_f + x_r T_r) = M (the moment
  of eq. (1)), so T_f = −(M + x_r F)/(x_f − x_r) and T_r = (M + x_f F)/(x_f − x_r);
* then, after the fact, the thrust of each thruster is clipped to (17) and its change to (18),
  as a PID without a constrained design has to;
* anti-windup in the two classic ways (Åström and Hägglund): conditional integration, the
  integrator runs only while |e| ≤ ``integral_zone`` (a 2 m step would otherwise wind it up
  while the vehicle travels, unsaturated, and the hold after it would pay it back for a
  minute), and inside the zone back-calculation against the limits,
  I ← I + h·(k_i e + (v − w)/T_t), where w is the demand and v what the applied thrusts achieve,
  with T_t = √(T_i T_d), or T_i when there is no derivative term. Outside the zone I is frozen.
  With k_i = 0 the integrator stays at zero.

Each sample reports how it was limited in ``plan.status``: ``pid`` when the demand was applied
as is, otherwise ``pid`` followed by ``+clip_max``, ``+clip_min`` and ``+rate`` for an
amplitude clip above, below, and a rate limit.

Pure: time is the sample index, the caller owns the state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from autopilot.config import VehicleConfig
from autopilot.config.control import Limits
from autopilot.core.control.controller import StepResult
from autopilot.core.control.mpc import Plan
from autopilot.core.control.thrusters import PlaneCommand, ThrustMap
from autopilot.errors import ModelError

Vector = NDArray[np.float64]

STATUS = "pid"
CLIP_MAX = "+clip_max"
CLIP_MIN = "+clip_min"
RATE = "+rate"


@dataclass(frozen=True)
class PidGains:
    """One loop's gains: depth in N/m, N/(m·s), N·s/m; pitch in N·m/rad, N·m/(rad·s), N·m·s/rad."""

    kp: float = field(metadata={"ge": 0.0})
    ki: float = field(metadata={"ge": 0.0})
    kd: float = field(metadata={"ge": 0.0})
    integral_zone: float = field(metadata={"gt": 0.0})
    """The integrator runs only while |error| is at most this (m, or rad for pitch)."""

    def tracking_time_s(self) -> float:
        """T_t of the back-calculation: √(T_i T_d), or T_i without a derivative term."""
        if self.ki <= 0.0:
            return math.inf
        ti = self.kp / self.ki if self.kp > 0.0 else 1.0 / self.ki
        if self.kd > 0.0 and self.kp > 0.0:
            return math.sqrt(ti * self.kd / self.kp)
        return ti


@dataclass(frozen=True)
class PidParams:
    """The baseline's settings."""

    depth: PidGains
    pitch: PidGains
    derivative_filter_s: float = field(metadata={"gt": 0.0})
    buoyancy_feedforward_n: float
    """The fixed estimate of B − W pushed at all times (section 2); the config's value."""


@dataclass(frozen=True)
class PidState:
    """What the PID carries from one sample to the next."""

    u_n: Vector
    """u(k−1), the thrust applied at the previous sample, (front, rear), N."""
    integral: Vector
    """(I_z in N, I_θ in N·m)."""
    previous_y: Vector
    """(depth m, pitch rad) at the previous sample, for the derivative."""
    rate: Vector
    """Filtered (ż m/s, θ̇ rad/s)."""


class PidController:
    """Depth and pitch PID, mixed, clipped and rate limited; ``step`` is pure."""

    def __init__(
        self, config: VehicleConfig, params: PidParams, limits: Limits | None = None
    ) -> None:
        for name, gains in (("depth", params.depth), ("pitch", params.pitch)):
            if min(gains.kp, gains.ki, gains.kd) < 0.0:
                raise ModelError(f"{name} PID gains must not be negative, got {gains}")
            if not gains.integral_zone > 0.0:
                raise ModelError(f"{name} integral zone must be positive, got {gains}")
        if not params.derivative_filter_s > 0.0:
            raise ModelError(
                f"derivative filter must be positive, got {params.derivative_filter_s} s"
            )
        v = config.vehicle
        self.params = params
        self.limits = limits if limits is not None else config.limits
        self.h_s = config.controller.sample_time_s
        self.x_front_m, self.x_rear_m = v.x_front_m, v.x_rear_m
        self._alpha = math.exp(-self.h_s / params.derivative_filter_s)
        self._kp = np.array([params.depth.kp, params.pitch.kp])
        self._ki = np.array([params.depth.ki, params.pitch.ki])
        self._kd = np.array([params.depth.kd, params.pitch.kd])
        tracking = np.array([params.depth.tracking_time_s(), params.pitch.tracking_time_s()])
        self._back = self.h_s / tracking  # 0 where the loop has no integrator
        self._zone = np.array([params.depth.integral_zone, params.pitch.integral_zone])
        lim = self.limits
        self._u_min, self._u_max = np.array(lim.u_min_n), np.array(lim.u_max_n)
        self._du_min, self._du_max = np.array(lim.du_min_n), np.array(lim.du_max_n)
        self.thrust_map = ThrustMap.from_config(config.thrusters, v.rho_kg_m3)
        d, p = params.depth, params.pitch
        self.label = (
            f"PID z({d.kp:g},{d.ki:g},{d.kd:g}) θ({p.kp:g},{p.ki:g},{p.kd:g}) "
            f"τ_d={params.derivative_filter_s:g}"
        )

    def mix(self, force_n: float, moment_n_m: float) -> Vector:
        """(T_f, T_r) that give heave force F (down +) and pitch moment M (nose-up +)."""
        span = self.x_front_m - self.x_rear_m
        return np.array(
            [
                -(moment_n_m + self.x_rear_m * force_n) / span,
                (moment_n_m + self.x_front_m * force_n) / span,
            ]
        )

    def unmix(self, thrust_n: Vector) -> Vector:
        """(F, M) that thrusts (T_f, T_r) give: the inverse of :meth:`mix`."""
        front, rear = float(thrust_n[0]), float(thrust_n[1])
        return np.array([front + rear, -(self.x_front_m * front + self.x_rear_m * rear)])

    def start(self, y0: Vector, u0_n: Vector | None = None) -> PidState:
        """Initial state: no integral, no rate, u(−1) = the thrust already applied (0 at rest)."""
        y = np.asarray(y0, dtype=float).copy()
        u0 = np.zeros(2) if u0_n is None else np.asarray(u0_n, dtype=float).copy()
        return PidState(u0, np.zeros(2), y, np.zeros(2))

    def step(
        self, state: PidState, y: Vector, reference: Vector, speed_m_s: float = 0.0
    ) -> tuple[StepResult, PidState]:
        """One sample; ``y`` and ``reference`` are (depth m, pitch rad); it only hovers, so it
        ignores the speed demand."""
        y = np.asarray(y, dtype=float)
        error = np.asarray(reference, dtype=float) - y
        raw_rate = (y - state.previous_y) / self.h_s
        rate = self._alpha * state.rate + (1.0 - self._alpha) * raw_rate
        demand = self._kp * error + state.integral - self._kd * rate
        demand[0] += self.params.buoyancy_feedforward_n
        wanted = self.mix(float(demand[0]), float(demand[1]))
        clipped = np.clip(wanted, self._u_min, self._u_max)
        u = np.clip(clipped, state.u_n + self._du_min, state.u_n + self._du_max)
        status = STATUS
        if np.any(wanted > self._u_max):
            status += CLIP_MAX
        if np.any(wanted < self._u_min):
            status += CLIP_MIN
        if np.any(u != clipped):
            status += RATE
        achieved = self.unmix(u)
        # Outside its zone the integrator is frozen, back-calculation included: left running
        # there, it ratchets on the noise the lower limit clips and cancels the P term.
        inside = np.abs(error) <= self._zone
        change = self.h_s * self._ki * error + self._back * (achieved - demand)
        integral = state.integral + np.where(inside, change, 0.0)
        du = u - state.u_n
        plan = Plan(True, status, du, None, 0, 0.0)
        result = StepResult(plan, du, u, False, False)
        return result, PidState(u, integral, y.copy(), rate)

    def resting(self, state: PidState, last: PlaneCommand) -> None:
        """No propeller or sternplanes to bring to rest: the PID only hovers."""
        return None

    def applied(
        self, state: PidState, u_n: Vector, y: Vector, plane: PlaneCommand | None = None
    ) -> PidState:
        """The caller applied ``u_n`` itself (safe command): carry it and the measurement on;
        ``plane`` is :meth:`resting`'s (none)."""
        y = np.asarray(y, dtype=float)
        raw_rate = (y - state.previous_y) / self.h_s
        rate = self._alpha * state.rate + (1.0 - self._alpha) * raw_rate
        return PidState(np.asarray(u_n, dtype=float).copy(), state.integral, y.copy(), rate)

    def handover(self, state: PidState) -> PidState:
        return state

    def predicted(self, state: PidState) -> tuple[float, float]:
        """The output this sample, extrapolated from the last one at the filtered rate."""
        h = self.h_s
        return (
            float(state.previous_y[0] + h * state.rate[0]),
            float(state.previous_y[1] + h * state.rate[1]),
        )

    def surge(self, state: PidState) -> float:
        """No surge speed estimate: the PID only hovers."""
        return 0.0

    def heave_rate(self, state: PidState) -> float:
        """The filtered measured heave rate, m/s."""
        return float(state.rate[0])
