"""The PID baseline: mixing, limits after the fact, anti-windup, and closed-loop oracles."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from autopilot.config import VehicleConfig
from autopilot.errors import ModelError
from autopilot_tools.ground.missionfile.yamlfile import load_yaml_mission
from autopilot_tools.pid import CLIP_MAX, RATE, STATUS, PidController, PidGains, PidParams
from sitl.closed_loop import closed_loop
from tests.support import ROOT
from tests.support.plants import LinearPlant

MIX_TOL = 1e-12
STEADY_TOL_M = 1e-3
BOUND_TOL_N = 1e-9
HOVER_N = 4.0
"""B − W of the shipped config: the thrust the vehicle needs at hover."""
PITCH = PidGains(60.0, 0.0, 60.0, 0.05)


def _params(
    kp: float = 20.0,
    ki: float = 0.0,
    kd: float = 0.0,
    zone: float = 0.3,
    feedforward: float = HOVER_N,
    pitch: PidGains = PITCH,
) -> PidParams:
    return PidParams(PidGains(kp, ki, kd, zone), pitch, 1.0, feedforward)


def _hover(pid: PidController) -> np.ndarray:
    return pid.mix(HOVER_N, 0.0)


def test_mixing_gives_the_force_and_moment_and_hover_has_no_moment(config: VehicleConfig) -> None:
    pid = PidController(config, _params())
    for force, moment in ((4.0, 0.0), (10.0, -3.0), (0.0, 2.5)):
        np.testing.assert_allclose(pid.unmix(pid.mix(force, moment)), [force, moment], atol=MIX_TOL)
    # 0.55 T_f = 0.49 T_r at hover: the thrust splits by the lever arms of Table 1.
    np.testing.assert_allclose(_hover(pid), [4.0 * 0.49 / 1.04, 4.0 * 0.55 / 1.04], atol=MIX_TOL)
    front, rear = pid.mix(0.0, 1.0)
    assert front < 0.0 < rear, "nose-up moment: less thrust ahead of the CG, more behind"


def test_on_the_set_point_it_pushes_the_feedforward_unclipped(config: VehicleConfig) -> None:
    pid = PidController(config, _params(kd=100.0))
    y = np.array([1.0, 0.0])
    state = pid.start(y, _hover(pid))
    result, state = pid.step(state, y, y)
    np.testing.assert_allclose(result.u_n, _hover(pid), atol=MIX_TOL)
    assert result.plan.status == STATUS and result.plan.ok
    np.testing.assert_allclose(result.du_n, 0.0, atol=MIX_TOL)


def test_a_set_point_step_gives_no_derivative_kick(config: VehicleConfig) -> None:
    kp, kd = 2.0, 500.0
    pid = PidController(config, _params(kp=kp, kd=kd))
    y = np.array([1.0, 0.0])
    state = pid.start(y, _hover(pid))
    result, _ = pid.step(state, y, np.array([1.5, 0.0]))
    # Only the proportional term sees the new set-point; the derivative acts on y alone.
    np.testing.assert_allclose(result.u_n, pid.mix(HOVER_N + kp * 0.5, 0.0), atol=MIX_TOL)


def test_limits_are_applied_after_the_fact_and_reported(config: VehicleConfig) -> None:
    pid = PidController(config, _params(kp=100.0))
    y = np.array([0.0, 0.0])
    state = pid.start(y, _hover(pid))
    result, state = pid.step(state, y, np.array([3.0, 0.0]))
    # 304 N demanded: the rate limit (18) lets each thruster rise by 2 N this sample.
    np.testing.assert_allclose(result.u_n, _hover(pid) + 2.0, atol=MIX_TOL)
    assert CLIP_MAX in result.plan.status and RATE in result.plan.status
    for _ in range(10):
        result, state = pid.step(state, y, np.array([3.0, 0.0]))
    np.testing.assert_allclose(result.u_n, config.limits.u_max_n, atol=MIX_TOL)
    assert result.plan.status == STATUS + CLIP_MAX


def test_back_calculation_holds_the_integrator_at_its_equilibrium(config: VehicleConfig) -> None:
    kp, ki, error_m = 100.0, 5.0, 3.0
    pid = PidController(config, _params(kp=kp, ki=ki, zone=10.0))
    y, reference = np.array([0.0, 0.0]), np.array([error_m, 0.0])
    state = pid.start(y, _hover(pid))
    for _ in range(4000):
        _, state = pid.step(state, y, reference)
    # Saturated for 400 s with a 3 m error: plain integration would reach 6000 N. Back-
    # calculation settles where k_i e = (w − v)/T_t with T_t = T_i = kp/ki (no D term) and
    # v = 20 N, both thrusters on their 10 N limit.
    tracking_s = kp / ki
    most_n = sum(config.limits.u_max_n)
    expected = ki * error_m * tracking_s - (HOVER_N + kp * error_m - most_n)
    assert state.integral[0] == pytest.approx(expected, abs=1e-6)


def test_the_integrator_runs_only_inside_its_zone(config: VehicleConfig) -> None:
    pid = PidController(config, _params(kp=1.0, ki=1.0, zone=0.3))
    y = np.array([1.0, 0.0])
    state = pid.start(y, _hover(pid))
    _, state = pid.step(state, y, np.array([1.5, 0.0]))
    assert state.integral[0] == 0.0, "0.5 m off: outside the 0.3 m zone"
    _, state = pid.step(state, y, np.array([1.2, 0.0]))
    assert state.integral[0] == pytest.approx(config.controller.sample_time_s * 0.2)


def _settle(config: VehicleConfig, params: PidParams, samples: int = 3000) -> np.ndarray:
    """The linear plant of the design model under the PID, no noise; the final output."""
    plant = LinearPlant(config)
    pid = PidController(config, params)
    state = pid.start(plant.output())
    reference = np.array([1.0, 0.0])
    for _ in range(samples):
        result, state = pid.step(state, plant.output(), reference)
        plant.step(result.u_n)
    return plant.output()


def test_a_wrong_buoyancy_estimate_leaves_the_p_offset_and_the_integrator_removes_it(
    config: VehicleConfig,
) -> None:
    kp, wrong_ff = 20.0, 2.0
    # P only: kp·e must make up the 2 N the estimate lacks, so the vehicle hangs 0.1 m high.
    y = _settle(config, _params(kp=kp, kd=150.0, feedforward=wrong_ff))
    assert 1.0 - y[0] == pytest.approx((HOVER_N - wrong_ff) / kp, abs=STEADY_TOL_M)
    y = _settle(config, _params(kp=kp, ki=1.0, kd=150.0, feedforward=wrong_ff))
    assert abs(y[0] - 1.0) < STEADY_TOL_M
    assert abs(y[1]) < STEADY_TOL_M


def test_bad_settings_are_refused(config: VehicleConfig) -> None:
    with pytest.raises(ModelError, match="must not be negative"):
        PidController(config, _params(kp=-1.0))
    with pytest.raises(ModelError, match="integral zone"):
        PidController(config, _params(zone=0.0))
    with pytest.raises(ModelError, match="derivative filter"):
        PidController(config, dataclasses.replace(_params(), derivative_filter_s=0.0))


def test_in_the_sitl_the_applied_thrust_never_leaves_the_limits(config: VehicleConfig) -> None:
    mission = load_yaml_mission(ROOT / "configs" / "missions" / "tank_test.yaml")
    pid = PidController(config, _params(kp=40.0, ki=1.0, kd=200.0))
    run = closed_loop(config, mission, max_duration_s=60.0, controller=pid)
    samples = [s for s in run if s.mission_seq >= 0]  # armed: after the first sample
    u = np.array([(s.u_front_n, s.u_rear_n) for s in samples])
    du = np.array([(s.du_front_n, s.du_rear_n) for s in samples])
    lim = config.limits
    assert np.all(u >= np.array(lim.u_min_n) - BOUND_TOL_N)
    assert np.all(u <= np.array(lim.u_max_n) + BOUND_TOL_N)
    assert np.all(np.abs(du) <= np.array(lim.du_max_n) + BOUND_TOL_N)
    assert any(RATE in s.solver_status for s in samples), "this gain asks beyond the rate limit"
    assert all(s.solver_status.startswith(STATUS) for s in samples)
