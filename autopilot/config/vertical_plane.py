"""The vehicle in the vertical plane at speed: surge, the propeller, the sternplanes, the hull's
lift and moment and the tunnel thrusters' loss with speed (docs/model.md, "From hover to flight").

Frame as everywhere: z positive down, θ positive nose-up, u the surge speed (positive ahead). A
sternplane angle δ is in degrees, positive when its lift pushes the stern up (−z) and so pitches
the nose down, the sign of the Delphin2's own model. Every value in ``configs/delphin2.yaml``
names the file of the Delphin2's public software it comes from, or says *assumed*. A config
without the section is a hover-only vehicle: no surge, no propeller, no sternplanes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from autopilot.config.fields import NON_NEGATIVE, POSITIVE, plausible
from autopilot.typedyaml.building import Invalid

TOP_SPEED_SEARCH_M_S = 10.0
"""The top speed is searched for below this."""
TOP_SPEED_SEARCH_STEPS = 60
"""Bisection steps of :meth:`VerticalPlaneParams.max_speed_m_s`."""

FRACTION_OPEN = {"ge": 0.0, "lt": 1.0}
ANGLE_DEG = plausible(-90.0, 90.0)


@dataclass(frozen=True)
class SurgeParams:
    """(m_x − X_u̇) u̇ = F_p + X_uu |u| u."""

    mass_kg: float = field(metadata=plausible(0.1, 1e6))
    """m_x, the rigid-body mass in surge."""
    added_mass_kg: float = field(metadata=plausible(0.0, 1e6))
    """−X_u̇, the added mass in surge."""
    drag_kg_m: float = field(metadata=plausible(0.0, 1e5))
    """−X_uu: the surge drag is this times |u| u."""


@dataclass(frozen=True)
class PropellerParams:
    """The rear propeller: a set-point SP (the board's integer command) turns it at n = a·SP − b
    rev/s; its thrust is ρ n² D⁴ K_T(J) (1 − t) with K_T = K_T0 (1 − (J/α)^β) and the advance
    ratio J = u (1 − w_t) / (n D). Below the dead band it does not turn."""

    kt0: float = field(metadata=plausible(0.0, 1.0, low_open=True))
    """K_T0, the thrust coefficient at J = 0."""
    j_alpha: float = field(metadata=plausible(0.0, 10.0, low_open=True))
    """α: K_T falls to zero at J = α."""
    j_beta: float = field(metadata=plausible(0.0, 10.0, low_open=True))
    """β, the exponent of K_T's fall with J."""
    wake_fraction: float = field(metadata=FRACTION_OPEN)
    """w_t: the water reaches the propeller at u (1 − w_t)."""
    thrust_deduction: float = field(metadata=FRACTION_OPEN)
    """t: the hull keeps this fraction of the propeller's thrust."""
    diameter_m: float = field(metadata=plausible(0.0, 10.0, low_open=True))
    rps_per_setpoint: float = field(metadata=POSITIVE)
    """a of n = a·SP − b."""
    rps_offset: float = field(metadata=NON_NEGATIVE)
    """b of n = a·SP − b."""
    dead_band_setpoint: float = field(metadata=NON_NEGATIVE)
    """Below this set-point the propeller does not turn."""
    max_setpoint: float = field(metadata=POSITIVE)
    """The largest set-point the board takes."""
    rate_setpoint_per_s: float = field(metadata=POSITIVE)
    """How fast the set-point may change."""

    def rps(self, setpoint: float) -> float:
        """n = a·SP − b rev/s, or 0 below the dead band."""
        if setpoint < self.dead_band_setpoint:
            return 0.0
        return max(0.0, self.rps_per_setpoint * setpoint - self.rps_offset)

    def advance_speed_m_s(self, u_m_s: float) -> float:
        """V_a = u (1 − w_t): the speed of the water reaching the propeller (0 going astern)."""
        return max(0.0, u_m_s) * (1.0 - self.wake_fraction)

    def own_thrust_n(self, setpoint: float, u_m_s: float, rho_kg_m3: float) -> float:
        """T = ρ n² D⁴ K_T(J), K_T = K_T0 (1 − (J/α)^β), J = V_a/(n D): the propeller's own
        thrust, before the hull takes its thrust deduction (negative when the water overruns it,
        J > α)."""
        n = self.rps(setpoint)
        if n <= 0.0:
            return 0.0
        advance = self.advance_speed_m_s(u_m_s) / (n * self.diameter_m)
        kt = self.kt0 * (1.0 - float((advance / self.j_alpha) ** self.j_beta))
        return rho_kg_m3 * n * n * self.diameter_m**4 * kt

    def thrust_n(self, setpoint: float, u_m_s: float, rho_kg_m3: float) -> float:
        """F_p = T (1 − t): what drives the hull (:meth:`own_thrust_n`)."""
        return self.own_thrust_n(setpoint, u_m_s, rho_kg_m3) * (1.0 - self.thrust_deduction)

    def validate(self) -> None:
        if self.dead_band_setpoint >= self.max_setpoint:
            raise Invalid("dead_band_setpoint", "must be below max_setpoint")
        if self.rps_per_setpoint * self.max_setpoint - self.rps_offset <= 0.0:
            raise Invalid("max_setpoint", "the propeller does not turn at its largest set-point")


@dataclass(frozen=True)
class SternplaneParams:
    """The sternplanes, moved together: lift −½ρL² C_l δ u|u|, moment −½ρL³ C_m δ u|u|."""

    lift_per_deg: float = field(metadata=plausible(0.0, 1.0))
    """C_l, per degree of δ."""
    moment_per_deg: float = field(metadata=plausible(0.0, 1.0))
    """C_m, per degree of δ."""
    min_deg: float = field(metadata=ANGLE_DEG)
    max_deg: float = field(metadata=ANGLE_DEG)
    rate_deg_per_s: float = field(metadata=plausible(0.0, 1000.0, low_open=True))
    """The servos' (and the command's) largest rate."""

    def validate(self) -> None:
        if not self.min_deg < 0.0 < self.max_deg:
            raise Invalid(
                "min_deg", f"need min_deg < 0 < max_deg, got {self.min_deg:g}, {self.max_deg:g}"
            )


@dataclass(frozen=True)
class HullLiftParams:
    """The hull at an angle of attack α: lift −½ρL² C_l α u|u| (α in degrees) and moment
    +½ρL³ C_m α u|u|, the destabilising (Munk) moment."""

    lift_per_deg: float = field(metadata=plausible(0.0, 1.0))
    moment_per_deg: float = field(metadata=plausible(0.0, 1.0))
    pitch_damping_n_m_s: float = field(metadata=plausible(0.0, 1e4))
    """M_q at speed: the pitch damping moment is this times |u| q (u in m/s, q in rad/s)."""


@dataclass(frozen=True)
class VerticalPlaneParams:
    """Everything the vertical plane adds to eqs. (1)–(2) at speed."""

    length_m: float = field(metadata=plausible(0.0, 100.0, low_open=True))
    """L, the reference length of the lift and moment coefficients."""
    surge: SurgeParams
    propeller: PropellerParams
    sternplanes: SternplaneParams
    hull: HullLiftParams
    thruster_loss_speed_m_s: float = field(metadata=plausible(0.0, 100.0, low_open=True))
    """u_η: a tunnel thruster gives exp(−|u| / u_η) of its thrust at rest."""

    def max_speed_m_s(self, rho_kg_m3: float) -> float:
        """The steady speed at the largest set-point: its thrust balances the drag −X_uu u²."""
        low, high = 0.0, TOP_SPEED_SEARCH_M_S
        top = self.propeller.max_setpoint
        for _ in range(TOP_SPEED_SEARCH_STEPS):
            mid = 0.5 * (low + high)
            if self.propeller.thrust_n(top, mid, rho_kg_m3) > self.surge.drag_kg_m * mid * mid:
                low = mid
            else:
                high = mid
        return low
