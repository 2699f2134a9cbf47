"""The rules of docs/board.md, judged on what a checker recorded from a board: pure, no I/O.

Times: ``*_s`` of the checker's monotonic clock at arrival or sending; ``time_boot_ms`` and
``time_usec`` are the board's. Frame: pitch positive nose-up (rad), rpm positive pushing the
vehicle down, pressure absolute (hPa), battery current positive discharging (A).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

PASS, FAIL, SKIP = "pass", "FAIL", "skip"

MIN_RATE_FRACTION = 0.95
"""A stream at less than this fraction of 1/h misses control samples."""
MAX_RATE_FRACTION = 1.05
"""A stream faster than this fraction of 1/h is not at the rate the model was built for: the
autopilot has to decimate it (docs/board.md, "Time base")."""
HEALTH_MIN_HZ = 1.0
"""BATTERY_STATUS, SYS_STATUS and SCALED_PRESSURE: at least once a second."""
HEALTH_MAX_GAP_S = 1.5
"""The longest silence of a health report, from the first sample to the end of the check: one
second and the arrival jitter of a report sent exactly once a second."""
BATTERY_RANGE_V = (5.0, 100.0)
"""A 2-cell pack to a 96 V one: millivolts (×1000) or a pack not measured (0) fall outside."""
BATTERY_MAX_A = 200.0
"""More than any thruster pack of a vehicle this size delivers: not amperes (or not measured,
-1 cA, falls below 0)."""
HULL_PRESSURE_RANGE_HPA = (300.0, 1500.0)
"""A sealed hull's air, from one pumped down for a vacuum test to one warmed in the sun."""
HULL_TEMPERATURE_RANGE_CDEGC = (-500, 6000)
JITTER_FRACTION = 0.3
"""p99 of |interval − median interval| / h: the autopilot takes a sample within h/2 of its
instant, so an interval this far off is still the right sample."""
MAX_GAP_SAMPLES = 2.5
"""The longest silence, in samples; the sensor failsafe fires at 0.5 s (five)."""
CLOCK_TOLERANCE = 0.02
"""Board time against wall time: a real-time board's clock runs at 1 ± this."""
SAME_INSTANT_FRACTION = 0.99
HEARTBEAT_PERIOD_S = 2.0
PRESSURE_RANGE_HPA = (800.0, 1600.0)
"""From a high-altitude lake surface to 6 m under water: Pa (×100) or kPa (÷10) fall outside."""
TEMPERATURE_RANGE_CDEGC = (-500, 6000)
PITCH_LIMIT_RAD = 0.6
"""A hovering AUV on the bench or in the tank stays well inside ±35°; degrees do not."""
PITCH_RATE_LIMIT_RAD_S = 2.0
RPM_LIMIT_FRACTION = 1.5
"""ESC_STATUS rpm beyond this fraction of ``thrusters.max_rpm`` is not rev/min."""
ALIVE_S = 2.0
"""A live sensor's value is never bit-identical for this long (its noise, the vehicle)."""
FOLLOW_TOLERANCE = 0.15
"""Steady rpm within this fraction of the command: sign, units and scaling are right."""
SETTLE_S = 1.0
"""After a step the ESC has this long to settle before ``command-followed`` is judged."""
MOVED_FRACTION = 0.25
"""``answer-latency``: the first ESC_STATUS whose rpm has moved this far toward the step."""
LATENCY_SAMPLES = 2.0
LATENCY_SLACK_S = 0.05
STOPPED_FRACTION = 0.1
"""``esc-timeout``: a thruster below this fraction of the test speed has stopped."""
SPIN_DOWN_S = 0.8
"""Allowed for the rotor to run down once the ESC has timed out."""
KEEP_RUNNING_SAMPLES = 2.0
"""A board must ride out this many missed commands without stopping the thrusters."""
DROP_WEIGHT_CONTROL = 7
"""SET_ACTUATOR_CONTROL_TARGET.controls entry of the drop-weight (docs/board.md)."""
LEAK = 0x02
"""MAV_SYS_STATUS_SENSOR_LEAK, in SYS_STATUS's extended sensor bits."""
EXTENSION_USED = 0x80000000
"""MAV_SYS_STATUS_EXTENSION_USED, in SYS_STATUS's sensors present: the extended bits are."""


