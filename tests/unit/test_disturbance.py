"""The disturbance option: its estimator, its feedforward, and that off means unchanged."""

from __future__ import annotations

import dataclasses
from dataclasses import fields

import numpy as np
import pytest

from autopilot.config import VehicleConfig
from autopilot.config.simulator import BuoyancyStep
from autopilot.core.control.controller import Controller
from autopilot.core.control.disturbance import (
    DisturbanceFeedforward,
    DisturbanceParams,
    DisturbanceState,
    kalman_gain,
)
from autopilot.errors import ModelError
from autopilot.mavlink.mission_items import as_transmitted, waypoint
from autopilot.runlog import Sample
from sitl.closed_loop import closed_loop
from tests.support.plants import LinearPlant

H_S = 0.1
ESTIMATE_TOL_N = 0.05
BOUND_TOL_N = 1e-9
OPTION = DisturbanceParams(force_noise_n=0.1, depth_noise_m=0.01)


def _option(config: VehicleConfig, params: DisturbanceParams = OPTION) -> DisturbanceFeedforward:
    return DisturbanceFeedforward(config.vehicle, H_S, params)


def test_the_estimator_is_stable_and_faster_with_more_force_noise(config: VehicleConfig) -> None:
    m = config.vehicle.mass_heave_kg
    A = np.array([[1.0, H_S, 0.5 * H_S * H_S / m], [0.0, 1.0, H_S / m], [0.0, 0.0, 1.0]])
    C = np.array([[1.0, 0.0, 0.0]])
    radii = []
    for sigma in (0.05, 0.1, 0.5):
        gain = kalman_gain(m, H_S, sigma, 0.01)
        error_dynamics = (np.eye(3) - np.outer(gain, C)) @ A
        radii.append(max(abs(np.linalg.eigvals(error_dynamics))))
    assert all(r < 1.0 for r in radii)
    assert radii == sorted(radii, reverse=True), "more force noise: faster estimate"
    with pytest.raises(ModelError, match="positive"):
        kalman_gain(m, H_S, 0.0, 0.01)


def test_the_estimate_converges_to_a_constant_force(config: VehicleConfig) -> None:
    """Fed by the estimator's own heave model with d = −5 N, no noise, d̂ converges to −5 N."""
    option = _option(config, DisturbanceParams(0.5, 0.01))
    truth = np.array([1.0, 0.0, -5.0])
    thrust = config.vehicle.buoyancy_surplus_n  # hover thrust: only d moves the vehicle
    state: DisturbanceState | None = None
    u = np.full(2, thrust / 2)
    for _ in range(600):
        y = np.array([truth[0], 0.0])
        _, state = option.adjust(state, y, u, np.zeros(2), lambda du, _u: du)
        truth = option.predict(truth, thrust)
    assert state is not None
    assert state.compensated_n == pytest.approx(-5.0, abs=ESTIMATE_TOL_N)


def test_the_feedforward_adds_no_pitch_moment(config: VehicleConfig) -> None:
    option = _option(config)
    v = config.vehicle
    assert option.share.sum() == pytest.approx(1.0)
    assert v.x_front_m * option.share[0] + v.x_rear_m * option.share[1] == pytest.approx(0.0)


def _controllers(config: VehicleConfig, tuning: str) -> tuple[Controller, Controller]:
    t = config.controller.tunings[tuning]
    return Controller(config, t), Controller(config, t, disturbance=_option(config))


TIMING_FIELDS = {"solve_us", "step_us", "tuning"}


def _physical(sample: Sample) -> tuple[object, ...]:
    """A sample without its wall-clock timings and label."""
    return tuple(getattr(sample, f.name) for f in fields(sample) if f.name not in TIMING_FIELDS)


def test_off_by_default_the_controller_is_unchanged(config: VehicleConfig) -> None:
    plain = Controller(config, config.controller.tunings["aggressive"])
    assert plain.disturbance is None
    mission = (as_transmitted(waypoint(0, 1.0, 5.0, 0.2)),)
    first = list(closed_loop(config, mission, max_duration_s=20.0))
    again = list(closed_loop(config, mission, max_duration_s=20.0, controller=plain))
    assert [_physical(s) for s in first] == [_physical(s) for s in again]
    state = plain.start(np.zeros(2))
    _, state = plain.step(state, np.zeros(2), np.array([1.0, 0.0]))
    assert state.disturbance is None


def _peak_after_step(controller: Controller, config: VehicleConfig, lighter_n: float) -> float:
    """The linear plant settled at 1 m, then lighter by ``lighter_n``: the largest excursion."""
    plant = LinearPlant(config)
    state = controller.start(plant.output())
    reference = np.array([1.0, 0.0])
    peak = 0.0
    u_log = []
    for k in range(1500):
        if k == 900:  # B − W grows: the constant force the linear plant adds grows with it
            plant.gravity *= (config.vehicle.buoyancy_surplus_n + lighter_n) / (
                config.vehicle.buoyancy_surplus_n
            )
        result, state = controller.step(state, plant.output(), reference)
        plant.step(result.u_n)
        u_log.append(result.u_n)
        if k >= 900:
            peak = max(peak, abs(plant.output()[0] - 1.0))
    u = np.array(u_log)
    lim = config.limits
    assert np.all(u >= np.array(lim.u_min_n) - BOUND_TOL_N)
    assert np.all(u <= np.array(lim.u_max_n) + BOUND_TOL_N)
    assert np.all(np.abs(np.diff(u, axis=0)) <= np.array(lim.du_max_n) + BOUND_TOL_N)
    assert abs(plant.output()[0] - 1.0) < 1e-3, "offset-free with and without the option"
    return peak


def test_the_option_cuts_the_excursion_of_a_buoyancy_step_within_the_limits(
    config: VehicleConfig,
) -> None:
    plain, with_option = _controllers(config, "conservative")
    without = _peak_after_step(plain, config, 5.0)
    option = _peak_after_step(with_option, config, 5.0)
    assert option < 0.8 * without, (option, without)


def test_the_option_flies_the_sitl_and_its_state_rides_in_the_controller_state(
    config: VehicleConfig,
) -> None:
    sim = dataclasses.replace(config.simulator, buoyancy_steps=(BuoyancyStep(20.0, 5.0),))
    lighter = dataclasses.replace(config, simulator=sim)
    _, with_option = _controllers(config, "aggressive")
    mission = (as_transmitted(waypoint(0, 1.0, 30.0, 0.2)),)
    run = closed_loop(lighter, mission, max_duration_s=40.0, controller=with_option)
    samples = [s for s in run if s.mission_seq >= 0]  # armed: after the first sample
    u = np.array([(s.u_front_n, s.u_rear_n) for s in samples])
    assert np.all(u >= 0.7 - BOUND_TOL_N) and np.all(u <= 10.0 + BOUND_TOL_N)
    state = with_option.start(np.array([0.0, 0.0]))
    assert state.disturbance is None
    _, state = with_option.step(state, np.array([0.0, 0.0]), np.array([1.0, 0.0]))
    assert isinstance(state.disturbance, DisturbanceState)
