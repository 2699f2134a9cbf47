"""What the board reports, gathered into the board samples the control sample runs on (pure).

The board sends its readings as separate messages, each stamped with its ``time_boot_ms``:
attitude, absolute pressure, the ESCs' speeds and, from the simulator, its truth.
:class:`BoardReadings` keeps the latest of each; a pressure reading at a control instant makes a
:class:`BoardSample` of everything known then. The service feeds it from the board link's
decoded messages (``autopilot/service/board.py``), the offline loop from the simulated sensors'
readings as the link carries them (``sitl/closed_loop.py``): one gathering, one sample, whoever
flies it.

Control follows the board's time: a pressure reading is a control instant when it comes at or
after the next one due, half a sample early allowed (jitter), and the next is then due one sample
time later. A board time that goes back by more than :data:`BOARD_RESTART_MS` is a board
restart: the next reading is an instant at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

BOARD_RESTART_MS = 1000
"""Board time going back by more than this is a board restart, not a reordered datagram."""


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


@dataclass(frozen=True)
class Restarted:
    """Board time went back from ``from_ms`` to ``to_ms``: the board restarted."""

    from_ms: int
    to_ms: int


class BoardReadings:
    """The latest of each reading, and the control instants; see the module docstring."""

    def __init__(self, sample_time_s: float) -> None:
        self._h_ms = round(sample_time_s * 1000.0)
        self._next_ms: int | None = None
        self.pressure_ms: int | None = None
        """Board time of the last pressure reading."""
        self.attitude_ms: int | None = None
        self.pitch_rad = 0.0
        self.pitch_rate_rad_s = 0.0
        self.esc_rpm: tuple[float, float] = (math.nan, math.nan)
        self.true_depth_m = math.nan
        self.true_pitch_rad = math.nan
        self.buoyancy_surplus_n = math.nan
        self.restarted: Restarted | None = None
        """Set by the reading that found the board restarted; the caller reports and clears it."""

    def attitude(self, t_ms: int, pitch_rad: float, pitch_rate_rad_s: float) -> None:
        self.attitude_ms = t_ms
        self.pitch_rad = pitch_rad
        self.pitch_rate_rad_s = pitch_rate_rad_s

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
        if last is not None and t_ms + BOARD_RESTART_MS < last:
            self.restarted = Restarted(last, t_ms)
            self._next_ms = None
        self.pressure_ms = t_ms
        if self._next_ms is not None and t_ms < self._next_ms - self._h_ms // 2:
            return None  # the board samples faster than the controller: wait for the next instant
        self._next_ms = t_ms + self._h_ms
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
        )
