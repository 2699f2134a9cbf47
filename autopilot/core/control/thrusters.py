"""Thrust ↔ thruster speed by eq. (3), n = 60·sqrt(T / (ρ K_T D⁴)), for signed thrust, and the
actuator command a sample ends with.

The sign carries through: a negative thrust (upward) is a negative rpm. Thrust is in N, speed
in rev/min. ``max_rpm`` scales the normalised actuator command (±1) that the board takes.
:meth:`ThrustMap.actuate` is the one place a sample's thrust becomes rpm: the board link
encodes its :class:`ActuatorCommand`, the offline loop hands it to the simulated ESCs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from autopilot.config.vehicle import ThrusterParams

Vector = NDArray[np.float64]


@dataclass(frozen=True)
class ActuatorCommand:
    """What a sample commands the thrusters: the thrust (front, rear) in N, the speeds eq. (3)
    gives for it, and the normalised controls (rpm / max_rpm within ±1) the board is sent."""

    thrust_n: tuple[float, float]
    rpm: tuple[float, float]
    controls: tuple[float, float]
    drop_weight: bool = False
    """Release the drop-weight (the emergency ascent's last step; docs/board.md)."""
    propeller_setpoint: float = 0.0
    """The propeller's set-point, 0 or 10–22 (0: stopped; always 0 on a hovering vehicle)."""
    sternplane_deg: float = 0.0
    """The sternplanes' angle, degrees, positive lifting the stern (0 on a hovering vehicle)."""
    propeller_thrust_n: float = 0.0
    """The propeller's thrust the controller expects of that set-point at its speed, N, for the
    run log (the board is sent the set-point)."""


@dataclass(frozen=True)
class PlaneCommand:
    """What a controller of the vertical plane commands beside the thrust: the propeller's
    set-point, the sternplanes' angle (degrees) and the propeller thrust it expects, N."""

    propeller_setpoint: float = 0.0
    sternplane_deg: float = 0.0
    propeller_thrust_n: float = 0.0


STERNPLANE_FULL_SCALE_DEG = 30.0
"""The sternplanes' angle at a normalised control of ±1 (docs/board.md, controls[3]): the larger
end of the Delphin2's −29…+30° range."""


def plane_controls(command: ActuatorCommand, max_setpoint: float) -> tuple[float, float]:
    """The normalised controls of the propeller (set-point ÷ ``max_setpoint``, in [0, 1]; 0 for
    a vehicle without one) and the sternplanes (angle ÷ :data:`STERNPLANE_FULL_SCALE_DEG`, in
    [−1, 1]), as the board is sent them (docs/board.md)."""
    propeller = command.propeller_setpoint / max_setpoint if max_setpoint > 0.0 else 0.0
    fins = command.sternplane_deg / STERNPLANE_FULL_SCALE_DEG
    return min(max(propeller, 0.0), 1.0), min(max(fins, -1.0), 1.0)


STOP = ActuatorCommand((0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
"""Thrusters stopped."""


@dataclass(frozen=True)
class ThrustMap:
    """Eq. (3) and its inverse for one water density and thruster geometry."""

    rho_kg_m3: float
    k_t: float
    diameter_m: float
    max_rpm: float
    _rpm_per_sqrt_n: float = field(init=False, repr=False, compare=False)
    """60 / sqrt(ρ K_T D⁴): eq. (3) is n = this · sqrt(T)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "_rpm_per_sqrt_n", 60.0 / math.sqrt(self.coefficient))

    @classmethod
    def from_config(cls, thrusters: ThrusterParams, rho_kg_m3: float) -> ThrustMap:
        return cls(rho_kg_m3, thrusters.k_t, thrusters.diameter_m, thrusters.max_rpm)

    @property
    def coefficient(self) -> float:
        """ρ K_T D⁴, in N per (rev/s)²."""
        return self.rho_kg_m3 * self.k_t * self.diameter_m**4

    def rpm(self, thrust_n: Vector) -> Vector:
        """Eq. (3): rpm for a signed thrust."""
        thrust = np.asarray(thrust_n, dtype=float)
        return np.asarray(60.0 * np.sign(thrust) * np.sqrt(np.abs(thrust) / self.coefficient))

    def actuate(
        self,
        thrust_n: tuple[float, float],
        drop_weight: bool = False,
        plane: PlaneCommand | None = None,
    ) -> ActuatorCommand:
        """The command for a thrust pair: eq. (3) for each thruster, then the normalised
        controls; ``plane``, the propeller's and sternplanes' commands (default: none)."""
        scale, limit = self._rpm_per_sqrt_n, self.max_rpm
        front, rear = float(thrust_n[0]), float(thrust_n[1])
        rpm = (
            math.copysign(scale * math.sqrt(abs(front)), front),
            math.copysign(scale * math.sqrt(abs(rear)), rear),
        )
        controls = (
            min(max(rpm[0] / limit, -1.0), 1.0),
            min(max(rpm[1] / limit, -1.0), 1.0),
        )
        if plane is None:
            return ActuatorCommand((front, rear), rpm, controls, drop_weight)
        return ActuatorCommand(
            (front, rear),
            rpm,
            controls,
            drop_weight,
            plane.propeller_setpoint,
            plane.sternplane_deg,
            plane.propeller_thrust_n,
        )

    def thrust(self, rpm: Vector) -> Vector:
        """Inverse of eq. (3): T = ρ K_T D⁴ (n/60)², signed by n."""
        rps = np.asarray(rpm, dtype=float) / 60.0
        return np.asarray(self.coefficient * np.sign(rps) * rps * rps)

    def rpm_scalar(self, thrust_n: float) -> float:
        return math.copysign(60.0 * math.sqrt(abs(thrust_n) / self.coefficient), thrust_n)

    def thrust_scalar(self, rpm: float) -> float:
        rps = rpm / 60.0
        return math.copysign(self.coefficient * rps * rps, rps)
