"""The dive supervisor's checks of each sample (pure): the board's health, the thrusters, the
operating envelope, the estimate, and the depth glitches.

Each check returns, per fault, the reason it is present now or None (absent); the control sample
records them all (:func:`autopilot.core.vehicle.flight.fault`), so each latches when it first
appears and acts by its parameter (:func:`autopilot.core.vehicle.failsafe.action_for`). The
timers run on the vehicle's own time. Thresholds and their sources: docs/safety.md.

* **health** (docs/board.md): a leak reported; the battery's filtered voltage below
  BATT_LOW_VOLT or BATT_CRT_VOLT for BATT_LOW_TIMER; the hull hotter than FS_TEMP_MAX; the
  health reports, once seen, older than FS_HEALTH_TOUT;
* **thrusters**: commanded above FS_ESC_RPM, a thruster whose measured speed, in the commanded
  direction, stays below FS_ESC_RATIO of the command for FS_ESC_TOUT (stalled, disconnected,
  reversed) has failed; it is stopped for the rest of the dive;
* **envelope**: |pitch|, |roll| or the estimated vertical rate beyond FS_PITCH_MAX, FS_ROLL_MAX,
  FS_VRATE_MAX for FS_ENV_TOUT; a dive longer than FS_DIVE_TIME; a set-point not reached within
  FS_ITEM_TOUT of becoming current;
* **estimator**: the depth measured more than FS_EST_ERR from the estimate's prediction for
  FS_EST_TOUT: the estimate no longer follows the vehicle;
* **glitches**: a depth more than FS_GLITCH_M from the last accepted one within one sample, beyond
  anything the vehicle can do, is not controlled on (the prediction stands in for it), counted
  and reported (:func:`glitch_report`); FS_GLITCH_MAX of them in a row are the sensor failsafe.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from autopilot.config.failsafe import FailsafeParams
from autopilot.core.vehicle.board import BoardSample
from autopilot.core.vehicle.failsafe import Fault, enabled
from autopilot.core.vehicle.flight import Flight
from autopilot.core.vehicle.modes import Mode

BATTERY_FILTER_S = 2.0
"""Time constant of the low-pass filter on the battery voltage: a thrust surge sags a pack for a
moment; a pack going flat stays low."""
THRUSTER_NAMES = ("front", "rear")

Findings = tuple[tuple[Fault, str | None], ...]


@dataclass(frozen=True)
class Watches:
    """What the checks carry from one sample to the next."""

    battery_v: float = math.nan
    """The filtered battery voltage."""
    battery_t_s: float | None = None
    low_since_s: float | None = None
    critical_since_s: float | None = None
    health_seen: bool = False
    leak: bool | None = None
    """The leak detector's last report."""
    hull_temp_c: float = math.nan
    not_following_since_s: tuple[float | None, float | None] = (None, None)
    failed: frozenset[int] = frozenset()
    """Thrusters that failed: stopped until a thruster check passes."""
    esc_seen: bool = False
    """The ESCs have reported a speed: from then on a thruster without one is disconnected (a
    board that never reports them cannot be judged, and pre-arm says so)."""
    envelope_since_s: float | None = None
    armed_at_s: float | None = None
    """When the dive began (the first sample armed)."""
    item: tuple[int, float, bool] | None = None
    """(index of the current item, when it became current, whether it has been reached)."""
    diverged_since_s: float | None = None
    last_good_depth_m: float | None = None
    glitches: int = 0
    """Glitches in a row."""
    glitch_total: int = 0


def _timer(since: float | None, present: bool, t_s: float) -> float | None:
    if not present:
        return None
    return t_s if since is None else since


