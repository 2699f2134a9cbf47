"""Before a dive (pure): the pre-arm checks, and the pre-dive thruster check.

**Pre-arm.** Arming is refused, the reason said as ``PreArm: …`` as ArduPilot's ground stations
show it, while any of these holds (a forced arm, MAVLink's 21196, passes all but the first two):
the surface pressure is not known or there is no depth data; a failsafe is latched; the vehicle is
deeper than FS_SURF_DEPTH (not at the surface); the battery is below BATT_LOW_VOLT or unreported;
a leak is reported or no leak detector reports (with FS_LEAK_ENABLE on); the hull is hotter than
FS_TEMP_MAX; a thruster has failed, or the thruster check has not passed and FS_ESC_CHECK asks for
it; the thruster check is running. A mission whose holds alone take longer than FS_DIVE_TIME is
refused at its start.

**The thruster check** (MAV_CMD_DO_MOTOR_TEST), the Delphin2's own before every mission: at the
surface and disarmed, each thruster in turn is commanded :data:`CHECK_RPM` forward, then in
reverse, :data:`CHECK_STEP_S` each, the other stopped; over the last :data:`JUDGED_S` of each
step the speed it reports, in the commanded direction, must exceed :data:`CHECK_FOLLOW_RPM`. The
result is announced; a passed check clears a thruster failure, a failed one marks the thruster
failed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from autopilot.config.failsafe import FailsafeParams
from autopilot.core.vehicle.events import Say, Severity
from autopilot.core.vehicle.failsafe import Fault, enabled
from autopilot.core.vehicle.flight import Flight
from autopilot.core.vehicle.supervisor import THRUSTER_NAMES, Watches

CHECK_RPM = 600.0
"""Delphin2 software: each thruster at ±600 rpm before a mission."""
CHECK_STEP_S = 3.0
"""Delphin2 software: for 3 s each way."""
CHECK_FOLLOW_RPM = 100.0
"""Delphin2 software: more than 100 rpm must come back."""
JUDGED_S = 1.0
"""The end of each step, once the thruster has spun up, is what is judged."""
STEPS = ((0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0))
"""(thruster, direction) of each step, in order."""


@dataclass(frozen=True)
class ThrusterCheck:
    """A thruster check under way (or finished, with its result)."""

    started_s: float | None = None
    """When it started (None: asked for, not started yet)."""
    followed: tuple[tuple[float, ...], ...] = ((), (), (), ())
    """Per step, the speeds reported (in the commanded direction) over its judged part."""
    result: bool | None = None
    """None while running; True passed, False failed."""

    def step(self, t_s: float) -> int | None:
        """The step under way at ``t_s`` (None: the check is over)."""
        if self.started_s is None:
            return 0
        index = int((t_s - self.started_s) // CHECK_STEP_S)
        return index if index < len(STEPS) else None


def check_rpm(check: ThrusterCheck, t_s: float) -> tuple[float, float]:
    """The speed each thruster is commanded now."""
    index = check.step(t_s)
    if index is None:
        return (0.0, 0.0)
    thruster, direction = STEPS[index]
    rpm = [0.0, 0.0]
    rpm[thruster] = direction * CHECK_RPM
    return (rpm[0], rpm[1])


def advance(
    check: ThrusterCheck, t_s: float, measured_rpm: tuple[float, float], watches: Watches
) -> tuple[ThrusterCheck, Watches, tuple[Say, ...]]:
    """One sample of the check: what the ESCs report judged; the result at the end."""
    started = check.started_s if check.started_s is not None else t_s
    check = replace(check, started_s=started)
    index = check.step(t_s)
    if index is None:
        return _finish(check, watches)
    thruster, direction = STEPS[index]
    into_step = t_s - started - index * CHECK_STEP_S
    if into_step >= CHECK_STEP_S - JUDGED_S:
        along = direction * measured_rpm[thruster]
        kept = list(check.followed)
        kept[index] = (*kept[index], along if math.isfinite(along) else 0.0)
        check = replace(check, followed=tuple(kept))
    return check, watches, ()


def _finish(
    check: ThrusterCheck, watches: Watches
) -> tuple[ThrusterCheck, Watches, tuple[Say, ...]]:
    worst = [min(values) if values else 0.0 for values in check.followed]
    failed = set(watches.failed)
    words = []
    for thruster, name in enumerate(THRUSTER_NAMES):
        steps = [i for i, (t, _) in enumerate(STEPS) if t == thruster]
        ok = all(worst[i] > CHECK_FOLLOW_RPM for i in steps)
        if ok:
            failed.discard(thruster)
        else:
            failed.add(thruster)
        speeds = "/".join(f"{worst[i]:.0f}" for i in steps)
        words.append(f"{name} {'ok' if ok else 'FAILED'} ({speeds} of {CHECK_RPM:.0f} rpm)")
    passed = not failed
    text = f"thruster check {'passed' if passed else 'failed'}: " + ", ".join(words)
    said = Say(Severity.NOTICE if passed else Severity.CRITICAL, text)
    watches = replace(watches, failed=frozenset(failed), not_following_since_s=(None, None))
    return replace(check, result=passed), watches, (said,)


def refusal_to_check(flight: Flight, depth_m: float, fs: FailsafeParams) -> str | None:
    """Why the thruster check cannot start now, or None."""
    if flight.armed:
        return "thruster check refused: disarm first"
    if not math.isfinite(depth_m) or depth_m > fs.surface_depth_m:
        return f"thruster check refused: not at the surface ({depth_m:.2f} m)"
    return None


def problems(
    fs: FailsafeParams,
    flight: Flight,
    watches: Watches,
    depth_m: float,
    check: ThrusterCheck | None,
    latched: bool = True,
) -> tuple[str, ...]:
    """Why arming would be refused now, beyond calibration and data (see the module docstring);
    ``latched`` False leaves out the latched failsafes (arming says those its own way)."""
    found = []
    battery_v = watches.battery_v
    if latched and flight.failsafes.latched:
        reasons = "; ".join(f"{f.value} ({why})" for f, why in flight.failsafes.latched)
        found.append(f"failsafe latched: {reasons}")
    if not math.isfinite(depth_m) or depth_m > fs.surface_depth_m:
        found.append(f"not at the surface: {depth_m:.2f} m, FS_SURF_DEPTH {fs.surface_depth_m:g} m")
    if fs.battery_low_v > 0.0 and enabled(Fault.BATTERY, fs):
        if not math.isfinite(battery_v):
            found.append("no battery report from the board")
        elif battery_v < fs.battery_low_v:
            found.append(f"battery {battery_v:.2f} V below BATT_LOW_VOLT {fs.battery_low_v:g} V")
    if enabled(Fault.LEAK, fs):
        if watches.leak is None:
            found.append("no leak detector reports (FS_LEAK_ENABLE is on)")
        elif watches.leak:
            found.append("leak detected")
    hull = watches.hull_temp_c
    if enabled(Fault.TEMPERATURE, fs) and math.isfinite(hull) and hull > fs.temperature_max_c:
        found.append(f"hull {hull:.1f} degC above FS_TEMP_MAX {fs.temperature_max_c:g} degC")
    if watches.failed:
        names = ", ".join(THRUSTER_NAMES[i] for i in sorted(watches.failed))
        found.append(f"{names} thruster failed: run the thruster check")
    if check is not None and check.result is None:
        found.append("thruster check running")
    elif fs.thruster_check_required and (check is None or not check.result):
        found.append("thruster check not passed (FS_ESC_CHECK)")
    return tuple(found)


def mission_too_long(flight: Flight, first_index: int, fs: FailsafeParams) -> str | None:
    """Why a mission cannot start from ``first_index``: its holds take longer than a dive."""
    holds = sum(sp.hold_s for sp in flight.plan[first_index:])
    if 0.0 < fs.dive_time_max_s < holds:
        return (
            f"mission start refused: its holds take {holds:.0f} s, beyond FS_DIVE_TIME "
            f"{fs.dive_time_max_s:g} s"
        )
    return None
