"""The vertical plane at speed: the forces the surge speed adds to eqs. (1)–(2), and the surge
itself (pure, plain floats).

Frame: z positive down, θ positive nose-up, u the surge speed (positive ahead), w = ż. Thrust of
the tunnel thrusters positive pushing down; a sternplane angle δ in degrees, positive lifting the
stern (the sign of the Delphin2's own model, ``depth_pitch_controller_MPC.py``). With
α = θ + w/u the hull's angle of attack, written α u|u| = θ u|u| + w|u| so that it stays finite
at rest, the vertical plane adds (docs/model.md, "From hover to flight"):

    heave  Z = T η(u) cos θ − F_p sin θ − k_δZ δ u|u| − k_αZ (θ u|u| + w|u|)
    pitch  M = −(x_f T_f + x_r T_r) η(u) − k_δM δ u|u| + k_αM (θ u|u| + w|u|) − c_qu |u| q
    surge  (m_x − X_u̇) u̇ = F_p − (−X_uu) |u| u

with η(u) = exp(−|u| / u_η), k_δZ = ½ρL² C_lδ, k_δM = ½ρL³ C_mδ (per degree), k_αZ = ½ρL² C_lα,
k_αM = ½ρL³ C_mα (per radian: the sources give them per degree), c_qu the pitch damping that
grows with the speed. At u = 0 every added term is
zero and η = 1: eqs. (1)–(2) exactly. The propeller's thrust F_p comes from its set-point SP by
:meth:`Plane.propeller_thrust`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.config.vehicle import VehicleParams
from autopilot.config.vertical_plane import VerticalPlaneParams

DEG_PER_RAD = 180.0 / math.pi
STEADY_SEARCH_STEPS = 60
"""Bisection steps of :meth:`Plane.steady_setpoint`: the set-point to 2⁻⁶⁰ of its range."""


@dataclass(frozen=True)
class Plane:
    """The coefficients of the module docstring for one vehicle."""

    params: VerticalPlaneParams
    rho_kg_m3: float
    fin_force_n: float
    """k_δZ, N per degree per (m/s)²."""
    fin_moment_n_m: float
    """k_δM, N·m per degree per (m/s)²."""
    hull_force_n: float
    """k_αZ, N per radian per (m/s)²."""
    hull_moment_n_m: float
    """k_αM, N·m per radian per (m/s)²."""
    hull_damping_n_m_s: float
    """c_qu: the pitch damping at speed is this times |u| q."""
    surge_mass_kg: float
    """m_x − X_u̇."""
    surge_drag_kg_m: float
    """−X_uu."""

    @staticmethod
    def of(vehicle: VehicleParams, plane: VerticalPlaneParams) -> Plane:
        half_rho = 0.5 * vehicle.rho_kg_m3
        length = plane.length_m
        return Plane(
            plane,
            vehicle.rho_kg_m3,
            half_rho * length**2 * plane.sternplanes.lift_per_deg,
            half_rho * length**3 * plane.sternplanes.moment_per_deg,
            half_rho * length**2 * plane.hull.lift_per_deg * DEG_PER_RAD,
            half_rho * length**3 * plane.hull.moment_per_deg * DEG_PER_RAD,
            plane.hull.pitch_damping_n_m_s,
            plane.surge.mass_kg + plane.surge.added_mass_kg,
            plane.surge.drag_kg_m,
        )

    def efficiency(self, u_m_s: float) -> float:
        """η(u): what a tunnel thruster gives at speed, as a fraction of its thrust at rest."""
        return math.exp(-abs(u_m_s) / self.params.thruster_loss_speed_m_s)

    def propeller_rps(self, setpoint: float) -> float:
        """n = a·SP − b rev/s, or 0 below the dead band."""
        return self.params.propeller.rps(setpoint)

    def propeller_thrust(self, setpoint: float, u_m_s: float) -> float:
        """F_p = ρ n² D⁴ K_T(J) (1 − t) (:meth:`~autopilot.config.vertical_plane.PropellerParams.
        thrust_n`)."""
        return self.params.propeller.thrust_n(setpoint, u_m_s, self.rho_kg_m3)

    def surge_acceleration(self, u_m_s: float, thrust_n: float) -> float:
        """u̇ = (F_p + X_uu |u| u) / (m_x − X_u̇)."""
        return (thrust_n - self.surge_drag_kg_m * abs(u_m_s) * u_m_s) / self.surge_mass_kg

    def drag_n(self, u_m_s: float) -> float:
        """The surge drag −X_uu |u| u, which a steady speed's thrust balances."""
        return self.surge_drag_kg_m * abs(u_m_s) * u_m_s

    def steady_setpoint(self, u_m_s: float) -> float:
        """The propeller set-point whose thrust balances the drag at the steady speed u (0 at
        u ≤ 0; the largest set-point when no set-point reaches u)."""
        p = self.params.propeller
        if u_m_s <= 0.0:
            return 0.0
        need = self.drag_n(u_m_s)
        low, high = p.dead_band_setpoint, p.max_setpoint
        if self.propeller_thrust(high, u_m_s) <= need:
            return high
        if self.propeller_thrust(low, u_m_s) >= need:
            return low
        for _ in range(STEADY_SEARCH_STEPS):
            mid = 0.5 * (low + high)
            if self.propeller_thrust(mid, u_m_s) < need:
                low = mid
            else:
                high = mid
        return high

    def max_speed_m_s(self) -> float:
        """The steady speed at the largest set-point."""
        return self.params.max_speed_m_s(self.rho_kg_m3)
