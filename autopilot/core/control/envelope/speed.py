"""The surge speed: its estimate from the propeller's set-point, and the speed loop.

The Delphin2 had no speed log in its depth loop; its own controller estimated the speed by
integrating the surge model under its propeller demand (``depth_pitch_controller_MPC.py``,
``speedObserver``). :meth:`SpeedLoop.predict` does the same with the config's surge model
(:mod:`autopilot.core.control.plane`), RK4 over the sample; a measured speed, where the board
has one, replaces the estimate.

The propeller is held by a speed loop rather than planned by the MPC: the surge is decoupled
from depth and pitch to first order (the propeller's vertical part is F_p sin θ), its time
constant (tens of seconds) is beyond any horizon the depth QP needs, and its force law is
nonlinear in the set-point and the speed. The loop is the set-point that balances the drag at
the demanded speed (:meth:`~autopilot.core.control.plane.Plane.steady_setpoint`) plus a PI
correction, clipped to the propeller's range and moved at most its rate per sample; its
integrator holds while the command is clipped.
"""

from __future__ import annotations

from dataclasses import dataclass

from autopilot.config.control import EnvelopeSettings
from autopilot.core.control.plane import Plane

ESTIMATE_SUBSTEPS = 10
"""RK4 steps of the speed estimate per sample, as the simulator's physics."""


@dataclass(frozen=True)
class SpeedState:
    """What the speed loop carries between samples."""

    estimate_m_s: float
    """û(k): the speed predicted for this sample from the set-points applied."""
    setpoint: float
    """The propeller set-point applied at k − 1."""
    integral: float = 0.0
    """The PI's integral, in set-points."""


class SpeedLoop:
    """The speed estimate and the propeller's set-point for one vehicle and sample time."""

    def __init__(self, plane: Plane, settings: EnvelopeSettings, dt_s: float) -> None:
        self.plane = plane
        self.settings = settings
        self.dt_s = dt_s
        prop = plane.params.propeller
        self.max_setpoint = prop.max_setpoint
        self.max_move = prop.rate_setpoint_per_s * dt_s
        """The largest change of the set-point in one sample."""
        self._steady: tuple[float, float] = (0.0, 0.0)
        """The last demand and its steady set-point (a demand holds for many samples)."""

    def steady_setpoint(self, demand_m_s: float) -> float:
        """The set-point that holds ``demand_m_s`` (the last demand's, remembered)."""
        if self._steady[0] != demand_m_s:
            self._steady = (demand_m_s, self.plane.steady_setpoint(demand_m_s))
        return self._steady[1]

    def predict(self, speed_m_s: float, setpoint: float) -> float:
        """û(k+1) from û(k) with ``setpoint`` held over the sample (RK4, F_p(SP, u) per stage)."""
        plane, dt = self.plane, self.dt_s / ESTIMATE_SUBSTEPS
        u = speed_m_s

        def rate(speed: float) -> float:
            return plane.surge_acceleration(speed, plane.propeller_thrust(setpoint, speed))

        for _ in range(ESTIMATE_SUBSTEPS):
            k1 = rate(u)
            k2 = rate(u + 0.5 * dt * k1)
            k3 = rate(u + 0.5 * dt * k2)
            k4 = rate(u + dt * k3)
            u += dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return u

    def command(self, state: SpeedState, speed_m_s: float, demand_m_s: float) -> SpeedState:
        """The set-point for this sample toward ``demand_m_s``; ``speed_m_s`` is û(k) (or the
        measured speed). The result's ``estimate_m_s`` is still û(k); :meth:`predict` moves it."""
        s = self.settings
        if demand_m_s <= 0.0:
            wanted, integral = 0.0, 0.0
        else:
            error = demand_m_s - speed_m_s
            integral = state.integral + s.speed_integral_gain * error * self.dt_s
            wanted = self.steady_setpoint(demand_m_s) + s.speed_gain * error + integral
        clipped = min(max(wanted, 0.0), self.max_setpoint)
        move = min(max(clipped - state.setpoint, -self.max_move), self.max_move)
        if move != clipped - state.setpoint or clipped != wanted:
            integral = state.integral  # clipped: the integrator holds
        return SpeedState(speed_m_s, state.setpoint + move, integral)
