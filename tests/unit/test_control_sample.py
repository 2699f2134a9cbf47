"""The control sample in plain Python: sequences of board samples in, effects out, in milliseconds.

No process, socket or clock: what the service and the offline loop both run
(autopilot/core/vehicle/sample.py), fed good, stale, NaN, frozen and disturbed samples.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from autopilot.config import VehicleConfig
from autopilot.core.control.controller import Controller
from autopilot.core.control.limits import slew
from autopilot.core.control.thrusters import ActuatorCommand
from autopilot.core.vehicle import assembly, watch
from autopilot.core.vehicle import flight as fl
from autopilot.core.vehicle import sample as cs
from autopilot.core.vehicle.board import BoardSample
from autopilot.core.vehicle.events import Ready, Say, Severity, SurfaceCalibrated
from autopilot.core.vehicle.failsafe import Fault
from autopilot.core.vehicle.mission import Setpoint
from autopilot.core.vehicle.modes import Mode
from autopilot.core.vehicle.params import ParamTable
from autopilot.core.vehicle.sensing import pressure_from_depth

SURFACE_HPA = 1013.25
H_MS = 100
SLEW_TOL_N = 1e-12


def _context(config: VehicleConfig, surface_hpa: float | None = SURFACE_HPA) -> cs.Context:
    resolved, _ = ParamTable(config).build(ParamTable(config).defaults())
    assert resolved is not None
    return assembly.assemble(config, resolved, surface_hpa, Controller(config), "test")


def _board(
    config: VehicleConfig, k: int, depth_m: float, pitch_rad: float = 0.0, **changes: object
) -> BoardSample:
    press = pressure_from_depth(depth_m, SURFACE_HPA, config.vehicle.rho_kg_m3, 9.80665)
    noise = 1e-4 * math.sin(k)  # a live sensor never repeats exactly
    sample = BoardSample(k * H_MS, press + noise, k * H_MS, pitch_rad + noise, noise)
    return replace(sample, **changes)  # type: ignore[arg-type]


def _run(
    ctx: cs.Context, st: cs.LoopState, samples: list[BoardSample]
) -> tuple[cs.LoopState, list[cs.Effects]]:
    out = []
    for bs in samples:
        st, effects = cs.control_sample(ctx, st, bs)
        out.append(effects)
    return st, out


def _flying(
    config: VehicleConfig, ctx: cs.Context, depth_m: float = 1.0, start_m: float = 0.0
) -> cs.LoopState:
    """A loop that has started at ``start_m`` and is armed in AUTO on a one-item mission at
    ``depth_m``."""
    plan = fl.Flight(plan=(Setpoint(0, depth_m, 600.0, 0.2),))
    st = cs.start(plan, ctx.surface, None)
    st, _ = cs.control_sample(ctx, st, _board(config, 0, start_m))
    flight = fl.arm(st.flight, True, force=False, not_ready=cs.not_ready(st)).flight
    flight = fl.mission_start(flight, 0).flight
    return replace(st, flight=flight)


def _said(effects: list[cs.Effects]) -> list[str]:
    return [e.text for eff in effects for e in eff.events if isinstance(e, Say)]


def test_the_first_good_sample_gives_the_estimate_and_ready_and_disarmed_means_no_thrust(
    config: VehicleConfig,
) -> None:
    ctx = _context(config)
    st = cs.start(fl.Flight(), ctx.surface, None)
    st, effects = _run(ctx, st, [_board(config, k, 0.0) for k in range(5)])
    assert [any(isinstance(e, Ready) for e in eff.events) for eff in effects] == [True] + [
        False
    ] * 4
    assert all(eff.command.thrust_n == (0.0, 0.0) for eff in effects)
    assert all(eff.row is not None and eff.row.mode == "DISARMED" for eff in effects)
    assert cs.not_ready(st) is None and st.samples == 5


def test_flying_a_set_point_stays_inside_the_limits_and_logs_each_sample(
    config: VehicleConfig,
) -> None:
    ctx = _context(config)
    st = _flying(config, ctx)
    st, effects = _run(ctx, st, [_board(config, k, 0.0) for k in range(1, 30)])
    lim = config.limits
    u = np.array([eff.command.thrust_n for eff in effects])
    assert np.all(u >= np.array(lim.u_min_n) - SLEW_TOL_N) and np.all(
        u <= np.array(lim.u_max_n) + SLEW_TOL_N
    )
    assert np.all(np.abs(np.diff(u, axis=0)) <= 2.0 + SLEW_TOL_N)
    assert u[-1, 0] > 5.0, "a 1 m dive from the surface pushes down hard"
    rows = [eff.row for eff in effects]
    assert all(r is not None and r.mission_seq == 0 and r.solver_status == "solved" for r in rows)
    assert st.flight.mode is Mode.AUTO and not st.flight.failsafes.latched


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ({"press_hpa": math.nan}, "not a number"),
        ({"pitch_rad": math.nan}, "not a number"),
        ({"attitude_ms": 0}, "sensor data 1.00 s old"),
    ],
)
def test_bad_data_latches_the_sensor_failsafe_and_slews_to_the_minimum_thrust(
    config: VehicleConfig, change: dict[str, object], words: str
) -> None:
    ctx = _context(config)
    st = _flying(config, ctx, start_m=0.5)
    st, good = _run(ctx, st, [_board(config, k, 0.5) for k in range(1, 10)])
    u_before = good[-1].command.thrust_n
    assert u_before is not None
    st, bad = _run(ctx, st, [_board(config, k, 0.5, **change) for k in range(10, 16)])
    assert st.flight.failsafes.is_latched(Fault.SENSOR) and st.flight.mode is Mode.SURFACE
    assert any(words in text and "surface" in text for text in _said(bad))
    assert all(eff.row is not None and eff.row.solver_status == "sensor_fault" for eff in bad)
    # The one safe command: toward u_min at the rate limit, no MPC on bad data.
    expected = u_before
    for eff in bad:
        expected = slew(expected, config.limits.u_min_n, config.limits)
        assert eff.command.thrust_n == pytest.approx(expected, abs=SLEW_TOL_N)
    assert bad[-1].command.thrust_n == pytest.approx(config.limits.u_min_n)


def test_good_data_again_restarts_the_observer_from_the_thrust_applied(
    config: VehicleConfig,
) -> None:
    ctx = _context(config)
    st = _flying(config, ctx, start_m=0.2)
    st, _ = _run(ctx, st, [_board(config, 1, 0.2, press_hpa=math.nan)])
    assert st.stale
    st, after = _run(ctx, st, [_board(config, 2, 0.2)])
    assert not st.stale and after[0].row is not None
    assert after[0].row.solver_status == "gentle", "SURFACE: no MPC even on good data"


def test_a_depth_glitch_is_rejected_and_reported_and_a_run_of_them_is_the_sensor_failsafe(
    config: VehicleConfig,
) -> None:
    ctx = _context(config)
    glitch_max = ctx.resolved.failsafe.glitch_max
    st = _flying(config, ctx, start_m=1.0)
    st, _ = _run(ctx, st, [_board(config, k, 1.0) for k in range(1, 10)])
    st, one = _run(ctx, st, [_board(config, 10, 3.0), _board(config, 11, 1.0)])
    assert _said(one) == ["depth glitch rejected: 3.00 m after 1.00 m (1 so far)"]
    assert st.flight.failsafes.active is None and st.flight.mode is Mode.AUTO
    assert one[0].row is not None and one[0].row.solver_status == "solved", "MPC on the prediction"
    run = [_board(config, k, 3.0 if k % 2 else -0.5) for k in range(12, 12 + glitch_max)]
    st, said = _run(ctx, st, run)
    texts = _said(said)
    assert texts[0] == "depth glitch rejected: -0.50 m after 1.00 m (2 so far)"
    assert "depth glitch rejected: -0.50 m after 1.00 m (4 so far)" in texts
    assert not any("(3 so far)" in t or "(5 so far)" in t for t in texts), "powers of two"
    assert st.flight.failsafes.is_latched(Fault.SENSOR) and st.flight.mode is Mode.SURFACE
    assert f"{glitch_max} times in a row" in texts[-1]


def test_an_impossible_depth_is_a_glitch_after_a_good_one_and_the_failsafe_with_none_before(
    config: VehicleConfig,
) -> None:
    """71 m (8000 hPa) is below the 50 m depth rating; 2 m above the surface is above it."""
    ctx = _context(config)
    glitch_max = ctx.resolved.failsafe.glitch_max
    st = _flying(config, ctx, start_m=0.2)
    st, _ = _run(ctx, st, [_board(config, k, 0.2) for k in range(1, 10)])
    st, one = _run(ctx, st, [_board(config, 10, -2.0), _board(config, 11, 0.2)])
    assert _said(one) == ["depth glitch rejected: -2.00 m after 0.20 m (1 so far)"]
    assert st.flight.failsafes.active is None, "one sample above the surface: a glitch"
    deep = [_board(config, k, 0.2, press_hpa=8000.0) for k in range(12, 12 + glitch_max)]
    st, run = _run(ctx, st, deep)
    assert st.flight.failsafes.is_latched(Fault.SENSOR), "a run of them: the sensor failsafe"
    assert f"{glitch_max} times in a row" in _said(run)[-1]
    # Bad data restarts the estimate: the next impossible depth jumped from no good one.
    ctx2 = _context(config)
    st = _flying(config, ctx2, start_m=0.2)
    st, _ = _run(ctx2, st, [_board(config, 1, 0.2, press_hpa=math.nan)])
    st, wild = _run(ctx2, st, [_board(config, 2, 0.2, press_hpa=8000.0)])
    assert wild[0].row is not None and wild[0].row.solver_status == "sensor_fault", "not a glitch"
    assert not any("glitch" in t for t in _said(wild))
    st, after = _run(ctx2, st, [_board(config, 3, 0.2)])
    assert not any("glitch" in t for t in _said(after)), "a good depth after it is no glitch"


def test_a_frozen_pressure_reading_is_a_sensor_fault_after_the_stuck_timeout(
    config: VehicleConfig,
) -> None:
    ctx = _context(config)
    st = _flying(config, ctx, start_m=1.18)
    frozen = _board(config, 1, 1.18).press_hpa
    timeout_s = ctx.resolved.failsafe.stuck_timeout_s
    n = round(timeout_s * 1000 / H_MS)
    st, effects = _run(ctx, st, [_board(config, k, 1.0, press_hpa=frozen) for k in range(1, n + 3)])
    latched_at = next(i for i, eff in enumerate(effects) if _said([eff]))
    assert latched_at == n, "the n-th repeat after the first is timeout_s later"
    assert "pressure reading frozen for 2.0 s" in _said(effects)[0]
    assert st.flight.mode is Mode.SURFACE


def test_a_frozen_attitude_is_a_sensor_fault_but_a_repeated_timestamp_is_not(
    config: VehicleConfig,
) -> None:
    ctx = _context(config)
    st = _flying(config, ctx, start_m=0.3)
    # The board sends attitude at half the pressure rate: the same reading seen twice is fine.
    slow = [_board(config, k, 0.3, attitude_ms=(k // 2) * 2 * H_MS) for k in range(1, 60)]
    st, effects = _run(ctx, st, [replace(s, pitch_rad=1e-5 * (s.attitude_ms or 0)) for s in slow])
    assert not st.flight.failsafes.latched
    st, effects = _run(
        ctx,
        st,
        [
            replace(_board(config, k, 0.3), pitch_rad=0.01, pitch_rate_rad_s=0.0)
            for k in range(60, 90)
        ],
    )
    assert st.flight.failsafes.is_latched(Fault.SENSOR)
    assert any("attitude reading frozen" in text for text in _said(effects))


def test_deeper_than_the_maximum_depth_surfaces(config: VehicleConfig) -> None:
    ctx = _context(config)
    max_depth = ctx.resolved.failsafe.max_depth_m
    st = _flying(config, ctx, depth_m=3.5, start_m=max_depth - 0.2)
    st, effects = _run(ctx, st, [_board(config, k, max_depth + 0.05) for k in range(1, 4)])
    assert st.flight.failsafes.is_latched(Fault.DEPTH) and st.flight.mode is Mode.SURFACE
    assert "FAILSAFE depth" in _said(effects)[0]


def test_a_disturbance_the_thrust_cannot_hold_latches_after_its_timeout(
    config: VehicleConfig,
) -> None:
    ctx = _context(config)
    st = _flying(config, ctx, depth_m=1.0, start_m=2.0)
    timeout_s = ctx.resolved.failsafe.saturation_timeout_s
    # Measured ever deeper although the thrust sits on its floor: lost buoyancy beyond its range.
    # The watch judges the thrust low-passed over THRUST_FILTER_S, so the clock starts once the
    # filtered thrust is near the floor too (here about 10 s in, after the observer's transient).
    samples = [_board(config, k, 2.0 + 0.005 * k) for k in range(1, round(timeout_s * 10) + 160)]
    st, effects = _run(ctx, st, samples)
    assert st.flight.failsafes.is_latched(Fault.DISTURBANCE) and st.flight.mode is Mode.SURFACE
    latched = next(eff for eff in effects if any("FAILSAFE disturbance" in t for t in _said([eff])))
    assert latched.row is not None and latched.row.t_s >= timeout_s


def test_board_silence_and_the_control_sample_give_the_same_safe_command(
    config: VehicleConfig,
) -> None:
    """Depth stops while armed: the wall-clock tick takes over with the same single command."""
    ctx = _context(config)
    st = _flying(config, ctx, start_m=0.5)
    st, good = _run(ctx, st, [_board(config, k, 0.5) for k in range(1, 10)])
    ticks = []
    tick = st
    for i in range(6):
        tick, effects = watch.board_silent(ctx, tick, 0.6 + 0.1 * i, "depth data")
        ticks.append(effects.command.thrust_n)
    assert tick.flight.mode is Mode.SURFACE
    expected = good[-1].command.thrust_n
    assert expected is not None
    for thrust in ticks:
        expected = slew(expected, config.limits.u_min_n, config.limits)
        assert thrust == pytest.approx(expected, abs=SLEW_TOL_N)
    disarmed = replace(st, flight=fl.arm(st.flight, False, force=False, not_ready=None).flight)
    assert watch.board_silent(ctx, disarmed, 1.0, "board data")[1].command.thrust_n == (0.0, 0.0)


def test_a_stall_longer_than_the_sensor_timeout_latches_and_a_short_one_is_reported(
    config: VehicleConfig,
) -> None:
    ctx = _context(config)
    st = _flying(config, ctx)
    short, said = watch.loop_stalled(ctx, st, 0.3)
    assert not short.flight.failsafes.latched and "stalled 0.30 s" in said[0].text
    long, said = watch.loop_stalled(ctx, st, 3.1)
    assert long.flight.failsafes.is_latched(Fault.STALL) and long.flight.mode is Mode.SURFACE
    assert Fault.STALL not in long.flight.failsafes.present, "over once reported: clearable"
    idle = replace(st, flight=fl.arm(st.flight, False, force=False, not_ready=None).flight)
    disarmed, said = watch.loop_stalled(ctx, idle, 3.1)
    assert not disarmed.flight.failsafes.latched and "stalled 3.10 s" in said[0].text


def test_calibration_waits_for_air_pressure_and_says_so_once(config: VehicleConfig) -> None:
    ctx = _context(config, surface_hpa=None)
    st = cs.start(fl.Flight(), ctx.surface, None)
    under = [_board(config, k, 1.82) for k in range(30)]
    st, effects = _run(ctx, st, under)
    assert st.surface.hpa is None and cs.not_ready(st) is not None
    assert all(eff.command.thrust_n == (0.0, 0.0) and eff.row is None for eff in effects)
    refusals = [e for eff in effects for e in eff.events if isinstance(e, Say)]
    assert len(refusals) == 1 and refusals[0].severity is Severity.CRITICAL
    assert "not air pressure" in refusals[0].text
    st, effects = _run(ctx, st, [_board(config, k, 0.0) for k in range(30, 45)])
    calibrated = [e for eff in effects for e in eff.events if isinstance(e, SurfaceCalibrated)]
    assert len(calibrated) == 1 and calibrated[0].hpa == pytest.approx(SURFACE_HPA, abs=0.01)
    assert st.surface.source == "calibrated" and cs.not_ready(st) is None


RISE_M_S = 0.07
"""The SITL vehicle's terminal rise with its thrusters stopped (B − W = 4 N against its drag)."""


