"""The baseline of the envelope: the Delphin2's own depth-and-speed MPC scheme, reproduced.

The vehicle's public software (DelphinROSv3, ``lowlevel_controllers/scripts/
depth_pitch_controller_MPC.py`` with ``mpc/cacu_cons.pyx``) rebuilt its models from the speed
every sample, as the envelope MPC does, but chose *which inputs may move* by thresholds:

* a speed demand and the one before it both below 0.6 m/s: the low-speed controller, the tunnel
  thrusters alone, the sternplanes held at 0 (``LowSpeed``, constraints flag 0);
* both at or above 0.6 m/s: the high-speed controller, the sternplanes alone, the thrusters held
  where they were (``HighSpeed``, flag 1; the thrusters' moves are set to 0), the sternplanes at
  0 below 0.4 m/s; its pitch demand 0.01 · depth demand / √(speed demand) rad;
* a demand that crossed 0.6 m/s upward: the combined controller with the thrusters' range pinned
  to √((0.7 − u)/0.1) · |T| between 0.6 and 0.7 m/s of speed and to 0 above, and the sternplanes
  at 0 below 0.4 m/s (``CombineJ``, flag −1);
* downward: the combined controller with the sternplanes' range ±|δ| (u − 0.5)/0.1 below
  0.6 m/s and 0 below 0.5 m/s, the thrusters off (0 N, not moving) above 0.6 m/s (flag −2);
* a speed demand of 0: the sternplanes at 0.

Each case is reproduced as the bounds of the envelope's own QP (a pinned input is one the
controller does not have), on the same scheduled model, weights and speed loop, so what differs
is the scheme alone. Departures, for a like-for-like comparison: the old software solved at 5 Hz
with its own weights; here the sample, the horizons and the weights are the envelope's, every
bound is reached at the rate limits (18), not in one step, and a thruster pinned to 0 N is below
the 0.7 N floor of (17), as the old software commanded it (it turned a thruster below 0.7 N
off).
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.core.control.envelope.controller import EnvelopeController, EnvelopeState, Vector
from autopilot.core.control.envelope.model import FIN
from autopilot.core.control.envelope.problem import Bounds

SWITCH_M_S = 0.6
"""The speed demand at which the old software handed over (``switch_flag``)."""
FIN_ON_M_S = 0.4
"""Below this speed the old software held the sternplanes at 0 (``cs_flag``)."""
THRUST_OFF_M_S = 0.7
"""Accelerating, the thrusters were faded out between 0.6 and this speed (vel_flag + 0.1)."""
FIN_OFF_M_S = 0.5
"""Decelerating, the sternplanes were faded out between 0.6 m/s and this speed."""
FADE_SPAN_M_S = 0.1
HIGH_SPEED_PITCH = 0.01
"""The high-speed pitch demand's coefficient: 0.01 · depth / √speed rad."""


class HandoverController(EnvelopeController):
    """The old scheme on the envelope's QP (module docstring)."""

    def bounds(self, state: EnvelopeState, speed_m_s: float, demand_m_s: float) -> Bounds:
        previous = self.demands(state, demand_m_s)[0]
        full = self.problem.bounds
        u_min, u_max = full.u_min.copy(), full.u_max.copy()
        du_min, du_max = full.du_min.copy(), full.du_max.copy()
        before, now = previous >= SWITCH_M_S, demand_m_s >= SWITCH_M_S
        thrust, fin = state.u[:FIN], float(state.u[FIN])
        fins_off = False
        if not before and not now:
            fins_off = True
        elif before and now:
            u_min[:FIN] = u_max[:FIN] = thrust
            du_min[:FIN] = du_max[:FIN] = 0.0
            fins_off = speed_m_s < FIN_ON_M_S
        elif now:
            if speed_m_s >= THRUST_OFF_M_S:
                u_min[:FIN] = u_max[:FIN] = 0.0
            elif speed_m_s >= SWITCH_M_S:
                fade = math.sqrt((THRUST_OFF_M_S - speed_m_s) / FADE_SPAN_M_S)
                u_min[:FIN] = u_max[:FIN] = fade * np.abs(thrust)
            fins_off = speed_m_s < FIN_ON_M_S
        elif speed_m_s >= SWITCH_M_S:
            u_min[:FIN] = u_max[:FIN] = 0.0
            du_min[:FIN] = du_max[:FIN] = 0.0
        else:
            reach = abs(fin) * max(0.0, (speed_m_s - FIN_OFF_M_S) / FADE_SPAN_M_S)
            u_min[FIN], u_max[FIN] = -reach, reach
        if fins_off or demand_m_s == 0.0:
            u_min[FIN] = u_max[FIN] = 0.0
        return Bounds(u_min, u_max, du_min, du_max)

    def reference(
        self,
        state: EnvelopeState,
        reference: Vector,
        demand_m_s: float,
        speed_m_s: float,
        propeller_n: float,
    ) -> Vector:
        previous = self.demands(state, demand_m_s)[0]
        high = previous >= SWITCH_M_S and demand_m_s >= SWITCH_M_S
        if not high:
            return reference  # the old software's pitch demand was 0 below 0.6 m/s
        pitch = HIGH_SPEED_PITCH * float(reference[0]) / math.sqrt(demand_m_s)
        return np.array([reference[0], pitch])
