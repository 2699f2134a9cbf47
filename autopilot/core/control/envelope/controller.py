"""One sample of the envelope MPC: speed, the model at that speed, the observer (19), the QP,
eq. (16), and the propeller's set-point.

Per sample k, with y(k) = (depth, pitch), the set-point r(k), the speed demand and, where the
board measures it, the speed:

1. û(k): the measured speed, else the estimate the last sample predicted (:mod:`.speed`);
2. the model (4) with the vertical plane's terms at û(k) and the propeller's thrust there
   (:func:`~.model.scheduled_model`), and the observer gain (19) for it;
3. plan on x̂(k) (:class:`~.problem.EnvelopeProblem`), apply u(k) = u(k−1) + Δu(k) (16), or the
   last good plan's next move on a failed solve, as :class:`~autopilot.core.control.controller.
   Controller` does;
4. x̂(k+1) from y(k) and the Δu(k) applied; the speed loop's set-point; û(k+1).

The model is linearised at each sample's speed: no switch, no threshold. At û = 0 with the
propeller stopped it is the paper's model with a sternplane column of zeros, so at rest this
controller plans the thrust as section 3 does and holds the sternplanes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from autopilot.config import VehicleConfig
from autopilot.config.control import Limits, Tuning
from autopilot.core.control.envelope.model import N_INPUTS, scheduled_model
from autopilot.core.control.envelope.problem import Bounds, EnvelopeProblem
from autopilot.core.control.envelope.speed import SpeedLoop, SpeedState
from autopilot.core.control.model import StateSpace
from autopilot.core.control.mpc import Plan
from autopilot.core.control.observer import observer_gain
from autopilot.core.control.plane import Plane
from autopilot.errors import ModelError

Vector = NDArray[np.float64]
GAIN_GRID_M_S = 0.05
"""The observer gains (19) are solved at speeds this far apart and interpolated between."""
GAIN_GRID_MARGIN_M_S = 0.2
"""The grid goes this far beyond the vehicle's top speed."""


@dataclass(frozen=True)
class EnvelopeState:
    """What the envelope controller carries from one sample to the next."""

    estimate: Vector
    """x̂(k) = [Δx̂_m(k); ŷ(k)] of eq. (19) on the scheduled model."""
    u: Vector
    """u(k−1): (T_f N, T_r N, δ degrees) applied at the previous sample."""
    speed: SpeedState
    last_moves: NDArray[np.float64] | None = None
    fallback_count: int = 0
    speed_demands: tuple[float, float] = (0.0, 0.0)
    """The speed demand before the last change, and the last one."""


@dataclass(frozen=True)
class EnvelopeStep:
    """The output of one sample."""

    plan: Plan
    u: Vector
    """u(k) = (T_f N, T_r N, δ degrees)."""
    propeller_setpoint: float
    speed_m_s: float
    """û(k), the speed the model was scheduled on."""
    fallback: bool
    degraded: bool


