"""The DISTURBANCE decision (pure): heave force on a limit while losing ground, feedforward on."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from autopilot.config import VehicleConfig
from autopilot.config.simulator import BuoyancyStep
from autopilot.core.control.controller import Controller
from autopilot.core.control.disturbance import DisturbanceFeedforward
from autopilot.core.vehicle.failsafe import (
    SATURATION_MARGIN_N,
    DisturbanceWatch,
    SaturationWatch,
    heave_limit,
)
from autopilot.core.vehicle.params import ParamTable, tuning_label
from autopilot.mavlink.mission_items import waypoint
from autopilot.runlog import Sample
from sitl.closed_loop import RunOutcome, closed_loop

TIMEOUT_S = 10.0
BAND_M = 0.2
H_S = 0.1


def run(
    watch: DisturbanceWatch,
    config: VehicleConfig,
    thrust: list[tuple[float, float]],
    errors: list[float],
) -> list[str | None]:
    return [
        watch.update(k * H_S, u, e, BAND_M, config.limits, TIMEOUT_S)
        for k, (u, e) in enumerate(zip(thrust, errors, strict=True))
    ]


@pytest.mark.parametrize(
    ("u", "error_m", "expected"),
    [
        ((0.7, 0.7), 0.5, "floor"),
        ((0.7, 1.6), 0.5, "floor"),  # one thruster on its floor: no more heave force to give
        ((1.6, 0.75), 0.5, "floor"),  # within the margin of the floor
        ((1.6, 1.6), 0.5, None),
        ((0.7, 0.7), -0.5, None),  # too shallow: the floor is not what holds it back
        ((10.0, 4.0), -0.5, "ceiling"),
        ((10.0, 10.0), 0.5, None),
        ((0.7, 0.7), 0.0, None),
    ],
)
def test_heave_limit(
    config: VehicleConfig, u: tuple[float, float], error_m: float, expected: str | None
) -> None:
    assert heave_limit(u, config.limits, error_m) == expected


def test_one_thruster_on_the_floor_while_sinking_latches_after_the_timeout(
    config: VehicleConfig,
) -> None:
    """A feedforward keeps the rear thruster at 1.3 N: the decision still sees the floor."""
    steps = 200
    thrust = [(0.7, 1.3)] * steps
    errors = list(np.linspace(0.3, 2.0, steps))
    reasons = run(DisturbanceWatch(), config, thrust, errors)
    latched = [k for k, r in enumerate(reasons) if r is not None]
    assert latched, "never latched"
    assert latched[0] * H_S == pytest.approx(TIMEOUT_S, abs=H_S)  # the filter starts at u(0)
    assert "floor" in str(reasons[latched[0]])


def test_a_normal_ascent_at_the_floor_never_latches(config: VehicleConfig) -> None:
    """Both thrusters on the floor for 30 s, the error shrinking at 0.1 m/s: still recovering."""
    steps = 300
    reasons = run(
        DisturbanceWatch(), config, [(0.7, 0.7)] * steps, list(3.0 - 0.01 * np.arange(steps))
    )
    assert not any(reasons)


def test_a_hold_inside_the_band_never_latches(config: VehicleConfig) -> None:
    steps = 300
    rng = np.random.default_rng(1)
    reasons = run(
        DisturbanceWatch(), config, [(0.7, 0.7)] * steps, list(rng.normal(0, 0.05, steps))
    )
    assert not any(reasons)


def test_too_shallow_on_the_ceiling_latches(config: VehicleConfig) -> None:
    steps = 200
    reasons = run(
        DisturbanceWatch(), config, [(10.0, 9.0)] * steps, list(np.linspace(-0.3, -1.0, steps))
    )
    assert any(r is not None and "ceiling" in r for r in reasons)


def unholdable_flight(
    config: VehicleConfig, outcome: list[RunOutcome] | None = None
) -> list[Sample]:
    """The paper's aggressive set with the disturbance feedforward, holding 1 m; 10 N heavier at
    50 s: B − W = −6 N, which no thrust of at least 0.7 N per thruster downward can hold. The
    option is switched on as the service does it: by the tuning (MPC_DOB_FN)."""
    sim = dataclasses.replace(config.simulator, buoyancy_steps=(BuoyancyStep(50.0, -10.0),))
    plant = dataclasses.replace(config, simulator=sim)
    solver = dataclasses.replace(config.controller.solver, time_limit_s=1.0)
    tuning = dataclasses.replace(
        config.controller.tunings["aggressive"], dob_force_noise_n=0.5, dob_depth_noise_m=0.01
    )
    return list(
        closed_loop(
            plant,
            (waypoint(0, 1.0, 300.0, 0.2),),
            tuning=tuning,
            solver=solver,
            max_duration_s=110.0,
            outcome=outcome,
        )
    )


def test_the_option_is_the_tunings_and_a_parameter(config: VehicleConfig) -> None:
    table = ParamTable(config)
    assert Controller(config).disturbance is None, "off as shipped, as the paper flies"
    values, reason = table.propose(table.defaults(), "MPC_DOB_FN", 0.5)
    assert reason is None, reason
    resolved, reason = table.build(values)
    assert resolved is not None, reason
    controller = Controller(config, resolved.tuning)
    assert isinstance(controller.disturbance, DisturbanceFeedforward)
    assert "dob=0.5" in tuning_label(None, resolved.tuning)
    _, refused = table.propose(table.defaults(), "MPC_DOB_FN", -1.0)
    assert refused is not None and refused.startswith("MPC_DOB_FN")


def test_the_flight_itself_latches_the_disturbance_failsafe_with_the_feedforward_on(
    config: VehicleConfig,
) -> None:
    """Not a replay: the control sample (as the service flies it) latches DISTURBANCE."""
    outcome: list[RunOutcome] = []
    unholdable_flight(config, outcome)
    assert outcome[0].failsafe is not None, outcome[0]
    first, *_ = outcome[0].failsafe.split(", ")  # later the tank floor trips the depth one
    assert first == "disturbance", outcome[0]
    assert outcome[0].failsafe_t_s is not None
    assert 50.0 + TIMEOUT_S <= outcome[0].failsafe_t_s < 50.0 + TIMEOUT_S + 8.0


def test_the_unholdable_disturbance_is_detected_with_the_feedforward_on(
    config: VehicleConfig,
) -> None:
    samples = unholdable_flight(config)
    assert max(s.true_depth_m for s in samples) > 1.5, "the vehicle sinks, heavier than it holds"
    assert samples[-1].u_front_n < 0.0 and samples[-1].u_rear_n < 0.0, "then reverse thrust"
    watch, old = DisturbanceWatch(), SaturationWatch()
    latched_at = old_latched_at = None
    bumps = 0
    for s in samples:
        error = s.depth_m - s.depth_ref_m
        if watch.update(s.t_s, (s.u_front_n, s.u_rear_n), error, BAND_M, config.limits, TIMEOUT_S):
            latched_at = latched_at if latched_at is not None else s.t_s
        # The decision before this one: both thrusters exactly on the floor, sample by sample.
        both = all(abs(u - 0.7) < 1e-6 for u in (s.u_front_n, s.u_rear_n))
        if old.update(s.t_s, both and error > 0.0, error, BAND_M) >= TIMEOUT_S:
            old_latched_at = old_latched_at if old_latched_at is not None else s.t_s
        bumps += s.t_s > 55.0 and not both and error > BAND_M
    assert bumps > 0, "the feedforward must lift the thrust off the floor while sinking"
    assert old_latched_at is None, "the old decision misses it (the case this fixes)"
    assert latched_at is not None and latched_at < 50.0 + TIMEOUT_S + 8.0
    assert SATURATION_MARGIN_N < 0.71, "a holdable hover (1.41 N front at B − W = 3 N) is not on it"


def test_a_new_set_point_restarts_the_clock_of_a_vehicle_rising_at_minimum_thrust(
    config: VehicleConfig,
) -> None:
    """An item at 3.0 m ends on its first sample in band while the vehicle overshoots to 3.24 m
    on minimum thrust; the next item is at 1.0 m, and the vehicle rises at minimum thrust toward
    it, 3.24 → 2.51 m in 10 s. Judged against the clock and the error the overshoot started,
    that is a vehicle losing ground (the error went from +0.24 to +2.2 m) and DISTURBANCE
    latches; judged against the new set-point, it is an ascent that is recovering."""
    floor = (0.7, 0.7)
    overshoot = [(k * H_S, 3.24, 3.0) for k in range(20)]
    rising = [(2.0 + k * H_S, 3.24 - 0.073 * k * H_S, 1.0) for k in range(101)]
    samples = overshoot + rising

    def latched(with_setpoint: bool) -> list[str]:
        watch = DisturbanceWatch()
        reasons = []
        for t, depth, setpoint in samples:
            reason = watch.update(
                t,
                floor,
                depth - setpoint,
                BAND_M,
                config.limits,
                TIMEOUT_S,
                setpoint if with_setpoint else None,
            )
            if reason is not None:
                reasons.append(reason)
        return reasons

    assert latched(with_setpoint=False), "the clock carried across the set-point latches"
    assert not latched(with_setpoint=True), "a new set-point restarts it"