def test_a_vehicle_still_rising_in_air_pressure_range_is_not_calibrated(
    config: VehicleConfig,
) -> None:
    """0.78 m of water reads as air (1090 hPa): rising through it at 0.07 m/s, the window is
    not at rest and nothing is calibrated; at rest at the surface, it is."""
    ctx = _context(config, surface_hpa=None)
    st = cs.start(fl.Flight(), ctx.surface, None)
    rising = [_board(config, k, 0.7 - RISE_M_S * k * H_MS / 1000.0) for k in range(90)]
    st, effects = _run(ctx, st, rising[:90])
    assert st.surface.hpa is None, f"calibrated at {st.depth_m:.2f} m while rising"
    assert not any(isinstance(e, SurfaceCalibrated) for eff in effects for e in eff.events)
    st, effects = _run(ctx, st, [_board(config, k, 0.0) for k in range(100, 115)])
    assert st.surface.source == "calibrated"
    assert st.surface.hpa == pytest.approx(SURFACE_HPA, abs=0.01)


def test_a_restart_under_water_keeps_the_stored_surface(config: VehicleConfig) -> None:
    ctx = _context(config, surface_hpa=None)
    st = cs.start(fl.Flight(), ctx.surface, stored_hpa=SURFACE_HPA)
    st, effects = _run(ctx, st, [_board(config, k, 1.82) for k in range(12)])
    assert st.surface.source == "stored" and st.surface.hpa == SURFACE_HPA
    assert st.depth_m == pytest.approx(1.82, abs=1e-3)
    assert any("restarted under water" in text for text in _said(effects))
    assert not any(isinstance(e, SurfaceCalibrated) for eff in effects for e in eff.events)