@dataclass(frozen=True)
class Expectations:
    """What the board must do, from the config (docs/board.md)."""

    sample_period_s: float
    command_timeout_s: float
    max_rpm: float


@dataclass
class Recording:
    """Everything the checker saw and sent, in arrival order."""

    pressure: list[tuple[float, int, float, int]] = field(default_factory=list)
    """(arrival_s, time_boot_ms, press_abs_hpa, temperature_cdegc)"""
    attitude: list[tuple[float, int, float, float]] = field(default_factory=list)
    """(arrival_s, time_boot_ms, pitch_rad, pitch_rate_rad_s)"""
    esc: list[tuple[float, int, float, float]] = field(default_factory=list)
    """(arrival_s, time_usec, front_rpm, rear_rpm)"""
    hull: list[tuple[float, int, float, int]] = field(default_factory=list)
    """SCALED_PRESSURE: (arrival_s, time_boot_ms, press_abs_hpa, temperature_cdegc)"""
    battery: list[tuple[float, float, float]] = field(default_factory=list)
    """BATTERY_STATUS: (arrival_s, voltage_v (the measured cells' sum), current_a)"""
    sys_status: list[tuple[float, int, int, int, int]] = field(default_factory=list)
    """SYS_STATUS: (arrival_s, present, present_extended, enabled_extended, health_extended)"""
    heartbeats: list[float] = field(default_factory=list)
    commands: list[tuple[float, float, float]] = field(default_factory=list)
    """(sent_s, front_rpm, rear_rpm) of every SET_ACTUATOR_CONTROL_TARGET"""
    answer_delays_s: list[float] = field(default_factory=list)
    """The checker's own: pressure arrival to its answer (not a board rule)."""
    started_s: float = 0.0
    step_s: float | None = None
    """When the first command at the test speed was sent."""
    reverse_s: float | None = None
    """When the first command at minus the test speed was sent."""
    test_rpm: float = 0.0
    stopped_commanding_s: float | None = None
    ended_s: float = 0.0
    other_sources: int = 0
    """Board data from a second system/component, ignored."""


@dataclass(frozen=True)
class Verdict:
    rule: str
    status: str
    measured: str
    requirement: str


def check(rec: Recording, exp: Expectations) -> list[Verdict]:
    """Every rule, in the order docs/board.md lists them."""
    h = exp.sample_period_s
    out = [_heartbeat(rec)]
    if len(rec.pressure) < 3:
        out.append(Verdict("sample-rate", FAIL, f"{len(rec.pressure)} SCALED_PRESSURE2", "data"))
        return out
    out += [
        _rate(rec, h),
        _jitter(rec, h),
        _monotonic(rec),
        _clock(rec),
        _same_instant(rec),
        _units(rec, exp),
        _alive(rec),
        _keeps_sending(rec, h),
        _battery(rec),
        _leak(rec),
        _hull(rec),
    ]
    if rec.test_rpm == 0.0 or rec.step_s is None:
        why = "not commanded (--rpm 0)"
        skipped = ("command-followed", "reverse-followed", "answer-latency", "esc-timeout")
        out += [Verdict(r, SKIP, why, "") for r in skipped]
    else:
        out += [
            _followed(rec, reverse=False),
            _followed(rec, reverse=True),
            _latency(rec, h),
            _esc_timeout(rec, exp),
        ]
    out.append(
        Verdict(
            "drop-weight",
            SKIP,
            "never commanded: its release is one-way",
            f"controls[{DROP_WEIGHT_CONTROL}] above 0.5 releases it: check it by hand at the bench",
        )
    )
    return out


def _heartbeat(rec: Recording) -> Verdict:
    times = [rec.started_s, *rec.heartbeats, rec.ended_s]
    gap = max(b - a for a, b in itertools.pairwise(times))
    ok = bool(rec.heartbeats) and gap <= HEARTBEAT_PERIOD_S + 0.5
    return Verdict(
        "heartbeat",
        PASS if ok else FAIL,
        f"{len(rec.heartbeats)} heartbeats, longest gap {gap:.2f} s",
        f"HEARTBEAT at least every {HEARTBEAT_PERIOD_S:g} s",
    )


