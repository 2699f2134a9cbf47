"""Every failsafe end to end against the SITL: announced, in HEARTBEAT, acted on, latched."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import numpy as np
import pytest

from autopilot.mavlink.dialect import delphin as mavlink2
from tests.support import CONFIG_PATH
from tests.support.flight import Flight, flight

SURFACE = 9
DEPTH_HOLD = 2
STANDBY = 0
BOUND_TOL_N = 1e-9


def hold_at(f: Flight, depth_m: float) -> None:
    gcs = f.gcs
    assert gcs.arm(True) == mavlink2.MAV_RESULT_ACCEPTED
    assert gcs.set_mode(DEPTH_HOLD) == mavlink2.MAV_RESULT_ACCEPTED
    assert (
        gcs.command(mavlink2.MAV_CMD_DO_CHANGE_ALTITUDE, -depth_m) == mavlink2.MAV_RESULT_ACCEPTED
    )


def wait_mode(f: Flight, custom_mode: int, status: int, timeout_s: float = 30.0) -> None:
    hb = f.gcs.wait(
        "HEARTBEAT",
        timeout_s,
        lambda m: (
            m.type == mavlink2.MAV_TYPE_SUBMARINE
            and m.custom_mode == custom_mode
            and m.system_status == status
        ),
    )
    assert hb is not None, f"no HEARTBEAT mode {custom_mode} status {status}; {f.gcs.statustexts}"


def assert_latched_then_cleared(f: Flight, clearable: bool) -> None:
    gcs = f.gcs
    assert gcs.set_mode(DEPTH_HOLD) == mavlink2.MAV_RESULT_DENIED, "latched: no flying modes"
    assert gcs.arm(False) == mavlink2.MAV_RESULT_ACCEPTED
    result = gcs.set_mode(STANDBY)  # the operator clears the latch
    if clearable:
        assert result == mavlink2.MAV_RESULT_ACCEPTED
        f.wait_text("failsafes cleared")
        f.wait_status(mavlink2.MAV_STATE_STANDBY)
    else:
        assert result == mavlink2.MAV_RESULT_DENIED
        f.wait_text("cannot clear: still present")


def thrust_within_limits(f: Flight) -> None:
    samples = f.run_log()
    u = np.array([[s.u_front_n, s.u_rear_n] for s in samples if s.mode != "DISARMED"])
    du = np.diff(np.array([[s.u_front_n, s.u_rear_n] for s in samples]), axis=0)
    assert np.all(u <= 10.0 + BOUND_TOL_N)
    armed = np.array([s.mode != "DISARMED" for s in samples])
    assert np.all(np.abs(du[armed[1:] & armed[:-1]]) <= 2.0 + BOUND_TOL_N), (
        "rate limit even in failsafe"
    )


@pytest.mark.parametrize(
    ("fault", "words"),
    [
        ("depth-stop", "depth data"),
        ("depth-nan", "not a number"),
        ("attitude-stop", "sensor data"),
        ("attitude-nan", "not a number"),
        ("board-silent", "no board data"),
    ],
)
def test_bad_sensor_data_surfaces_without_mpc(tmp_path: Path, fault: str, words: str) -> None:
    sitl = ("--sensor-fault", f"{fault}:SIGUSR1", "--lockstep-timeout", "0.05")
    with flight(tmp_path, sitl_extra=sitl) as f:
        hold_at(f, 1.0)
        assert f.gcs.wait("GLOBAL_POSITION_INT", 30.0, lambda m: m.relative_alt < -800) is not None
        f.sitl.proc.send_signal(signal.SIGUSR1)  # the fault, now that the vehicle is flying
        text = f.wait_text("FAILSAFE sensor", 60.0)
        assert words in text and "surface" in text
        wait_mode(f, SURFACE, mavlink2.MAV_STATE_EMERGENCY)
        assert_latched_then_cleared(f, clearable=False)
        f.stop()
    samples = f.run_log()
    faulty = [s for s in samples if s.solver_status == "sensor_fault"]
    if fault not in ("board-silent", "depth-stop"):  # those stop the samples themselves
        assert faulty, "samples with bad data are logged as such"
        assert all(s.iterations == 0 for s in faulty), "no MPC on bad data"
    thrust_within_limits(f)


def test_lost_ground_station_holds_depth_as_configured(tmp_path: Path) -> None:
    with flight(tmp_path) as f:
        gcs = f.gcs
        # 2 s against heartbeats every 0.25 s: margin for a loaded test machine.
        assert gcs.set_param("FS_GCS_TOUT", 2.0) == pytest.approx(2.0)
        assert gcs.set_param("FS_GCS_ACTION", 2.0) == 2.0  # hold depth
        hold_at(f, 1.0)
        deadline = time.monotonic() + 4.0
        while time.monotonic() < deadline:  # a ground station that is there …
            gcs.heartbeat()
            gcs.wait("HEARTBEAT", 0.25)
        assert not any("FAILSAFE" in t for t in gcs.statustexts)
        text = f.wait_text("FAILSAFE gcs", 15.0)  # … and then is not
        assert "hold" in text
        wait_mode(f, DEPTH_HOLD, mavlink2.MAV_STATE_CRITICAL)
        for _ in range(6):  # it comes back: the failsafe stays latched until cleared
            gcs.heartbeat()
            gcs.wait("HEARTBEAT", 0.25)
        assert_latched_then_cleared(f, clearable=True)
        f.stop()


def test_deeper_than_the_maximum_surfaces(tmp_path: Path) -> None:
    with flight(tmp_path) as f:
        hold_at(f, 1.5)
        assert f.gcs.wait("GLOBAL_POSITION_INT", 60.0, lambda m: m.relative_alt < -1400) is not None
        assert f.gcs.set_param("FS_MAX_DEPTH", 1.2) == pytest.approx(1.2)
        text = f.wait_text("FAILSAFE depth", 20.0)
        assert "surface" in text
        wait_mode(f, SURFACE, mavlink2.MAV_STATE_CRITICAL)
        assert f.gcs.wait("GLOBAL_POSITION_INT", 60.0, lambda m: m.relative_alt > -300) is not None
        assert_latched_then_cleared(f, clearable=True)
        f.stop()
    thrust_within_limits(f)


def test_failed_solves_fly_the_last_plan_then_surface(tmp_path: Path) -> None:
    with flight(tmp_path) as f:
        hold_at(f, 1.0)
        assert f.gcs.wait("GLOBAL_POSITION_INT", 30.0, lambda m: m.relative_alt < -800) is not None
        # Ten OSQP iterations rarely meet the 1e-6 tolerances: nearly every solve now fails.
        assert f.gcs.set_param("MPC_MAXITER", 10.0) == 10.0
        text = f.wait_text("FAILSAFE solver", 30.0)
        assert "no plan left" in text
        wait_mode(f, SURFACE, mavlink2.MAV_STATE_EMERGENCY)
        f.stop()
    samples = f.run_log()
    starved = ("max_iter_reached", "solved_inaccurate")  # OSQP's answers at the iteration cap
    assert any(s.solver_status in starved for s in samples), "the starved solver says so"
    # A warm-started solve may still converge within ten iterations now and then, and a good
    # plan restarts the count: the last plan flies at most FS_SOLVER_MAX samples after the last
    # good one, then the vehicle surfaces.
    surfacing = next(i for i, s in enumerate(samples) if s.mode == "SURFACE")
    last_good = max(i for i, s in enumerate(samples[:surfacing]) if s.solver_status == "solved")
    flown_on_old_plan = samples[last_good + 1 : surfacing]
    fallback = 5  # FS_SOLVER_MAX in the shipped config
    assert all(s.solver_status in starved for s in flown_on_old_plan)
    assert all(s.mode == "DEPTH_HOLD" for s in flown_on_old_plan)
    assert len(flown_on_old_plan) == fallback, "the last plan flies FS_SOLVER_MAX samples"
    assert samples[-1].mode in ("SURFACE", "DISARMED")
    thrust_within_limits(f)


def test_a_disturbance_the_thrusters_cannot_hold_is_reported(tmp_path: Path) -> None:
    # On cue the vehicle turns 8 N heavier: 4 N net weight even at zero thrust, and the
    # thrusters can only push down (u ≥ 0.7 N): no command holds depth.
    with flight(tmp_path, sitl_extra=("--signal-buoyancy-step", "-8")) as f:
        assert f.gcs.set_param("FS_SAT_TOUT", 3.0) == pytest.approx(3.0)
        hold_at(f, 1.0)
        assert f.gcs.wait("GLOBAL_POSITION_INT", 30.0, lambda m: m.relative_alt < -800) is not None
        f.sitl.proc.send_signal(signal.SIGUSR1)
        text = f.wait_text("FAILSAFE disturbance", 60.0)
        assert "floor" in text
        f.stop()


def test_below_the_simulators_tank_depth_is_no_sensor_fault_on_the_vehicle(tmp_path: Path) -> None:
    """The daemon's plausibility floor is the vehicle's depth rating, not simulator.tank_depth_m.

    The vehicle's config keeps the shipped 4 m tank (a simulator setting) with FS_MAX_DEPTH
    10 m; the SITL flies it in 20 m of water. Holding 6 m is no sensor fault (before, the
    loader refused FS_MAX_DEPTH below the tank floor, and the daemon took any depth past
    5 m as impossible)."""
    good = CONFIG_PATH.read_text()
    vehicle = tmp_path / "vehicle.yaml"
    vehicle.write_text(good.replace("  max_depth_m: 3.8 ", "  max_depth_m: 10.0 ", 1))
    water = tmp_path / "water.yaml"
    water.write_text(good.replace("  tank_depth_m: 4.0 ", "  tank_depth_m: 20.0 ", 1))
    with flight(tmp_path, sitl_extra=("--config", str(water)), config=vehicle) as f:
        hold_at(f, 6.0)
        deep = f.gcs.wait("GLOBAL_POSITION_INT", 120.0, lambda m: m.relative_alt < -5800)
        assert deep is not None, f.gcs.statustexts
        assert not any("FAILSAFE" in t for t in f.gcs.statustexts), f.gcs.statustexts
        f.stop()
    samples = f.run_log()
    assert max(s.depth_m for s in samples) > 5.8
    assert not [s for s in samples if s.solver_status == "sensor_fault"]


def _rose_after_latch(f: Flight, by_m: float) -> bool:
    """The run log so far has the vehicle ``by_m`` above its true depth when SENSOR latched."""
    try:
        rows = f.run_log()
    except ValueError:  # the header not flushed yet
        return False
    after = [s for s in rows if s.solver_status == "sensor_fault"]
    return bool(after) and after[-1].true_depth_m < after[0].true_depth_m - by_m


STUCK_TIMEOUT_S = 2.0
"""FS_STUCK_TOUT of the shipped config: the documented time (docs/safety.md, Stuck sensors)."""


def test_a_stuck_pressure_sensor_latches_the_sensor_failsafe_within_its_timeout(
    tmp_path: Path,
) -> None:
    """A frozen reading with fresh timestamps latches the sensor failsafe FS_STUCK_TOUT of board
    time after the value froze, to a sample, however well the stamps advance."""
    with flight(tmp_path, sitl_extra=("--fault", "stuck-pressure@SIGUSR1")) as f:
        hold_at(f, 1.0)
        assert f.gcs.wait("GLOBAL_POSITION_INT", 30.0, lambda m: m.relative_alt < -900)
        f.sitl.proc.send_signal(signal.SIGUSR1)  # the sensor sticks while the vehicle holds
        text = f.wait_text("FAILSAFE sensor", 60.0)
        assert f"pressure reading frozen for {STUCK_TIMEOUT_S:.1f} s" in text, text
        assert "surface" in text
        wait_mode(f, SURFACE, mavlink2.MAV_STATE_EMERGENCY)
        # Surfacing is seen in the simulator's truth only (the reading is frozen): wait until the
        # run log shows the vehicle 0.1 m above where it latched, however fast the machine runs
        # the lockstep loop (stopping at once left too little simulated time on a loaded one).
        deadline = time.monotonic() + 60.0
        while not _rose_after_latch(f, 0.1) and time.monotonic() < deadline:
            time.sleep(0.2)
        f.stop()
    rows = f.run_log()
    latched = next(i for i, s in enumerate(rows) if s.solver_status == "sensor_fault")
    frozen = latched
    while rows[frozen - 1].depth_m == rows[latched].depth_m:
        frozen -= 1
    assert rows[latched].t_s - rows[frozen].t_s == pytest.approx(STUCK_TIMEOUT_S, abs=1e-6)
    after = rows[latched:]
    assert all(s.solver_status == "sensor_fault" for s in after), "no MPC on the frozen value"
    assert after[-1].true_depth_m < after[0].true_depth_m - 0.1, "surfacing, reading frozen"
