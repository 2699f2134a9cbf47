"""The envelope MPC as a tuning: :class:`~.controller.EnvelopeController` in the shape the control
sample flies (:class:`autopilot.core.vehicle.sample.SampleController`), so that the service, the
offline loop and every campaign fly it through the one control sample (pure).

A tuning of ``formulation: envelope`` gives the envelope MPC its N_p, N_c, r_w, r_o and output
weights; its other settings (the sternplanes' weights, the trim, the speed loop) are the config's
``controller.envelope``. Per sample the control sample passes the set-point's speed; the step
returns the thrust as the hover formulations do and, in :attr:`StepResult.plane`, the
propeller's set-point, the sternplanes' angle and the propeller's expected thrust.

When the caller applies a thrust of its own (the safe command, an identification step, no
set-point), the propeller and the sternplanes come to rest from what the sample before sent, at
most at their rates (:meth:`EnvelopeTuning.resting`): the set-point toward 0 as the speed loop
moves it at a demand of 0, the sternplanes toward centre at the rate the QP plans within; the
observer (19) and the speed estimate are told what was applied.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from autopilot.config import VehicleConfig
from autopilot.config.control import Limits, Tuning
from autopilot.core.control.controller import StepResult
from autopilot.core.control.envelope.controller import EnvelopeController, EnvelopeState
from autopilot.core.control.envelope.model import FIN
from autopilot.core.control.envelope.speed import SpeedState
from autopilot.core.control.formulation import ControllerState
from autopilot.core.control.thrusters import PlaneCommand, ThrustMap

Vector = NDArray[np.float64]


class EnvelopeTuning:
    """An envelope MPC (or one of its kind, such as the old software's hand-over scheme of
    ``autopilot_tools/handover.py``) as the control sample flies it."""

    def __init__(self, config: VehicleConfig, envelope: EnvelopeController) -> None:
        self.envelope = envelope
        self.thrust_map = ThrustMap.from_config(config.thrusters, config.vehicle.rho_kg_m3)
        self.h = config.controller.sample_time_s

    @classmethod
    def of(
        cls, config: VehicleConfig, tuning: Tuning, limits: Limits, max_fallback: int = 5
    ) -> EnvelopeTuning:
        """The envelope MPC flying ``tuning`` (its N_p, N_c, r_w, r_o and output weights), the
        rest of its settings the config's ``controller.envelope``."""
        return cls(config, EnvelopeController(config, tuning, limits, max_fallback))

    def start(self, y0: Vector, u0_n: Vector | None = None) -> EnvelopeState:
        """x̂(0) = [0; y(0)], u(−1) the thrust already applied (0 at rest), the sternplanes at
        centre, the vehicle at rest."""
        state = self.envelope.start(np.asarray(y0, dtype=float))
        if u0_n is None:
            return state
        u = np.array([float(u0_n[0]), float(u0_n[1]), 0.0])
        return replace(state, u=u)

    def step(
        self, state: EnvelopeState, y: Vector, reference: Vector, speed_m_s: float = 0.0
    ) -> tuple[StepResult, EnvelopeState]:
        """One sample toward (depth, pitch) ``reference`` at the speed demand ``speed_m_s``."""
        step, after = self.envelope.step(state, y, reference, speed_m_s)
        plane = self.envelope.plane
        propeller_n = plane.propeller_thrust(step.propeller_setpoint, step.speed_m_s)
        command = PlaneCommand(step.propeller_setpoint, float(step.u[2]), propeller_n)
        du = step.u[:2] - state.u[:2]
        result = StepResult(step.plan, du, step.u[:2].copy(), step.fallback, step.degraded, command)
        return result, after

    def resting(self, state: EnvelopeState, last: PlaneCommand) -> PlaneCommand:
        """The command of a sample whose thrust the caller applies: ``last``, what the sample
        before sent, one sample nearer rest. The propeller's set-point moves toward 0 as the
        speed loop moves it at a demand of 0, the sternplanes toward centre within the QP's
        bound on their move (both the config's rates); the propeller's expected thrust is that
        of the new set-point at the estimated speed."""
        env = self.envelope
        speed = state.speed.estimate_m_s
        setpoint = env.speed_loop.command(SpeedState(speed, last.propeller_setpoint), speed, 0.0)
        bounds = env.problem.bounds
        fin = last.sternplane_deg
        fin += min(max(-fin, float(bounds.du_min[FIN])), float(bounds.du_max[FIN]))
        thrust = env.plane.propeller_thrust(setpoint.setpoint, speed)
        return PlaneCommand(setpoint.setpoint, fin, thrust)

    def applied(
        self, state: EnvelopeState, u_n: Vector, y: Vector, plane: PlaneCommand | None = None
    ) -> EnvelopeState:
        """The caller applied thrust ``u_n`` itself, and ``plane`` (:meth:`resting`; None: the
        propeller stopped, the sternplanes at centre); the observer (19) and the speed estimate
        advance with them."""
        env = self.envelope
        plane = plane if plane is not None else PlaneCommand()
        speed = state.speed.estimate_m_s
        model, gain = env.model_at(speed, env.plane.propeller_thrust(state.speed.setpoint, speed))
        u = np.array([float(u_n[0]), float(u_n[1]), plane.sternplane_deg])
        innovation = np.asarray(y, dtype=float) - model.C @ state.estimate
        estimate = model.A @ state.estimate + model.B @ (u - state.u) + gain @ innovation
        setpoint = plane.propeller_setpoint
        predicted = env.speed_loop.predict(speed, setpoint)
        return EnvelopeState(
            estimate, u, SpeedState(predicted, setpoint), None, 0, state.speed_demands
        )

    def handover(self, state: EnvelopeState | ControllerState) -> EnvelopeState:
        """The state after a tuning or limit change; from a hover formulation, its estimate (the
        same layout) and thrust, the sternplanes at centre and the vehicle at rest."""
        if isinstance(state, EnvelopeState):
            return replace(state, fallback_count=0)
        u = np.array([float(state.u_n[0]), float(state.u_n[1]), 0.0])
        return EnvelopeState(state.estimate.copy(), u, SpeedState(0.0, 0.0))

    def surge(self, state: EnvelopeState) -> float:
        """û: the surge speed estimate (:mod:`.speed`)."""
        return state.speed.estimate_m_s

    def heave_rate(self, state: EnvelopeState) -> float:
        return float(state.estimate[0]) / self.h

    def predicted(self, state: EnvelopeState) -> tuple[float, float]:
        return float(state.estimate[4]), float(state.estimate[5])
