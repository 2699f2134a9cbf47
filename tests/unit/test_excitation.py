"""The identification manoeuvre's pure core (autopilot/core/vehicle/excitation.py), sample by
sample."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from autopilot.config import VehicleConfig
from autopilot.core.vehicle import excitation as ex

LIMIT_TOL_N = 1e-12
BAND_M = 0.5
SEQ = 1


def prbs_period(seed: int) -> list[float]:
    return [ex.level(seed, 1.0, float(k)) for k in range(2 * 511)]


def test_the_sequences_are_maximal_length_and_balanced() -> None:
    values = prbs_period(3)
    assert values[:511] == values[511:], "period 511 = 2^9 - 1"
    assert values[:511].count(1.0) == 256, "an m-sequence has one more 1 than -1"
    # No shorter period: every shift but a whole period differs.
    assert all(values[:511] != values[p : p + 511] for p in range(1, 511))
    runs = [len(list(g)) for _, g in itertools.groupby(values[:511])]
    assert max(runs) == 9, "the longest run of an m-sequence of degree 9"


def test_each_value_is_held_its_dwell() -> None:
    e = ex.Excitation(180.0, 1.2, 1.0, SEQ)
    for t_s in np.arange(0.0, 180.0, 0.1):
        start = ex.SUM_DWELL_S * np.floor(t_s / ex.SUM_DWELL_S + 1e-9)
        assert ex.steps(e, t_s)[0] == ex.steps(e, start)[0]
    assert {abs(v) for t in range(180) for v in ex.steps(e, float(t))} == {1.2, 1.0}


def test_the_sum_share_makes_no_moment_and_the_difference_no_heave(config: VehicleConfig) -> None:
    v = config.vehicle
    g = ex.Geometry.of(v)
    s, d = g.sum_share, g.difference_share
    assert s[0] + s[1] == pytest.approx(1.0)
    assert v.x_front_m * s[0] + v.x_rear_m * s[1] == pytest.approx(0.0, abs=1e-15)
    assert d[0] + d[1] == 0.0 and d[1] - d[0] == 1.0


def stepped(
    config: VehicleConfig, error_m: float, u_prev: tuple[float, float], m: ex.Manoeuvre
) -> tuple[tuple[float, float] | None, ex.Manoeuvre]:
    e = ex.Excitation(180.0, 1.2, 1.0, SEQ)
    return ex.command(
        m, e, SEQ, 0.0, 12.3, error_m, BAND_M, u_prev, config.limits, ex.Geometry.of(config.vehicle)
    )


def hovering(hover: tuple[float, float]) -> ex.Manoeuvre:
    return ex.Manoeuvre(SEQ, 0.0, hover_n=hover)


def test_every_command_from_inside_the_limits_stays_inside_them(config: VehicleConfig) -> None:
    lim = config.limits
    rng = np.random.default_rng(0)
    for _ in range(2000):
        u_prev = tuple(rng.uniform(lim.u_min_n, lim.u_max_n))
        hover = tuple(rng.uniform(lim.u_min_n, lim.u_max_n))
        reach = ex.TAKEOVER_FRACTION * BAND_M  # beyond it the MPC flies, not the steps
        error = float(rng.uniform(-reach, reach))
        u, _ = stepped(config, error, u_prev, hovering(hover))  # type: ignore[arg-type]
        assert u is not None
        for i in range(2):
            assert lim.u_min_n[i] - LIMIT_TOL_N <= u[i] <= lim.u_max_n[i] + LIMIT_TOL_N
            step = u[i] - u_prev[i]
            assert lim.du_min_n[i] - LIMIT_TOL_N <= step <= lim.du_max_n[i] + LIMIT_TOL_N


def test_beyond_half_the_band_the_sum_pushes_back(config: VehicleConfig) -> None:
    hover = (1.9, 2.1)
    m = hovering(hover)
    deep, _ = stepped(config, 0.6 * BAND_M, hover, m)
    shallow, _ = stepped(config, -0.6 * BAND_M, hover, m)
    assert deep is not None and shallow is not None
    assert sum(deep) == pytest.approx(sum(hover) - 1.2), "too deep: less downward thrust"
    assert sum(shallow) == pytest.approx(sum(hover) + 1.2), "too shallow: more"


def test_near_the_bands_edge_the_mpc_flies_until_back_within_half(config: VehicleConfig) -> None:
    hover = (1.9, 2.1)
    u, m = stepped(config, 0.69 * BAND_M, hover, hovering(hover))
    assert u is not None and not m.guarded, "the steps fly up to TAKEOVER_FRACTION of the band"
    u, m = stepped(config, 1.01 * ex.TAKEOVER_FRACTION * BAND_M, hover, m)
    assert u is None and m.guarded
    u, m = stepped(config, 0.6 * BAND_M, hover, m)
    assert u is None and m.guarded, "still guarded until back within half the band"
    u, m = stepped(config, 0.4 * BAND_M, hover, m)
    assert u is not None and not m.guarded
    assert m.hover_n == hover, "the hover thrust survives the guard"


def test_the_hover_thrust_is_the_mean_of_the_last_of_the_settle() -> None:
    m = None
    for k in range(round(ex.SETTLE_S / 0.1)):
        t_s = 100.0 + 0.1 * k
        early = t_s - 100.0 < ex.SETTLE_S - ex.HOVER_S
        m = ex.settling(m, SEQ, 100.0, t_s, (9.0, 9.0) if early else (2.0, 3.0))
    assert m is not None and m.count == round(ex.HOVER_S / 0.1)
    assert (m.total_n[0] / m.count, m.total_n[1] / m.count) == pytest.approx((2.0, 3.0))
    restarted = ex.settling(m, SEQ, 107.0, 107.1, (2.0, 3.0))
    assert restarted is not None and restarted.count == 0, "leaving the band restarts the mean"