def _rate(rec: Recording, h: float) -> Verdict:
    slowest, fastest, text = math.inf, 0.0, []
    for name, times in (
        ("pressure", [p[0] for p in rec.pressure]),
        ("attitude", [a[0] for a in rec.attitude]),
        ("esc", [e[0] for e in rec.esc]),
    ):
        if len(times) < 2:
            slowest = 0.0
            text.append(f"{name} {len(times)} messages")
            continue
        rate = (len(times) - 1) / (times[-1] - times[0])
        slowest, fastest = min(slowest, rate * h), max(fastest, rate * h)
        text.append(f"{name} {rate:.2f} Hz")
    ok = slowest >= MIN_RATE_FRACTION and fastest <= MAX_RATE_FRACTION
    if fastest > MAX_RATE_FRACTION:
        text.append("faster than 1/h: the autopilot decimates it")
    return Verdict(
        "sample-rate",
        PASS if ok else FAIL,
        ", ".join(text),
        f"SCALED_PRESSURE2, ATTITUDE, ESC_STATUS each at 1/h = {1 / h:g} Hz "
        f"({MIN_RATE_FRACTION / h:.2f}–{MAX_RATE_FRACTION / h:.2f} Hz)",
    )


def _jitter(rec: Recording, h: float) -> Verdict:
    arrivals = np.array([p[0] for p in rec.pressure])
    intervals = np.diff(arrivals)
    p99 = float(np.percentile(np.abs(intervals - np.median(intervals)), 99))
    gap = float(intervals.max())
    ok = p99 <= JITTER_FRACTION * h and gap <= MAX_GAP_SAMPLES * h
    return Verdict(
        "jitter",
        PASS if ok else FAIL,
        f"arrival interval p99 deviation {1000 * p99:.1f} ms, longest {1000 * gap:.0f} ms",
        f"p99 deviation ≤ {1000 * JITTER_FRACTION * h:.0f} ms, "
        f"no gap over {1000 * MAX_GAP_SAMPLES * h:.0f} ms",
    )


def _monotonic(rec: Recording) -> Verdict:
    bad = []
    for name, stamps in (
        ("SCALED_PRESSURE2.time_boot_ms", [p[1] for p in rec.pressure]),
        ("ATTITUDE.time_boot_ms", [a[1] for a in rec.attitude]),
        ("ESC_STATUS.time_usec", [e[1] for e in rec.esc]),
    ):
        steps = np.diff(np.array(stamps, dtype=float))
        if np.any(steps <= 0):
            bad.append(f"{name} repeats or goes back {int(np.sum(steps <= 0))} times")
    return Verdict(
        "timestamps",
        FAIL if bad else PASS,
        "; ".join(bad) or "every stamp advances",
        "each stream's stamp strictly increasing",
    )


def _clock(rec: Recording) -> Verdict:
    first, last = rec.pressure[0], rec.pressure[-1]
    wall = last[0] - first[0]
    board = (last[1] - first[1]) / 1000.0
    ratio = board / wall if wall > 0 else math.nan
    ok = abs(ratio - 1.0) <= CLOCK_TOLERANCE
    return Verdict(
        "board-clock",
        PASS if ok else FAIL,
        f"{board:.3f} s of time_boot_ms in {wall:.3f} s (×{ratio:.3f})",
        f"time_boot_ms runs at wall-clock rate ±{100 * CLOCK_TOLERANCE:g} %",
    )


def _same_instant(rec: Recording) -> Verdict:
    attitude_before: dict[int, float] = {a[1]: a[0] for a in rec.attitude}
    esc_stamps = {e[1] for e in rec.esc}
    matched = sum(
        1
        for arrival, t_ms, _, _ in rec.pressure
        if attitude_before.get(t_ms, math.inf) <= arrival and t_ms * 1000 in esc_stamps
    )
    fraction = matched / len(rec.pressure)
    return Verdict(
        "same-instant",
        PASS if fraction >= SAME_INSTANT_FRACTION else FAIL,
        f"{100 * fraction:.1f} % of pressure samples",
        "ATTITUDE (before it) and ESC_STATUS stamped with each pressure sample's instant",
    )


