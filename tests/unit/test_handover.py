"""The old software's hand-over scheme, as the baseline reproduces it: which inputs may move at
which speed demand and speed (autopilot_tools/handover.py; DelphinROSv3's cacu_cons.pyx)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from autopilot.config import VehicleConfig
from autopilot.core.control.envelope.controller import EnvelopeState
from autopilot_tools.handover import HandoverController


@pytest.fixture
def controller(config: VehicleConfig) -> HandoverController:
    return HandoverController(config)


def _state(
    controller: HandoverController, demands: tuple[float, float], fin: float = 4.0
) -> EnvelopeState:
    state = controller.start(np.array([1.0, 0.0]))
    return replace(state, u=np.array([3.0, 5.0, fin]), speed_demands=demands)


def test_below_the_switch_the_thrusters_fly_alone(controller: HandoverController) -> None:
    b = controller.bounds(_state(controller, (0.0, 0.0)), 0.2, 0.3)
    assert (b.u_min[2], b.u_max[2]) == (0.0, 0.0)
    assert np.array_equal(b.u_max[:2], controller.problem.u_max[:2])


def test_above_the_switch_the_sternplanes_fly_and_the_thrusters_hold(
    controller: HandoverController,
) -> None:
    state = _state(controller, (0.8, 1.0))
    b = controller.bounds(state, 0.9, 1.0)
    assert np.array_equal(b.u_min[:2], state.u[:2]) and np.array_equal(b.u_max[:2], state.u[:2])
    assert not b.du_max[:2].any()
    assert (b.u_min[2], b.u_max[2]) == (controller.problem.u_min[2], controller.problem.u_max[2])
    slow = controller.bounds(state, 0.3, 1.0)
    assert (slow.u_min[2], slow.u_max[2]) == (0.0, 0.0), "no sternplanes below 0.4 m/s"
    pitch = controller.reference(state, np.array([2.0, 0.0]), 1.0, 0.9, 25.0)[1]
    assert pitch == pytest.approx(0.01 * 2.0 / math.sqrt(1.0))


def test_crossing_up_the_thrusters_fade_out_between_0_6_and_0_7_m_s(
    controller: HandoverController,
) -> None:
    state = _state(controller, (0.0, 0.0))
    fading = controller.bounds(state, 0.65, 1.0)
    expected = math.sqrt((0.7 - 0.65) / 0.1) * state.u[:2]
    assert np.allclose(fading.u_min[:2], expected) and np.allclose(fading.u_max[:2], expected)
    off = controller.bounds(state, 0.75, 1.0)
    assert not off.u_max[:2].any()


def test_crossing_down_the_sternplanes_fade_out_between_0_6_and_0_5_m_s(
    controller: HandoverController,
) -> None:
    state = _state(controller, (0.0, 1.0))
    fast = controller.bounds(state, 0.7, 0.3)
    assert not fast.u_max[:2].any() and not fast.du_max[:2].any(), "thrusters off above 0.6"
    fading = controller.bounds(state, 0.55, 0.3)
    assert fading.u_max[2] == pytest.approx(4.0 * (0.55 - 0.5) / 0.1)
    stopped = controller.bounds(state, 0.55, 0.0)
    assert (stopped.u_min[2], stopped.u_max[2]) == (0.0, 0.0), "a zero demand centres them"