def health(fs: FailsafeParams, w: Watches, bs: BoardSample, t_s: float) -> tuple[Watches, Findings]:
    """The board's health: leak, battery, hull temperature, the reports themselves."""
    found: list[tuple[Fault, str | None]] = []
    seen = w.health_seen or bs.health_ms is not None
    stale = None
    if seen:
        age_s = (bs.t_ms - bs.health_ms) / 1000.0 if bs.health_ms is not None else math.inf
        if age_s > fs.health_timeout_s:
            stale = f"no battery, leak or hull report for {age_s:.1f} s"
    found.append((Fault.HEALTH, stale))
    if enabled(Fault.LEAK, fs):
        found.append((Fault.LEAK, "leak detected" if bs.leak else None))
    if enabled(Fault.TEMPERATURE, fs):
        hot = math.isfinite(bs.hull_temp_c) and bs.hull_temp_c > fs.temperature_max_c
        hull = f"hull {bs.hull_temp_c:.1f} degC above FS_TEMP_MAX {fs.temperature_max_c:g} degC"
        found.append((Fault.TEMPERATURE, hull if hot else None))
    filtered, battery_t = w.battery_v, w.battery_t_s
    if math.isfinite(bs.battery_v):
        if not math.isfinite(filtered) or battery_t is None:
            filtered = bs.battery_v
        else:
            share = 1.0 - math.exp(-max(t_s - battery_t, 0.0) / BATTERY_FILTER_S)
            filtered += share * (bs.battery_v - filtered)
        battery_t = t_s
    low = math.isfinite(filtered) and filtered < fs.battery_low_v
    critical = math.isfinite(filtered) and filtered < fs.battery_critical_v
    low_since = _timer(w.low_since_s, low, t_s)
    critical_since = _timer(w.critical_since_s, critical, t_s)
    for fault, since, level, name in (
        (Fault.BATTERY, low_since, fs.battery_low_v, "BATT_LOW_VOLT"),
        (Fault.BATTERY_CRITICAL, critical_since, fs.battery_critical_v, "BATT_CRT_VOLT"),
    ):
        if not enabled(fault, fs):
            continue
        held = since is not None and t_s - since >= fs.battery_timer_s
        reason = f"battery {filtered:.2f} V below {name} {level:g} V" if held else None
        found.append((fault, reason))
    watches = replace(
        w,
        battery_v=filtered,
        battery_t_s=battery_t,
        low_since_s=low_since,
        critical_since_s=critical_since,
        health_seen=seen,
        leak=bs.leak if bs.health_ms is not None else w.leak,
        hull_temp_c=bs.hull_temp_c if math.isfinite(bs.hull_temp_c) else w.hull_temp_c,
    )
    return watches, tuple(found)


def thrusters(
    fs: FailsafeParams,
    w: Watches,
    commanded_rpm: tuple[float, float],
    measured_rpm: tuple[float, float],
    t_s: float,
) -> tuple[Watches, Findings]:
    """Each thruster against the speed it was commanded at the last sample."""
    if not enabled(Fault.THRUSTER, fs):
        return w, ()
    seen = w.esc_seen or any(math.isfinite(m) for m in measured_rpm)
    since: list[float | None] = list(w.not_following_since_s)
    failed = set(w.failed)
    reasons = []
    for i in range(2):
        command, measured = commanded_rpm[i], measured_rpm[i]
        judged = seen and abs(command) >= fs.thruster_rpm_min and i not in failed
        along = math.copysign(1.0, command) * measured if math.isfinite(measured) else math.nan
        lagging = judged and not (along >= fs.thruster_follow * abs(command))
        since[i] = _timer(since[i], lagging, t_s)
        started = since[i]
        if started is not None and t_s - started >= fs.thruster_timeout_s:
            failed.add(i)
            how = _failure(measured, along, fs.thruster_follow * abs(command))
            reasons.append(
                f"{THRUSTER_NAMES[i]} thruster {how}: {measured:.0f} rpm against {command:.0f}"
            )
    found = ((Fault.THRUSTER, "; ".join(reasons) if reasons else None),) if reasons else ()
    if not reasons and failed:  # a failed thruster stays so: its fault stays present
        names = ", ".join(THRUSTER_NAMES[i] for i in sorted(failed))
        found = ((Fault.THRUSTER, f"{names} thruster failed"),)
    watches = replace(w, not_following_since_s=(since[0], since[1]), failed=frozenset(failed))
    return watches, found


def _failure(measured: float, along: float, following: float) -> str:
    """How a thruster fails to follow: no speed reported, turning the wrong way, or stalled."""
    if not math.isfinite(measured):
        return "no speed reported"
    return "reversed" if along < -following else "stalled"