def test_at_the_surface_a_restart_recalibrates_with_the_weather(config: VehicleConfig) -> None:
    ctx = _context(config, surface_hpa=None)
    st = cs.start(fl.Flight(), ctx.surface, stored_hpa=SURFACE_HPA + 3.0)  # the air pressure fell
    st, _effects = _run(ctx, st, [_board(config, k, 0.0) for k in range(12)])
    assert st.surface.source == "calibrated" and st.surface.hpa == pytest.approx(
        SURFACE_HPA, abs=0.01
    )


ENVELOPE_AT_REST_TOL_N = 1e-6
"""Two exact QP solutions (DAQP) of the same problem, by different code: float rounding."""


def test_the_envelope_tuning_at_rest_flies_the_thrust_of_the_paper_form_and_no_fins_or_propeller(
    config: VehicleConfig,
) -> None:
    envelope = config.controller.tunings["envelope"]
    paper = replace(envelope, formulation="paper")
    daqp = replace(config.controller.solver, backend="daqp")
    flights = {}
    for tuning in (envelope, paper):
        settings = assembly.resolved(config, tuning, solver=daqp)
        ctx = assembly.assemble(config, settings, SURFACE_HPA)
        st = _flying(config, ctx, depth_m=2.0, start_m=1.0)
        flights[tuning.formulation] = _run(ctx, st, [_board(config, k, 1.0) for k in range(1, 80)])
    (st, at_rest), (_, hover) = flights["envelope"], flights["paper"]
    for eff, ref in zip(at_rest, hover, strict=True):
        assert eff.command is not None and ref.command is not None
        np.testing.assert_allclose(
            eff.command.thrust_n, ref.command.thrust_n, atol=ENVELOPE_AT_REST_TOL_N
        )
        assert (eff.command.propeller_setpoint, eff.command.sternplane_deg) == (0.0, 0.0)
        assert eff.row is not None and ref.row is not None
        assert (eff.row.fin_angle_rad, eff.row.propeller_thrust_n, eff.row.surge_m_s) == (0, 0, 0)
        assert math.isnan(ref.row.fin_angle_rad), "a hover formulation logs no fins"
    assert at_rest[-1].command is not None and at_rest[-1].command.thrust_n[0] > 5.0
    assert st.surge_m_s == 0.0


