"""What the board reports, gathered into the board samples the control sample runs on (pure).

The board sends its readings as separate messages, each stamped with its ``time_boot_ms``:
attitude, absolute pressure, the ESCs' speeds and, from the simulator, its truth.
:class:`BoardReadings` keeps the latest of each; a pressure reading at a control instant makes a
:class:`BoardSample` of everything known then. The service feeds it from the board link's
decoded messages (``autopilot/service/board.py``), the offline loop from the simulated sensors'
readings as the link carries them (``sitl/closed_loop.py``): one gathering, one sample, whoever
flies it.

**Control instants on board time, at the controller's sample time h.** The instants lie on a
grid h apart from the first reading; each is the first pressure reading within half a board
period of it, so a board faster than 1/h is decimated to h (a 20 Hz board: one reading in two)
and never controlled at its own rate. A grid instant with no reading near it (readings lost, or
a board slower than 1/h) moves the grid to the next reading. The board's period is measured
(the median of its recent intervals) and carried in every sample: the control sample refuses to
fly on a board slower than the model allows (:data:`SLOW_BOARD_FACTOR`), and a rate that is no
whole multiple of 1/h is reported, since its instants then wander by up to half a board period.

**The board's clock is not trusted.** A reading a little older than the last one (a reordered or
repeated datagram: within :data:`REORDER_PERIODS` board periods) is dropped, counted and
reported. A reading further back than that, or more than :data:`CLOCK_JUMP_MS` ahead, is a
discontinuity: it is not controlled on, and the next reading decides what it was. Continuing
from it, the board's clock jumped or restarted (reported, the grid moved to the new time base);
continuing from the old time base, it was one bad stamp (reported, ignored). The vehicle's own
time (:attr:`BoardSample.time_ms`, what missions, holds and failsafe timers run on) advances by
the board's interval between instants, and by one sample time across a discontinuity, so a hold
never ends early on a jump nor stalls on a restart.
"""

from __future__ import annotations

import math
import statistics
from collections import deque
from dataclasses import dataclass

from autopilot.core.vehicle.events import Say, Severity

CLOCK_JUMP_MS = 1000
"""Board time this far ahead of the last reading (or :data:`JUMP_SAMPLES` sample times, if more)
is a discontinuity of the board's clock, not a late datagram (a board silent this long has also
tripped the sensor timeout of wall time)."""
JUMP_SAMPLES = 10
REORDER_PERIODS = 2.0
"""A reading at most this many board periods older than the last is a reordered or repeated
datagram; further back, the board's clock stepped back."""
PERIOD_WINDOW = 21
"""Intervals the board's period is the median of."""
SLOW_BOARD_FACTOR = 1.5
"""A board whose period exceeds this many sample times is slower than the model: each control
sample would span more than one step of the discrete model (5)."""
DROP_REPORTS = (1, 10, 100, 1000)
"""Dropped readings are reported at these counts, then every thousand."""
RATE_REPORT_CHANGE = 0.1
"""A measured board rate is reported again when it moves by this fraction."""
WHOLE_MULTIPLE_TOL = 0.05
"""How close h / period must be to a whole number for the instants to fall on readings."""


@dataclass(frozen=True)
class BoardSample:
    """What the board reported at one control instant, in its own time base."""

    t_ms: int
    """``time_boot_ms`` of the pressure reading (SCALED_PRESSURE2)."""
    press_hpa: float
    attitude_ms: int | None
    """``time_boot_ms`` of the latest ATTITUDE (None: none yet)."""
    pitch_rad: float
    pitch_rate_rad_s: float
    true_depth_m: float = math.nan
    """The simulator's truth (SIM_STATE), for the run log only; NaN on a real board."""
    true_pitch_rad: float = math.nan
    buoyancy_surplus_n: float = math.nan
    esc_rpm: tuple[float, float] = (math.nan, math.nan)
    """The ESCs' reported speeds (ESC_STATUS), for the run log only; NaN until one came."""
    time_ms: int | None = None
    """The vehicle's own time of this instant: monotonic across the board's clock jumps and
    restarts (None: the board's ``t_ms``, for a sample made by hand)."""
    period_ms: float = math.nan
    """The board's measured sampling period (NaN until measured)."""
    roll_rad: float = 0.0
    battery_v: float = math.nan
    """The battery's voltage (BATTERY_STATUS); NaN until reported."""
    battery_a: float = math.nan
    """Its current, positive discharging."""
    leak: bool | None = None
    """The leak detector: True wet, False dry, None none reported (SYS_STATUS)."""
    hull_temp_c: float = math.nan
    """The hull's internal temperature (SCALED_PRESSURE)."""
    health_ms: int | None = None
    """Board time of the last health report (battery, leak or hull); None: none yet."""

    @property
    def time_s(self) -> float:
        return (self.time_ms if self.time_ms is not None else self.t_ms) / 1000.0