def envelope(
    fs: FailsafeParams,
    w: Watches,
    flight: Flight,
    bs: BoardSample,
    heave_m_s: float,
    t_s: float,
) -> tuple[Watches, Findings]:
    """Attitude and vertical rate beyond their limits, the dive too long, an item not reached."""
    pitch_deg = math.degrees(abs(bs.pitch_rad))
    roll_deg = math.degrees(abs(bs.roll_rad))
    vrate = abs(heave_m_s)
    beyond = None
    if pitch_deg > fs.pitch_max_deg:
        beyond = f"pitch {pitch_deg:.0f} deg beyond FS_PITCH_MAX {fs.pitch_max_deg:g} deg"
    elif roll_deg > fs.roll_max_deg:
        beyond = f"roll {roll_deg:.0f} deg beyond FS_ROLL_MAX {fs.roll_max_deg:g} deg"
    elif fs.vertical_rate_max_m_s > 0.0 and vrate > fs.vertical_rate_max_m_s:
        beyond = f"vertical rate {vrate:.2f} m/s beyond FS_VRATE_MAX {fs.vertical_rate_max_m_s:g}"
    since = _timer(w.envelope_since_s, beyond is not None, t_s)
    reason = beyond if since is not None and t_s - since >= fs.envelope_timeout_s else None
    armed_at = (w.armed_at_s if w.armed_at_s is not None else t_s) if flight.armed else None
    if armed_at is not None and 0.0 < fs.dive_time_max_s < t_s - armed_at:
        reason = reason or (
            f"dive of {t_s - armed_at:.0f} s beyond FS_DIVE_TIME {fs.dive_time_max_s:g} s"
        )
    item = _current_item(w.item, flight, t_s)
    if item is not None and not item[2] and 0.0 < fs.item_timeout_s < t_s - item[1]:
        seq = flight.plan[item[0]].seq
        reason = reason or f"item {seq} not reached within FS_ITEM_TOUT {fs.item_timeout_s:g} s"
    watches = replace(w, envelope_since_s=since, armed_at_s=armed_at, item=item)
    return watches, ((Fault.ENVELOPE, reason),)


def _current_item(
    item: tuple[int, float, bool] | None, flight: Flight, t_s: float
) -> tuple[int, float, bool] | None:
    """(index, since when, reached) of the mission item AUTO is flying; None outside one."""
    progress = flight.progress
    flying = flight.armed and flight.mode is Mode.AUTO and flight.running
    if not flying or progress.complete or progress.index >= len(flight.plan):
        return None
    inside = progress.inside_since_s is not None or progress.stepping_since_s is not None
    if item is None or item[0] != progress.index:
        return (progress.index, t_s, inside)
    return (item[0], item[1], item[2] or inside)


def estimate(
    fs: FailsafeParams, w: Watches, innovation_m: float, t_s: float
) -> tuple[Watches, Findings]:
    """The estimate following the vehicle: the depth innovation within FS_EST_ERR."""
    off = math.isfinite(innovation_m) and abs(innovation_m) > fs.estimator_error_m
    since = _timer(w.diverged_since_s, off, t_s)
    reason = None
    if since is not None and t_s - since >= fs.estimator_timeout_s:
        reason = f"depth {innovation_m:+.2f} m off the estimate for {t_s - since:.1f} s"
    return replace(w, diverged_since_s=since), ((Fault.ESTIMATOR, reason),)


def glitch(fs: FailsafeParams, w: Watches, depth_m: float) -> tuple[Watches, bool, str | None]:
    """Whether ``depth_m`` is a glitch (a jump no vehicle makes in one sample), and the sensor
    failsafe's reason once they come :attr:`FailsafeParams.glitch_max` in a row."""
    last = w.last_good_depth_m
    if last is None or abs(depth_m - last) <= fs.glitch_m:
        return replace(w, last_good_depth_m=depth_m, glitches=0), False, None
    run = w.glitches + 1
    watches = replace(w, glitches=run, glitch_total=w.glitch_total + 1)
    if run >= fs.glitch_max:
        reason = f"depth jumped beyond {fs.glitch_m:g} m in a sample {run} times in a row"
        return watches, True, reason
    return watches, True, None


def glitch_report(before: Watches, after: Watches, depth_m: float) -> str | None:
    """What to tell the operator of a depth just rejected as a glitch (:func:`glitch`), or None.

    The first, the second, the fourth, the eighth … (each power of two of the count), so that a
    sensor that glitches now and then is reported each time at first, and one that glitches on
    and on is still reported without a text every sample."""
    total = after.glitch_total
    if total == before.glitch_total or total & (total - 1):
        return None
    last = before.last_good_depth_m
    return f"depth glitch rejected: {depth_m:.2f} m after {last:.2f} m ({total} so far)"


def restarted(w: Watches) -> Watches:
    """After bad data the estimate starts again: glitches are judged from the next depth."""
    return replace(w, last_good_depth_m=None, glitches=0, diverged_since_s=None)


def disarmed(w: Watches) -> Watches:
    """What ends with a dive: its clock, the item timer."""
    return replace(w, armed_at_s=None, item=None)
