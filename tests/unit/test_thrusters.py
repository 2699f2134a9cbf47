"""Eq. (3) and its inverse."""

from __future__ import annotations

import numpy as np
import pytest

from autopilot.config import VehicleConfig
from autopilot.core.control.thrusters import ThrustMap


@pytest.fixture
def thrust_map(config: VehicleConfig) -> ThrustMap:
    return ThrustMap.from_config(config.thrusters, config.vehicle.rho_kg_m3)


def test_the_papers_operating_points(thrust_map: ThrustMap) -> None:
    assert thrust_map.rpm_scalar(10.0) == pytest.approx(1800.0, rel=0.01)
    assert thrust_map.rpm_scalar(0.7) == pytest.approx(500.0, rel=0.05)


def test_eq3_by_hand(thrust_map: ThrustMap, config: VehicleConfig) -> None:
    t = config.thrusters
    expected = 60.0 * np.sqrt(4.0 / (1000.0 * t.k_t * t.diameter_m**4))
    assert thrust_map.rpm_scalar(4.0) == pytest.approx(expected)


def test_round_trip_and_sign(thrust_map: ThrustMap) -> None:
    thrust = np.linspace(-12.0, 12.0, 97)
    rpm = thrust_map.rpm(thrust)
    assert np.all(np.sign(rpm) == np.sign(thrust))
    np.testing.assert_allclose(thrust_map.thrust(rpm), thrust, atol=1e-12)
    for value in (-3.0, -0.7, 0.0, 0.7, 10.0):
        assert thrust_map.thrust_scalar(thrust_map.rpm_scalar(value)) == pytest.approx(value)
    command = thrust_map.actuate((-2.5, 7.0))
    assert command.thrust_n == (-2.5, 7.0)
    np.testing.assert_allclose(command.rpm, thrust_map.rpm(np.array([-2.5, 7.0])))


def test_normalised_command(thrust_map: ThrustMap) -> None:
    beyond = thrust_map.thrust_scalar(2.0 * thrust_map.max_rpm)
    command = thrust_map.actuate((thrust_map.thrust_scalar(1250.0), -beyond))
    np.testing.assert_allclose(command.controls, [1250.0 / thrust_map.max_rpm, -1.0])