def _units(rec: Recording, exp: Expectations) -> Verdict:
    press = np.array([p[2] for p in rec.pressure])
    temp = np.array([p[3] for p in rec.pressure])
    pitch = np.array([a[2] for a in rec.attitude] or [0.0])
    rate = np.array([a[3] for a in rec.attitude] or [0.0])
    rpm = np.array([e[2:] for e in rec.esc] or [(0.0, 0.0)])
    problems = []
    if not (
        np.all(np.isfinite(press)) and np.all(np.isfinite(pitch)) and np.all(np.isfinite(rate))
    ):
        problems.append("non-finite values")
    lo, hi = PRESSURE_RANGE_HPA
    if np.any((press < lo) | (press > hi)):
        problems.append(f"press_abs {np.nanmin(press):.5g}..{np.nanmax(press):.5g} hPa")
    if np.any((temp < TEMPERATURE_RANGE_CDEGC[0]) | (temp > TEMPERATURE_RANGE_CDEGC[1])):
        problems.append(f"temperature {temp.min()}..{temp.max()} cdegC")
    if np.nanmax(np.abs(pitch)) > PITCH_LIMIT_RAD:
        problems.append(f"|pitch| up to {np.nanmax(np.abs(pitch)):.3g} (degrees?)")
    if np.nanmax(np.abs(rate)) > PITCH_RATE_LIMIT_RAD_S:
        problems.append(f"|pitch rate| up to {np.nanmax(np.abs(rate)):.3g}")
    if np.nanmax(np.abs(rpm)) > RPM_LIMIT_FRACTION * exp.max_rpm:
        problems.append(f"|rpm| up to {np.nanmax(np.abs(rpm)):.5g}")
    measured = (
        f"press_abs {press.min():.2f}..{press.max():.2f} hPa, "
        f"pitch {np.degrees(pitch.min()):.2f}..{np.degrees(pitch.max()):.2f}°"
    )
    return Verdict(
        "units",
        FAIL if problems else PASS,
        "; ".join(problems) or measured,
        f"press_abs hPa in [{lo:g}, {hi:g}], pitch rad |θ| ≤ {PITCH_LIMIT_RAD}, "
        f"pitch rate rad/s ≤ {PITCH_RATE_LIMIT_RAD_S:g}, temperature cdegC, "
        f"|rpm| ≤ {RPM_LIMIT_FRACTION * exp.max_rpm:g}",
    )


def _longest_constant(times: Sequence[float], values: Sequence[float]) -> float:
    longest, start = 0.0, 0
    for i in range(1, len(values)):
        if values[i] != values[start]:
            start = i
        longest = max(longest, times[i] - times[start])
    return longest


def _alive(rec: Recording) -> Verdict:
    pressure = _longest_constant([p[0] for p in rec.pressure], [p[2] for p in rec.pressure])
    pitch = _longest_constant([a[0] for a in rec.attitude], [a[2] for a in rec.attitude])
    ok = pressure < ALIVE_S and pitch < ALIVE_S
    return Verdict(
        "alive",
        PASS if ok else FAIL,
        f"press_abs unchanged for up to {pressure:.1f} s, pitch for {pitch:.1f} s",
        f"no value frozen for {ALIVE_S:g} s while its stamps advance (a stuck sensor)",
    )


def _keeps_sending(rec: Recording, h: float) -> Verdict:
    if rec.stopped_commanding_s is None:
        return Verdict("keeps-sending", SKIP, "commands never stopped", "")
    after = [p[0] for p in rec.pressure if p[0] > rec.stopped_commanding_s]
    rate = (len(after) - 1) / (after[-1] - after[0]) if len(after) > 2 else 0.0
    return Verdict(
        "keeps-sending",
        PASS if rate * h >= MIN_RATE_FRACTION else FAIL,
        f"{rate:.2f} Hz of pressure samples with no commands",
        "the board keeps sampling when the autopilot falls silent",
    )


