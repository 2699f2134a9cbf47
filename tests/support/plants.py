"""The linear plant the core is designed on, to close loops in plain Python."""

from __future__ import annotations

import numpy as np

from autopilot.config import VehicleConfig
from autopilot.core.control.model import StateSpace, discretise_zoh, linear_model


class LinearPlant:
    """The discrete model (5) plus the constant W − B of eq. (2), which (4) leaves out."""

    def __init__(self, config: VehicleConfig) -> None:
        v = config.vehicle
        continuous = linear_model(v)
        self.model = discretise_zoh(continuous, config.controller.sample_time_s)
        heave_only = StateSpace(
            continuous.A, np.array([[0.0], [1.0 / v.mass_heave_kg], [0.0], [0.0]]), continuous.C
        )
        self.gravity = discretise_zoh(heave_only, config.controller.sample_time_s).B[:, 0] * (
            -v.buoyancy_surplus_n
        )
        self.x = np.zeros(4)

    def output(self) -> np.ndarray:
        return np.asarray(self.model.C @ self.x)

    def step(self, u_n: np.ndarray) -> None:
        self.x = self.model.A @ self.x + self.model.B @ u_n + self.gravity
