"""Shared fixtures: the shipped config and the linear plant the core is designed on."""

from __future__ import annotations

from dataclasses import replace

import pytest

from autopilot.config import VehicleConfig, load_config
from tests.support import CONFIG_PATH
from tests.support.plants import LinearPlant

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


@pytest.fixture
def linear_plant(config: VehicleConfig) -> LinearPlant:
    return LinearPlant(config)
