"""Shared fixtures: the shipped config and the linear plant the core is designed on."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from autopilot.config import VehicleConfig, load_config
from autopilot.core.control.model import StateSpace, discretise_zoh, linear_model

ROOT = Path(__file__).resolve().parent.parent
CONFIG_PATH = ROOT / "configs" / "delphin2.yaml"


UNTIMED_S = 1.0
"""The QP's wall-clock cap for in-process tests. They test what the controller computes, not how
fast: the vehicle's 20 ms cap would turn a solve preempted on a loaded machine into a failed one
and a test into a coin toss. Speed is measured by ``autopilot-bench``."""


@pytest.fixture(scope="session")
def config() -> VehicleConfig:
    """The shipped config, with the solver's wall-clock cap lifted (:data:`UNTIMED_S`)."""
    shipped = load_config(CONFIG_PATH)
    solver = replace(shipped.controller.solver, time_limit_s=UNTIMED_S)
    return replace(shipped, controller=replace(shipped.controller, solver=solver))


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


@pytest.fixture
def linear_plant(config: VehicleConfig) -> LinearPlant:
    return LinearPlant(config)