def test_the_envelope_tuning_at_speed_commands_the_propeller_and_reports_its_speed(
    config: VehicleConfig,
) -> None:
    settings = assembly.resolved(config, config.controller.tunings["envelope"])
    ctx = assembly.assemble(config, settings, SURFACE_HPA)
    plan = fl.Flight(plan=(Setpoint(0, 1.0, 600.0, 0.2, speed_m_s=1.0),))
    st = cs.start(plan, ctx.surface, None)
    st, _ = cs.control_sample(ctx, st, _board(config, 0, 1.0))
    flight = fl.arm(st.flight, True, force=False, not_ready=cs.not_ready(st)).flight
    st = replace(st, flight=fl.mission_start(flight, 0).flight)
    st, effects = _run(ctx, st, [_board(config, k, 1.0) for k in range(1, 60)])
    setpoints = [eff.command.propeller_setpoint for eff in effects if eff.command is not None]
    prop = config.vertical_plane.propeller if config.vertical_plane is not None else None
    assert prop is not None
    assert setpoints[0] > 0.0 and max(setpoints) <= prop.max_setpoint
    assert np.all(np.diff(setpoints) <= prop.rate_setpoint_per_s * H_MS / 1000 + SLEW_TOL_N)
    rows = [eff.row for eff in effects if eff.row is not None]
    assert rows[-1].speed_ref_m_s == 1.0 and 0.0 < rows[-1].surge_m_s < 1.0
    assert rows[-1].propeller_thrust_n > 0.0 and st.surge_m_s > 0.0