class EnvelopeController:
    """The envelope MPC of one vehicle config (its ``controller.envelope`` and
    ``vertical_plane``) flying ``tuning``'s N_p, N_c, r_w, r_o and output weights (default: the
    config's tuning of formulation envelope, :meth:`~autopilot.config.control.ControllerParams.
    envelope_tuning`)."""

    def __init__(
        self,
        config: VehicleConfig,
        tuning: Tuning | None = None,
        limits: Limits | None = None,
        max_fallback: int = 5,
    ) -> None:
        settings = config.controller.envelope
        if settings is None or config.vertical_plane is None:
            raise ModelError("the envelope MPC needs controller.envelope and vertical_plane")
        tuning = tuning if tuning is not None else config.controller.envelope_tuning()
        if tuning is None:
            raise ModelError("the envelope MPC needs a tuning of formulation envelope")
        self.config = config
        self.settings = settings
        self.tuning = tuning
        self.limits = limits if limits is not None else config.limits
        self.h = config.controller.sample_time_s
        self.plane = Plane.of(config.vehicle, config.vertical_plane)
        self.problem = EnvelopeProblem(
            tuning,
            settings,
            self.limits,
            config.vertical_plane.sternplanes,
            self.h,
            config.controller.solver.max_iter,
        )
        self.speed_loop = SpeedLoop(self.plane, settings, self.h)
        self.max_fallback = max_fallback
        self.q_ob = config.controller.q_ob
        top = self.plane.max_speed_m_s() + GAIN_GRID_MARGIN_M_S
        self.gain_speeds = np.arange(0.0, top + GAIN_GRID_M_S, GAIN_GRID_M_S)
        self.gains = np.array([self._steady_gain(u) for u in self.gain_speeds])

    def _steady_gain(self, u_m_s: float) -> Vector:
        """The observer gain (19) of the model at a steady speed (thrust balancing the drag)."""
        thrust = self.plane.drag_n(u_m_s)
        model = scheduled_model(self.config.vehicle, self.plane, u_m_s, thrust, self.h)
        return observer_gain(model, self.q_ob, self.tuning.r_o)

    def model_at(self, u_m_s: float, propeller_n: float) -> tuple[StateSpace, Vector]:
        """The scheduled augmented model at this speed and thrust, and the observer gain (19)
        interpolated in the speed between the grid's steady-speed gains (at rest: the paper's)."""
        model = scheduled_model(self.config.vehicle, self.plane, u_m_s, propeller_n, self.h)
        speeds = self.gain_speeds
        position = min(max(abs(u_m_s), 0.0), float(speeds[-1])) / GAIN_GRID_M_S
        low = min(int(position), len(speeds) - 2)
        share = position - low
        gain = (1.0 - share) * self.gains[low] + share * self.gains[low + 1]
        return model, gain

    def bounds(self, state: EnvelopeState, speed_m_s: float, demand_m_s: float) -> Bounds:
        """The limits this sample plans within: the config's, at every speed (a scheme that
        hands inputs over at set speeds narrows them here)."""
        return self.problem.bounds

    def reference(
        self,
        state: EnvelopeState,
        reference: Vector,
        demand_m_s: float,
        speed_m_s: float,
        propeller_n: float,
    ) -> Vector:
        """The (depth, pitch) set-point this sample plans toward: the mission's, its pitch
        trimmed for the speed û and the propeller's thrust (:meth:`trim_rad`) and raised by the
        climb pitch while x̂'s depth is below the set-point's (:meth:`climb_rad`)."""
        trim = self.trim_rad(speed_m_s, propeller_n)
        climb = self.climb_rad(float(state.estimate[4]) - float(reference[0]), speed_m_s)
        return np.array([reference[0], reference[1] + trim + climb])

    def trim_rad(self, speed_m_s: float, propeller_n: float) -> float:
        """The pitch at which the hull's lift carries the buoyancy the thrusters need not.

        Level at speed, η ΣT − L θ = B − W with L = F_p + k_αZ u|u| (the pitch's heave force,
        :mod:`.model`). Minimising (ΣT − T_k)² + ρ θ² over θ, T_k the thrust kept:

            θ = −L (B − W − η T_k) / (L² + η² ρ)

        which is 0 at rest (L = 0) and grows smoothly with the speed: no threshold. The buoyancy
        is the config's; an error in it leaves the trim off and the thrusters make it up."""
        s, v = self.settings, self.config.vehicle
        eta = self.plane.efficiency(speed_m_s)
        lift = propeller_n + self.plane.hull_force_n * speed_m_s * abs(speed_m_s)
        spare = v.buoyancy_surplus_n - eta * s.trim_kept_thrust_n
        return -lift * spare / (lift * lift + eta * eta * s.trim_weight)

    def climb_rad(self, error_m: float, speed_m_s: float) -> float:
        """The nose-up pitch that climbs the vehicle toward a shallower set-point at speed.

        The thrusters push down only (their floor is above 0), so a rise is the buoyancy's, and
        at speed the hull's lift damps a rise made level (the k_αZ s₁ w of :mod:`.model`), so
        slowly that the DISTURBANCE watch takes it for lost ground (docs/model.md, (C2)); the
        QP, which weighs pitch off its set-point at the output weight, does not buy a climb
        angle with the depth it gains over its horizon. Climbing, the set-point's pitch gets

            θ_c · tanh(e / e_c) · u² / (u² + u_c²)     for e = ẑ − z_ref > 0 and u > 0, else 0

        (``controller.envelope.climb_pitch_deg``, ``climb_error_m``, ``climb_speed_m_s``): at
        rest 0, so hover is the paper's; smooth in the error and in the speed, no threshold.
        Diving needs none (the thrusters push down up to their ceiling), and astern the hull's
        lift turns over, so there is none either."""
        s = self.settings
        if error_m <= 0.0 or speed_m_s <= 0.0 or s.climb_pitch_deg == 0.0:
            return 0.0
        u2 = speed_m_s * speed_m_s
        share = u2 / (u2 + s.climb_speed_m_s * s.climb_speed_m_s)
        return math.radians(s.climb_pitch_deg) * math.tanh(error_m / s.climb_error_m) * share

    def start(self, y0: Vector, speed_m_s: float = 0.0) -> EnvelopeState:
        """x̂(0) = [0; y(0)], inputs at rest, the speed as given."""
        estimate = np.zeros(6)
        estimate[4:] = y0
        return EnvelopeState(estimate, np.zeros(N_INPUTS), SpeedState(speed_m_s, 0.0))

    def step(
        self,
        state: EnvelopeState,
        y: Vector,
        reference: Vector,
        speed_demand_m_s: float,
        measured_speed_m_s: float | None = None,
    ) -> tuple[EnvelopeStep, EnvelopeState]:
        """One sample (module docstring); ``y`` and ``reference`` are (depth m, pitch rad)."""
        speed = state.speed.estimate_m_s if measured_speed_m_s is None else measured_speed_m_s
        thrust = self.plane.propeller_thrust(state.speed.setpoint, speed)
        model, gain = self.model_at(speed, thrust)
        bounds = self.bounds(state, speed, speed_demand_m_s)
        reference = self.reference(state, reference, speed_demand_m_s, speed, thrust)
        plan = self.problem.solve(model, state.estimate, reference, state.u, bounds)
        fallback = degraded = False
        remaining: NDArray[np.float64] | None
        if plan.ok and plan.moves is not None and plan.du is not None:
            du, remaining, count = plan.du, plan.moves[1:], 0
        elif (
            state.last_moves is not None
            and len(state.last_moves)
            and (state.fallback_count < self.max_fallback)
        ):
            du = self.problem.clip(state.last_moves[0], state.u, bounds)
            remaining, count, fallback = state.last_moves[1:], state.fallback_count + 1, True
        else:
            du = self.problem.clip(np.zeros(N_INPUTS), state.u, bounds)
            remaining, count, degraded = None, state.fallback_count + 1, True
        u = state.u + du
        innovation = y - model.C @ state.estimate
        estimate = model.A @ state.estimate + model.B @ du + gain @ innovation
        commanded = self.speed_loop.command(state.speed, speed, speed_demand_m_s)
        predicted = self.speed_loop.predict(speed, commanded.setpoint)
        speed_next = SpeedState(predicted, commanded.setpoint, commanded.integral)
        result = EnvelopeStep(plan, u, commanded.setpoint, speed, fallback, degraded)
        demands = self.demands(state, speed_demand_m_s)
        return result, EnvelopeState(estimate, u, speed_next, remaining, count, demands)

    @staticmethod
    def demands(state: EnvelopeState, demand_m_s: float) -> tuple[float, float]:
        """The speed demand before the last change and this sample's."""
        before, last = state.speed_demands
        return (last, demand_m_s) if demand_m_s != last else (before, last)
