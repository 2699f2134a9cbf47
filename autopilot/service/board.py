"""The link to the sensor/actuator board: board samples in, actuator commands out (docs/board.md).

Control follows sensor time. The board sends ATTITUDE and SCALED_PRESSURE2 stamped with its
``time_boot_ms``; when a pressure sample at or after the next control instant arrives, one
control sample runs, synchronously, in the link's receive callback, and its command goes back
as one SET_ACTUATOR_CONTROL_TARGET whose ``time_usec`` names the sample it answers. So the same
code runs against a real board in real time and against the lockstep SITL as fast as it goes.

:meth:`Board.send_thrust` is the only place in the service that commands the thrusters.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable

import numpy as np

from autopilot.core.control.thrusters import ThrustMap
from autopilot.core.vehicle.board_sample import BoardSample
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.links import Link
from autopilot.mavlink.peers import Message, Peer

log = logging.getLogger(__name__)

BOARD_DATA = frozenset({"SCALED_PRESSURE2", "ATTITUDE", "ESC_STATUS", "SIM_STATE"})
SAFE_STOP_REPEATS = 3
BOARD_RESTART_MS = 1000
"""Board time going back by more than this is a board restart, not a reordered datagram."""


class Board:
    """The vehicle link and what the board last said; see the module docstring."""

    def __init__(
        self,
        url: str,
        system_id: int,
        component_id: int,
        sample_time_s: float,
        thrust_map: ThrustMap,
        on_sample: Callable[[BoardSample], None],
        source_timeout_s: Callable[[], float],
    ) -> None:
        self.link = Link("vehicle", url, system_id, component_id, self._on_message)
        self.thrust_map = thrust_map
        self._on_sample = on_sample
        self._source_timeout_s = source_timeout_s
        self._h_ms = round(sample_time_s * 1000.0)
        self._next_sample_ms: int | None = None
        self._source: tuple[object, int, int] | None = None
        self._heard = -math.inf
        self.peer: Peer | None = None
        self.pressure_ms: int | None = None
        self.attitude_ms: int | None = None
        self.pitch_rad = 0.0
        self.pitch_rate_rad_s = 0.0
        self.rpm: tuple[float, float] = (math.nan, math.nan)
        """The ESCs' last reported speeds (ESC_STATUS), for the run log."""
        self.true_depth_m = math.nan
        self.true_pitch_rad = math.nan
        self.last_sample_wall = -math.inf
        """Wall time (monotonic) of the last control sample."""
        self.last_attitude_wall = -math.inf

    # ---- receive ----------------------------------------------------------------------
    def _from_board(self, peer: Peer, msg: Message) -> bool:
        """Sensor data is believed from one source: the first to send it, by address and ids.

        Another source takes over only once the board has been silent for the sensor timeout
        (a board restarted on a new port), so stray or forged frames on the link are ignored.
        """
        source = (peer.address, msg.get_srcSystem(), msg.get_srcComponent())
        now = time.monotonic()
        if source != self._source:
            if now - self._heard <= self._source_timeout_s():
                return False
            if self._source is not None:
                log.warning("board data now from %s (was %s)", source, self._source)
            self._source = source
        self._heard = now
        return True

    def _on_message(self, link: Link, peer: Peer, msg: Message) -> None:
        kind = msg.get_type()
        if kind not in BOARD_DATA or not self._from_board(peer, msg):
            return
        if kind == "SCALED_PRESSURE2":
            self.peer = peer
            self._on_pressure(int(msg.time_boot_ms), float(msg.press_abs))
        elif kind == "ATTITUDE":
            self.last_attitude_wall = time.monotonic()
            self.attitude_ms = int(msg.time_boot_ms)
            self.pitch_rad = float(msg.pitch)
            self.pitch_rate_rad_s = float(msg.pitchspeed)
        elif kind == "ESC_STATUS":
            self.rpm = (float(msg.rpm[0]), float(msg.rpm[1]))
        else:  # SIM_STATE: simulator truth, logged, never used for control
            self.true_depth_m = -float(msg.alt)
            self.true_pitch_rad = float(msg.pitch)

    def _on_pressure(self, t_ms: int, press_hpa: float) -> None:
        if self.pressure_ms is not None and t_ms + BOARD_RESTART_MS < self.pressure_ms:
            log.warning(
                "board time went back from %d to %d ms: board restarted", self.pressure_ms, t_ms
            )
            self._next_sample_ms = None
        self.pressure_ms = t_ms
        if self._next_sample_ms is not None and t_ms < self._next_sample_ms - self._h_ms // 2:
            return  # the board samples faster than the controller: wait for the next instant
        self._next_sample_ms = t_ms + self._h_ms
        self.last_sample_wall = time.monotonic()
        self._on_sample(
            BoardSample(
                t_ms=t_ms,
                press_hpa=press_hpa,
                attitude_ms=self.attitude_ms,
                pitch_rad=self.pitch_rad,
                pitch_rate_rad_s=self.pitch_rate_rad_s,
                true_depth_m=self.true_depth_m,
                true_pitch_rad=self.true_pitch_rad,
                esc_rpm=self.rpm,
            )
        )

    def missing(self, now_s: float, timeout_s: float) -> str:
        """What has stopped when control samples stop: the depth alone, or the whole board."""
        return "depth data" if now_s - self.last_attitude_wall <= timeout_s else "board data"

    # ---- send -------------------------------------------------------------------------
    def send_thrust(self, t_ms: int, thrust_n: tuple[float, float]) -> None:
        """SET_ACTUATOR_CONTROL_TARGET for the sample at board time ``t_ms``: eq. (3), scaled."""
        if self.peer is None:
            return
        rpm = self.thrust_map.rpm_pair(np.array(thrust_n))
        command = self.thrust_map.command(rpm)
        controls = [float(command[0]), float(command[1]), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        peer = self.peer
        msg = mavlink2.MAVLink_set_actuator_control_target_message(
            t_ms * 1000,
            0,
            peer.system_id if peer.system_id is not None else 0,
            peer.component_id if peer.component_id is not None else 0,
            controls,
        )
        self.link.send(msg, peer)

    def send(self, msg: Message) -> None:
        """A message to the board (the heartbeat tells a udpin board where the autopilot is)."""
        self.link.send(msg, self.peer)

    def safe_stop(self) -> None:
        """Thrusters off on the way out: the vehicle is positively buoyant and rises."""
        for _ in range(SAFE_STOP_REPEATS):
            self.send_thrust(self.pressure_ms or 0, (0.0, 0.0))
