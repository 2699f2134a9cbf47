"""The vehicle and controller configuration: typed, frozen, validated when loaded.

Frame used throughout the project: z positive down (depth), θ positive nose-up, thrust
positive when it pushes the vehicle down (the vertical tunnel thrusters of Fig. 2).

Every value in ``configs/delphin2.yaml`` says where it comes from: the paper's Table 1 or
Table 2, its text, eq. (3), or "assumed" where the paper is silent (see
``../shared/seed/README.md`` and ``docs/model.md``).

Ranges are declared once, in each field's metadata, and read by the loader
(:mod:`autopilot.typedyaml`). A field that a ground station can also change in flight names its
MAVLink parameter(s) there (:func:`~autopilot.config.fields.param`);
:mod:`autopilot.core.vehicle.params` builds the parameter table from those declarations, and checks
a parameter set with the same ``validate`` methods and :meth:`VehicleConfig.check_settings` as the
loader, so a config that loads is one the parameter table accepts, and a new field is declared in
one place.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from autopilot.config.control import ControllerParams, Limits, Tuning
from autopilot.config.failsafe import FailsafeParams
from autopilot.config.fields import Pair
from autopilot.config.service import ServiceParams
from autopilot.config.simulator import SimulatorParams
from autopilot.config.vehicle import THRUSTERS, ThrusterParams, VehicleParams
from autopilot.config.vertical_plane import VerticalPlaneParams
from autopilot.resources import DEFAULT_CONFIG
from autopilot.typedyaml import load_yaml_dataclass
from autopilot.typedyaml.building import Invalid


@dataclass(frozen=True)
class VehicleConfig:
    """The whole of ``configs/delphin2.yaml``."""

    vehicle: VehicleParams
    thrusters: ThrusterParams
    limits: Limits
    controller: ControllerParams
    simulator: SimulatorParams
    service: ServiceParams
    failsafe: FailsafeParams
    vertical_plane: VerticalPlaneParams | None = None
    """The vehicle at speed (surge, propeller, sternplanes, hull lift); None: hover only."""

    def validate(self) -> None:
        self.check_settings(self.limits, self.failsafe)
        for name, tuning in self.controller.tunings.items():
            self.check_tuning(tuning, f"controller.tunings.{name}.formulation")
        speed = self.vehicle.max_speed_m_s
        if speed > 0.0 and self.vertical_plane is None:
            raise Invalid(
                "vehicle.max_speed_m_s",
                f"{speed:g} m/s needs the vehicle at speed (vertical_plane)",
            )
        if self.vertical_plane is not None:
            top = self.vertical_plane.max_speed_m_s(self.vehicle.rho_kg_m3)
            if speed > top:
                raise Invalid(
                    "vehicle.max_speed_m_s",
                    f"{speed:g} m/s is faster than the propeller holds at its largest set-point "
                    f"({top:.3f} m/s, vertical_plane.propeller.max_setpoint "
                    f"{self.vertical_plane.propeller.max_setpoint:g})",
                )

    def check_tuning(self, tuning: Tuning, key: str = "formulation") -> None:
        """A tuning's formulation against what the config has: the envelope MPC needs its
        settings (``controller.envelope``) and the vehicle at speed (``vertical_plane``)."""
        if tuning.formulation != "envelope":
            return
        if self.controller.envelope is None or self.vertical_plane is None:
            raise Invalid(key, "formulation envelope needs controller.envelope and vertical_plane")

    def max_thrust_n(self) -> float:
        """What one thruster gives at ``max_rpm`` by eq. (3)."""
        return self.thrusters.max_thrust_n(self.vehicle.rho_kg_m3)

    def check_settings(self, limits: Limits, failsafe: FailsafeParams) -> None:
        """The rules between the limits and failsafes and the vehicle itself.

        The loader calls this for the file's values and the parameter table for every proposed
        parameter set: one rule, one place. Raises :class:`Invalid` keyed from the top level.
        """
        max_thrust = self.max_thrust_n()
        if not math.isfinite(max_thrust):
            raise Invalid("thrusters", "eq. (3) constants give a non-finite thrust")
        rpm = self.thrusters.max_rpm
        for name in ("u_min_n", "u_max_n", "du_min_n", "du_max_n"):
            pair: Pair = getattr(limits, name)
            for i, value in enumerate(pair):
                if abs(value) > max_thrust:
                    raise Invalid(
                        f"limits.{name}.{i}",
                        f"{THRUSTERS[i]} {value:g} N is beyond the {max_thrust:.2f} N the "
                        f"thruster gives at max_rpm {rpm:g} by eq. (3)",
                    )
        if failsafe.reverse_thrust_n > max_thrust:
            raise Invalid(
                "failsafe.reverse_thrust_n",
                f"{failsafe.reverse_thrust_n:g} N is beyond the {max_thrust:.2f} N the thrusters "
                f"give in reverse at max_rpm {rpm:g} by eq. (3)",
            )
        if 0.0 < failsafe.battery_low_v < failsafe.battery_critical_v:
            raise Invalid(
                "failsafe.battery_critical_v",
                f"critical {failsafe.battery_critical_v:g} V is above low "
                f"{failsafe.battery_low_v:g} V",
            )
        if failsafe.surface_depth_m >= failsafe.max_depth_m:
            raise Invalid(
                "failsafe.surface_depth_m",
                f"{failsafe.surface_depth_m:g} m is not shallower than max_depth_m "
                f"{failsafe.max_depth_m:g} m",
            )
        rating = self.vehicle.depth_rating_m
        if failsafe.max_depth_m > rating:
            raise Invalid(
                "failsafe.max_depth_m",
                f"{failsafe.max_depth_m:g} m is deeper than the vehicle's depth rating "
                f"(vehicle.depth_rating_m, {rating:g} m)",
            )

    def active_tuning(self) -> Tuning:
        return self.controller.tunings[self.controller.tuning]


def load_config(path: str | Path = DEFAULT_CONFIG) -> VehicleConfig:
    """Load and validate a vehicle config; raises :class:`autopilot.errors.ConfigError`."""
    return load_yaml_dataclass(VehicleConfig, path)