def _diving_at_speed(
    config: VehicleConfig,
) -> tuple[cs.Context, cs.LoopState, ActuatorCommand | None]:
    """The envelope armed on a 2 m set-point at 1 m/s, 80 samples in: its context, its state and
    the last command it sent."""
    settings = assembly.resolved(config, config.controller.tunings["envelope"])
    ctx = assembly.assemble(config, settings, SURFACE_HPA)
    st = cs.start(fl.Flight(plan=(Setpoint(0, 2.0, 600.0, 0.2, speed_m_s=1.0),)), ctx.surface, None)
    st, _ = cs.control_sample(ctx, st, _board(config, 0, 1.0))
    flight = fl.arm(st.flight, True, force=False, not_ready=cs.not_ready(st)).flight
    st = replace(st, flight=fl.mission_start(flight, 0).flight)
    st, good = _run(ctx, st, [_board(config, k, 1.0) for k in range(1, 80)])
    return ctx, st, good[-1].command


def test_bad_data_at_speed_brings_propeller_and_sternplanes_to_rest_at_their_rates(
    config: VehicleConfig,
) -> None:
    """The envelope at speed diving with the sternplanes deflected, then the depth NaN: the
    sensor failsafe's samples, and the wall-clock tick's in place of samples that stop, move
    the propeller's set-point toward 0 and the sternplanes toward centre by one sample's rate
    each, and log what they command."""
    plane = config.vertical_plane
    assert plane is not None
    h = H_MS / 1000
    fin_step = plane.sternplanes.rate_deg_per_s * h
    setpoint_step = plane.propeller.rate_setpoint_per_s * h
    ctx, st, last = _diving_at_speed(config)
    assert last is not None and abs(last.sternplane_deg) > 2 * fin_step
    assert last.propeller_setpoint > 2 * setpoint_step
    _, bad = _run(ctx, st, [_board(config, k, 1.0, press_hpa=math.nan) for k in range(80, 90)])
    silent = []
    tick = st
    for i in range(len(bad)):
        tick, effects = watch.board_silent(ctx, tick, 0.6 + 0.1 * i, "depth data")
        silent.append(effects.command)
    fin, setpoint = last.sternplane_deg, last.propeller_setpoint
    for eff, alone in zip(bad, silent, strict=True):
        fin -= min(max(fin, -fin_step), fin_step)
        setpoint -= min(setpoint, setpoint_step)
        command, row = eff.command, eff.row
        assert command is not None and row is not None and alone is not None
        assert command.sternplane_deg == pytest.approx(fin, abs=SLEW_TOL_N)
        assert command.propeller_setpoint == pytest.approx(setpoint, abs=SLEW_TOL_N)
        assert row.fin_angle_rad == math.radians(command.sternplane_deg)
        assert row.propeller_thrust_n == command.propeller_thrust_n
        assert (alone.sternplane_deg, alone.propeller_setpoint) == (
            command.sternplane_deg,
            command.propeller_setpoint,
        ), "the tick and the sample: one command"
    assert fin == 0.0 and 0.0 < setpoint < last.propeller_setpoint


def test_a_disarm_at_speed_stops_the_propeller_and_centres_the_sternplanes_at_once(
    config: VehicleConfig,
) -> None:
    """Disarmed, nothing turns: the propeller's set-point goes to 0 and the sternplanes to centre
    in the disarm's own sample, as the thrusters stop (the ramp to rest is for an armed vehicle
    whose sample applies a thrust of its own)."""
    ctx, st, last = _diving_at_speed(config)
    assert last is not None and last.propeller_setpoint > 0.0 and last.sternplane_deg != 0.0
    disarmed = fl.arm(st.flight, False, force=True, not_ready=cs.not_ready(st)).flight
    assert not disarmed.armed
    st = replace(st, flight=disarmed)
    _, after = _run(ctx, st, [_board(config, k, 1.0) for k in range(80, 83)])
    for eff in after:
        assert eff.command is not None
        assert eff.command.propeller_setpoint == 0.0 and eff.command.sternplane_deg == 0.0
        assert eff.command.thrust_n == (0.0, 0.0)
