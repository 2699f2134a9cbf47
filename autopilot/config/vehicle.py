"""The vehicle's physical constants (Table 1, eq. (3)) and its thrusters."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from autopilot.config.fields import (
    plausible,
)

HOVER_ONLY_M_S = 0.0
"""``vehicle.max_speed_m_s`` of a vehicle that only hovers: no forward speed may be asked."""


@dataclass(frozen=True)
class VehicleParams:
    """Rigid-body and hydrodynamic parameters of eqs. (1), (2) and (4)."""

    rho_kg_m3: float = field(metadata=plausible(0.0, 2000.0, low_open=True))
    """Water density ρ (Table 1)."""
    ref_area_m2: float = field(metadata=plausible(0.0, 100.0, low_open=True))
    """Reference area V^(2/3) (Table 1 prints it as "V (velocity) 0.08 m²")."""
    mass_heave_kg: float = field(metadata=plausible(0.1, 1e6))
    """m_z, mass including added mass in heave (Table 1)."""
    inertia_pitch_kg_m2: float = field(metadata=plausible(0.01, 1e7))
    """I_y, moment of inertia about y including added inertia (Table 1)."""
    weight_n: float = field(metadata=plausible(0.0, 1e7, low_open=True))
    """W (Table 1)."""
    k_z: float = field(metadata=plausible(0.0, 1e3))
    """Linear heave damping coefficient of the design model (4) (Table 1)."""
    k_q: float = field(metadata=plausible(0.0, 1e3))
    """Linear pitch damping coefficient of the design model (4) (Table 1)."""
    x_front_m: float = field(metadata=plausible(0.0, 100.0, low_open=True))
    """Lever arm of the front vertical thruster, forward of the CG (Table 1, x_Tvf)."""
    x_rear_m: float = field(metadata={"ge": -100.0, "lt": 0.0})
    """Lever arm of the rear vertical thruster, aft of the CG, negative (Table 1, x_Tvr)."""
    z_g_m: float = field(metadata=plausible(0.0, 10.0, low_open=True))
    """Distance of the CG below the centre of buoyancy (assumed; the paper does not give it)."""
    buoyancy_surplus_n: float = field(metadata=plausible(-1e6, 1e6))
    """B − W: positive means positively buoyant (assumed 4 N; the paper's ascents show B > W)."""
    c_dw: float = field(metadata=plausible(0.0, 1e3))
    """Quadratic heave drag coefficient C_Dw of eq. (2), against V^(2/3) (assumed)."""
    c_dq: float = field(metadata=plausible(0.0, 1e3))
    """Quadratic pitch drag coefficient C_Dq of eq. (1), against V^(2/3) (assumed)."""
    depth_rating_m: float = field(metadata=plausible(0.0, 11_000.0, low_open=True))
    """The deepest the hull and its pressure sensor are rated for (assumed; the paper does not
    give it). FS_MAX_DEPTH may not be set deeper, and a measured depth more than 1 m below it
    is taken as a sensor fault. The simulator's tank is ``simulator.tank_depth_m``."""
    max_speed_m_s: float = field(default=HOVER_ONLY_M_S, metadata=plausible(0.0, 10.0))
    """The fastest forward (surge) speed through the water a mission item or command may ask
    for (``MAV_CMD_DO_CHANGE_SPEED``). 0, the default, is a hover-only vehicle: any speed item
    above 0 is refused (assumed; the paper flies only in hover)."""


@dataclass(frozen=True)
class ThrusterParams:
    """Eq. (3), n = 60·sqrt(T / (ρ K_T D⁴)), and the actuator command scaling."""

    k_t: float = field(metadata=plausible(0.0, 10.0, low_open=True))
    """Thrust coefficient K_T (assumed: with D below, 10 N ≈ 1800 rpm and 0.7 N ≈ 500 rpm)."""
    diameter_m: float = field(metadata=plausible(0.0, 10.0, low_open=True))
    """Propeller diameter D (assumed)."""
    max_rpm: float = field(metadata=plausible(0.0, 1e5, low_open=True))
    """The rpm that a normalised actuator command of ±1 stands for."""

    def max_thrust_n(self, rho_kg_m3: float) -> float:
        """The thrust of one thruster at ``max_rpm`` by eq. (3) (inf if it overflows)."""
        try:
            return rho_kg_m3 * self.k_t * self.diameter_m**4 * (self.max_rpm / 60.0) ** 2
        except OverflowError:
            return math.inf


THRUSTERS = ("front", "rear")