def _command_window(rec: Recording, reverse: bool) -> list[tuple[float, int, float, float]]:
    assert rec.step_s is not None  # checked by the caller
    stopped = rec.stopped_commanding_s if rec.stopped_commanding_s is not None else rec.ended_s
    if reverse:
        if rec.reverse_s is None:
            return []
        start, end = rec.reverse_s, stopped
    else:
        start, end = rec.step_s, rec.reverse_s if rec.reverse_s is not None else stopped
    return [e for e in rec.esc if start + SETTLE_S <= e[0] <= end]


def _followed(rec: Recording, reverse: bool) -> Verdict:
    rule = "reverse-followed" if reverse else "command-followed"
    window = _command_window(rec, reverse)
    commanded = -rec.test_rpm if reverse else rec.test_rpm
    if not window:
        return Verdict(rule, FAIL, f"no ESC_STATUS while commanded {commanded:.0f} rpm", "")
    rpm = np.array([e[2:] for e in window])
    mean = rpm.mean(axis=0)
    error = np.abs(mean - commanded) / abs(commanded)
    return Verdict(
        rule,
        PASS if np.all(error <= FOLLOW_TOLERANCE) else FAIL,
        f"front {mean[0]:.0f}, rear {mean[1]:.0f} rpm for {commanded:.0f} commanded",
        f"ESC_STATUS rpm within {100 * FOLLOW_TOLERANCE:g} % of the command, same sign",
    )


def _latency(rec: Recording, h: float) -> Verdict:
    assert rec.step_s is not None
    before = [e for e in rec.esc if e[0] <= rec.step_s]
    start = np.array(before[-1][2:]) if before else np.zeros(2)
    limit = LATENCY_SAMPLES * h + LATENCY_SLACK_S
    for arrival, _, front, rear in rec.esc:
        if arrival <= rec.step_s:
            continue
        moved = (np.array([front, rear]) - start) / (rec.test_rpm - start + 1e-9)
        if np.all(moved >= MOVED_FRACTION):
            delay = arrival - rec.step_s
            return Verdict(
                "answer-latency",
                PASS if delay <= limit else FAIL,
                f"rpm moved {100 * MOVED_FRACTION:g} % toward a step {1000 * delay:.0f} ms "
                "after the command",
                f"≤ {1000 * limit:.0f} ms (the next sample or the one after)",
            )
    return Verdict("answer-latency", FAIL, "the rpm never moved toward the command", "")


def _esc_timeout(rec: Recording, exp: Expectations) -> Verdict:
    if rec.stopped_commanding_s is None:
        return Verdict("esc-timeout", SKIP, "commands never stopped", "")
    last = rec.stopped_commanding_s
    after = [(e[0] - last, max(abs(e[2]), abs(e[3]))) for e in rec.esc if e[0] > last]
    stopped_at = next((t for t, rpm in after if rpm <= STOPPED_FRACTION * rec.test_rpm), None)
    early = KEEP_RUNNING_SAMPLES * exp.sample_period_s
    late = exp.command_timeout_s + SPIN_DOWN_S
    requirement = (
        f"thrusters run on for {1000 * early:.0f} ms after the last command and are stopped "
        f"by {1000 * late:.0f} ms (timeout {1000 * exp.command_timeout_s:.0f} ms + spin-down)"
    )
    if stopped_at is None:
        span = after[-1][0] if after else 0.0
        return Verdict(
            "esc-timeout", FAIL, f"still turning {span:.1f} s after the last command", requirement
        )
    ok = early <= stopped_at <= late
    return Verdict(
        "esc-timeout",
        PASS if ok else FAIL,
        f"stopped {1000 * stopped_at:.0f} ms after the last command",
        requirement,
    )


def _longest_gap(times: Sequence[float], rec: Recording) -> float:
    """The longest silence of a report, from the first sample to the end of the check."""
    edges = [rec.pressure[0][0], *times, rec.ended_s]
    return max(b - a for a, b in itertools.pairwise(edges))