class BoardReadings:
    """The latest of each reading, and the control instants; see the module docstring."""

    def __init__(self, sample_time_s: float) -> None:
        self._h_ms = round(sample_time_s * 1000.0)
        self._jump_ms = max(CLOCK_JUMP_MS, JUMP_SAMPLES * self._h_ms)
        self.pressure_ms: int | None = None
        """Board time of the last pressure reading accepted."""
        self._due_ms: int | None = None
        """The next control instant, in board time."""
        self._vehicle_ms: int | None = None
        self._last_instant_ms: int | None = None
        self._candidate: int | None = None
        """A reading that broke with the last one, waiting for the next to say what it was."""
        self._intervals: deque[int] = deque(maxlen=PERIOD_WINDOW)
        self._reported_hz: float | None = None
        self.attitude_ms: int | None = None
        self.pitch_rad = 0.0
        self.pitch_rate_rad_s = 0.0
        self.roll_rad = 0.0
        self.battery_v = math.nan
        self.battery_a = math.nan
        self.leak: bool | None = None
        self.hull_temp_c = math.nan
        self.health_ms: int | None = None
        self._attitude_candidate: int | None = None
        self.esc_rpm: tuple[float, float] = (math.nan, math.nan)
        self.true_depth_m = math.nan
        self.true_pitch_rad = math.nan
        self.buoyancy_surplus_n = math.nan
        self.dropped = 0
        """Pressure readings dropped: older than the last one (reordered or repeated)."""
        self.discontinuities = 0
        """Jumps, restarts and single bad stamps of the board's clock seen."""
        self.notes: list[Say] = []
        """What the caller must report (STATUSTEXT): rate, clock discontinuities. It clears it."""

    @property
    def period_ms(self) -> float:
        """The board's sampling period: the median of its recent intervals (NaN: not yet)."""
        return float(statistics.median(self._intervals)) if self._intervals else math.nan

    def attitude(
        self, t_ms: int, pitch_rad: float, pitch_rate_rad_s: float, roll_rad: float = 0.0
    ) -> None:
        """An attitude reading; its stamp must be in the pressure readings' time base, or be the
        second of a new one (a stamp far from it once is a bad stamp, kept out)."""
        base = self.pressure_ms if self.pressure_ms is not None else self.attitude_ms
        if base is not None and abs(t_ms - base) > self._jump_ms:
            candidate, self._attitude_candidate = self._attitude_candidate, t_ms
            if candidate is None or not 0 < t_ms - candidate <= self._jump_ms:
                return
        self._attitude_candidate = None
        self.attitude_ms = t_ms
        self.pitch_rad = pitch_rad
        self.pitch_rate_rad_s = pitch_rate_rad_s
        self.roll_rad = roll_rad

    def _health_now(self) -> None:
        stamps = [t for t in (self.pressure_ms, self.attitude_ms) if t is not None]
        self.health_ms = max(stamps) if stamps else 0

    def battery(self, voltage_v: float, current_a: float) -> None:
        """A battery report (BATTERY_STATUS): the pack's voltage and current."""
        self.battery_v, self.battery_a = voltage_v, current_a
        self._health_now()

    def leak_detector(self, wet: bool | None) -> None:
        """A leak detector report: wet, dry, or None for no detector working."""
        self.leak = wet
        self._health_now()

    def hull(self, temperature_c: float) -> None:
        """The hull's internal temperature (SCALED_PRESSURE)."""
        self.hull_temp_c = temperature_c
        self._health_now()

    def esc(self, front_rpm: float, rear_rpm: float) -> None:
        self.esc_rpm = (front_rpm, rear_rpm)

    def truth(self, depth_m: float, pitch_rad: float, buoyancy_surplus_n: float = math.nan) -> None:
        """The simulator's truth: logged beside the measurement, never controlled on."""
        self.true_depth_m = depth_m
        self.true_pitch_rad = pitch_rad
        self.buoyancy_surplus_n = buoyancy_surplus_n

    def pressure(self, t_ms: int, press_hpa: float) -> BoardSample | None:
        """A pressure reading: the board sample when it is a control instant, else None."""
        last = self.pressure_ms
        if last is None:
            return self._instant(t_ms, press_hpa, rebase=True)
        step = t_ms - last
        if step > self._jump_ms or step < -self._reorder_ms():
            return self._discontinuity(t_ms, press_hpa)
        if self._candidate is not None:
            self._note(Severity.WARNING, self._spike(self._offset_ms(self._candidate)))
            self._candidate = None
        if step <= 0:
            self.dropped += 1
            if self.dropped in DROP_REPORTS or self.dropped % DROP_REPORTS[-1] == 0:
                text = f"board sample {-step} ms older than the last: dropped ({self.dropped})"
                self._note(Severity.WARNING, text)
            return None
        self._intervals.append(step)
        self.pressure_ms = t_ms
        self._report_rate()
        due = self._due_ms if self._due_ms is not None else t_ms
        half_period = self.period_ms / 2.0
        if t_ms < due - half_period:
            return None  # the board samples faster than the controller: not an instant yet
        return self._instant(t_ms, press_hpa, rebase=t_ms >= due + self._h_ms)

    def _offset_ms(self, t_ms: int) -> int:
        """How far a reading's stamp is from where the next reading was due, ms."""
        period = self.period_ms
        expected = (self.pressure_ms or 0) + (period if math.isfinite(period) else self._h_ms)
        return round(t_ms - expected)

    def _reorder_ms(self) -> float:
        period = self.period_ms
        return REORDER_PERIODS * (period if math.isfinite(period) else self._h_ms)

    def _discontinuity(self, t_ms: int, press_hpa: float) -> BoardSample | None:
        candidate = self._candidate
        self._candidate = t_ms
        if candidate is None or not 0 < t_ms - candidate <= self._jump_ms:
            return None  # wait for the next reading to say what this one was
        # The readings go on from the new time base: the clock jumped or the board restarted.
        jump_s = self._offset_ms(candidate) / 1000.0
        self._candidate = None
        self.discontinuities += 1
        if jump_s < 0:
            what = f"board clock went back {-jump_s:.1f} s"
            if t_ms < 10 * CLOCK_JUMP_MS:
                what += " (board restarted)"
        else:
            what = f"board clock jumped {jump_s:+.1f} s"
        self._note(Severity.WARNING, f"{what}: timing continues on the vehicle's own clock")
        self._intervals.append(t_ms - candidate)
        if self._vehicle_ms is not None:  # the reading that broke with the old base took time too
            self._vehicle_ms += t_ms - candidate
        self._last_instant_ms = None
        return self._instant(t_ms, press_hpa, rebase=True)

    def _spike(self, off_ms: int) -> str:
        self.discontinuities += 1
        return f"one board sample stamped {off_ms / 1000.0:+.1f} s off: ignored"

    def _instant(self, t_ms: int, press_hpa: float, rebase: bool) -> BoardSample:
        h = self._h_ms
        if self._vehicle_ms is None:
            self._vehicle_ms = t_ms
        elif self._last_instant_ms is None:
            self._vehicle_ms += h  # across a discontinuity: the one sample before its first reading
        else:
            self._vehicle_ms += t_ms - self._last_instant_ms
        self._last_instant_ms = t_ms
        self.pressure_ms = t_ms
        self._due_ms = (t_ms if rebase or self._due_ms is None else self._due_ms) + h
        return BoardSample(
            t_ms=t_ms,
            press_hpa=press_hpa,
            attitude_ms=self.attitude_ms,
            pitch_rad=self.pitch_rad,
            pitch_rate_rad_s=self.pitch_rate_rad_s,
            true_depth_m=self.true_depth_m,
            true_pitch_rad=self.true_pitch_rad,
            buoyancy_surplus_n=self.buoyancy_surplus_n,
            esc_rpm=self.esc_rpm,
            time_ms=self._vehicle_ms,
            period_ms=self.period_ms,
            roll_rad=self.roll_rad,
            battery_v=self.battery_v,
            battery_a=self.battery_a,
            leak=self.leak,
            hull_temp_c=self.hull_temp_c,
            health_ms=self.health_ms,
        )

    def _report_rate(self) -> None:
        if len(self._intervals) < PERIOD_WINDOW // 2:
            return
        period = self.period_ms
        hz = 1000.0 / period
        known = self._reported_hz
        if known is not None and abs(hz - known) <= RATE_REPORT_CHANGE * known:
            return
        self._reported_hz = hz
        ratio = self._h_ms / period
        if ratio < 1.0 / SLOW_BOARD_FACTOR:
            text = f"board at {hz:.1f} Hz: slower than the {1000.0 / self._h_ms:g} Hz control rate"
            self._note(Severity.CRITICAL, text)
        elif abs(ratio - round(ratio)) > WHOLE_MULTIPLE_TOL * ratio:
            text = (
                f"board at {hz:.1f} Hz, no whole multiple of the {1000.0 / self._h_ms:g} Hz "
                f"control rate: instants vary by up to {period / 2.0:.0f} ms"
            )
            self._note(Severity.WARNING, text)
        elif round(ratio) > 1:
            text = f"board at {hz:.1f} Hz: one sample in {round(ratio)} controlled"
            self._note(Severity.INFO, text)
        else:
            self._note(Severity.INFO, f"board at {hz:.1f} Hz")

    def _note(self, severity: Severity, text: str) -> None:
        self.notes.append(Say(severity, text))


def slow_board(sample: BoardSample, sample_time_s: float) -> str | None:
    """Why the board is too slow to control on, or None (the control sample's sensor check)."""
    period_s = sample.period_ms / 1000.0
    if math.isfinite(period_s) and period_s > SLOW_BOARD_FACTOR * sample_time_s:
        return (
            f"board samples every {period_s:.2f} s, slower than the {sample_time_s:.2f} s "
            "the controller is designed on"
        )
    return None