def _battery(rec: Recording) -> Verdict:
    requirement = (
        f"BATTERY_STATUS at least every {1 / HEALTH_MIN_HZ:g} s: voltage (cells, mV) "
        f"{BATTERY_RANGE_V[0]:g}–{BATTERY_RANGE_V[1]:g} V, current (cA) measured, "
        f"0–{BATTERY_MAX_A:g} A"
    )
    if not rec.battery:
        return Verdict("battery", FAIL, "no BATTERY_STATUS", requirement)
    gap = _longest_gap([b[0] for b in rec.battery], rec)
    volts = np.array([b[1] for b in rec.battery])
    amps = np.array([b[2] for b in rec.battery])
    problems = []
    if gap > HEALTH_MAX_GAP_S:
        problems.append(f"silent for {gap:.1f} s")
    lo, hi = BATTERY_RANGE_V
    if np.any((volts < lo) | (volts > hi)):
        problems.append(f"voltage {volts.min():.5g}..{volts.max():.5g} V")
    if np.any((amps < 0.0) | (amps > BATTERY_MAX_A)):
        problems.append(f"current {amps.min():.5g}..{amps.max():.5g} A (-0.01: not measured)")
    measured = (
        f"{len(volts)} reports, longest gap {gap:.2f} s, {volts.min():.2f}..{volts.max():.2f} V, "
        f"{amps.min():.2f}..{amps.max():.2f} A"
    )
    return Verdict(
        "battery", FAIL if problems else PASS, "; ".join(problems) or measured, requirement
    )


def _leak(rec: Recording) -> Verdict:
    requirement = (
        f"SYS_STATUS at least every {1 / HEALTH_MIN_HZ:g} s, MAV_SYS_STATUS_SENSOR_LEAK present "
        "and enabled in its extended bits, and healthy (dry) throughout the check"
    )
    if not rec.sys_status:
        return Verdict("leak", FAIL, "no SYS_STATUS", requirement)
    gap = _longest_gap([s[0] for s in rec.sys_status], rec)
    fitted = [
        bool(present & EXTENSION_USED) and bool(ext & LEAK) and bool(enabled & LEAK)
        for _, present, ext, enabled, _ in rec.sys_status
    ]
    wet = sum(1 for *_, health in rec.sys_status if not health & LEAK)
    if not all(fitted):
        measured = f"{fitted.count(False)} of {len(fitted)} SYS_STATUS report no leak detector"
    elif wet:
        measured = (
            f"a leak reported in {wet} of {len(fitted)} SYS_STATUS (a wet or miswired probe?)"
        )
    elif gap > HEALTH_MAX_GAP_S:
        measured = f"silent for {gap:.1f} s"
    else:
        return Verdict(
            "leak",
            PASS,
            f"{len(fitted)} reports, longest gap {gap:.2f} s, detector present, dry",
            requirement,
        )
    return Verdict("leak", FAIL, measured, requirement)


def _hull(rec: Recording) -> Verdict:
    requirement = (
        f"SCALED_PRESSURE (the hull's air) at least every {1 / HEALTH_MIN_HZ:g} s: press_abs "
        f"hPa in [{HULL_PRESSURE_RANGE_HPA[0]:g}, {HULL_PRESSURE_RANGE_HPA[1]:g}], "
        "temperature cdegC"
    )
    if not rec.hull:
        return Verdict("hull", FAIL, "no SCALED_PRESSURE", requirement)
    gap = _longest_gap([x[0] for x in rec.hull], rec)
    press = np.array([x[2] for x in rec.hull])
    temp = np.array([x[3] for x in rec.hull])
    problems = []
    if gap > HEALTH_MAX_GAP_S:
        problems.append(f"silent for {gap:.1f} s")
    lo, hi = HULL_PRESSURE_RANGE_HPA
    if not np.all(np.isfinite(press)) or np.any((press < lo) | (press > hi)):
        problems.append(f"press_abs {np.nanmin(press):.5g}..{np.nanmax(press):.5g} hPa")
    tlo, thi = HULL_TEMPERATURE_RANGE_CDEGC
    if np.any((temp < tlo) | (temp > thi)):
        problems.append(f"temperature {temp.min()}..{temp.max()} cdegC")
    measured = (
        f"{len(press)} reports, longest gap {gap:.2f} s, {press.min():.1f}..{press.max():.1f} hPa, "
        f"{temp.min() / 100:.1f}..{temp.max() / 100:.1f} °C"
    )
    return Verdict("hull", FAIL if problems else PASS, "; ".join(problems) or measured, requirement)
