"""The link to the sensor/actuator board: board samples in, actuator commands out (docs/board.md).

Control follows sensor time. The board sends ATTITUDE and SCALED_PRESSURE2 stamped with its
``time_boot_ms``; the readings are gathered by the core (:class:`~autopilot.core.vehicle.board.
BoardReadings`), and a pressure reading at a control instant is a board sample: it runs one
control sample, synchronously, in the link's receive callback (:meth:`Vehicle.sample`), and the
command that comes back goes to the board at once as one SET_ACTUATOR_CONTROL_TARGET whose
``time_usec`` names the sample it answers. A board sample's path is board link → vehicle → core
→ board link. So the same code runs against a real board in real time and against the
lockstep SITL as fast as it goes.

This module is the only place in the service that commands the thrusters; it encodes the
command the core computed (eq. (3) runs once, in the core).
"""

from __future__ import annotations

import logging
import math
import time

from autopilot.core.control.thrusters import STOP, ActuatorCommand, plane_controls
from autopilot.core.vehicle.board import BoardReadings
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.health import battery_report, leak_report
from autopilot.mavlink.links import Link
from autopilot.mavlink.peers import Message, Peer
from autopilot.service.vehicle import Vehicle

log = logging.getLogger(__name__)

BOARD_DATA = frozenset(
    {
        "SCALED_PRESSURE2",
        "ATTITUDE",
        "ESC_STATUS",
        "SIM_STATE",
        "BATTERY_STATUS",
        "SYS_STATUS",
        "SCALED_PRESSURE",
    }
)
DROP_WEIGHT = 7
"""controls[7]: the drop-weight, released above 0.5 (docs/board.md)."""
PROPELLER = 2
"""controls[2]: the propeller's set-point ÷ ``vertical_plane.propeller.max_setpoint``."""
STERNPLANES = 3
"""controls[3]: the sternplanes' angle ÷ :data:`STERNPLANE_FULL_SCALE_DEG`."""
SAFE_STOP_REPEATS = 3
CONTROLS = 8
"""SET_ACTUATOR_CONTROL_TARGET's controls: the front and rear thrusters are the first two."""


class Board:
    """The vehicle link and what the board last said; see the module docstring."""

    def __init__(
        self,
        url: str,
        system_id: int,
        component_id: int,
        vehicle: Vehicle,
        sample_time_s: float,
        max_setpoint: float = 0.0,
    ) -> None:
        self.link = Link("vehicle", url, system_id, component_id, self._on_message)
        self.vehicle = vehicle
        self.readings = BoardReadings(sample_time_s)
        self._source: tuple[object, int, int] | None = None
        self._heard = -math.inf
        self.peer: Peer | None = None
        self.last_attitude_wall = -math.inf
        self.max_setpoint = max_setpoint
        """The propeller's largest set-point (0: a vehicle without one)."""

    @property
    def last_sample_wall(self) -> float:
        """Wall time (monotonic) of the last control sample."""
        return self.vehicle.last_sample_wall

    # ---- receive ----------------------------------------------------------------------
    def _from_board(self, peer: Peer, msg: Message) -> bool:
        """Sensor data is believed from one source: the first to send it, by address and ids.

        Another source takes over only once the board has been silent for the sensor timeout
        (a board restarted on a new port), so stray or forged frames on the link are ignored.
        """
        source = (peer.address, msg.get_srcSystem(), msg.get_srcComponent())
        now = time.monotonic()
        if source != self._source:
            if now - self._heard <= self.vehicle.resolved.failsafe.sensor_timeout_s:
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
        readings = self.readings
        if kind == "SCALED_PRESSURE2":
            self.peer = peer
            sample = readings.pressure(int(msg.time_boot_ms), float(msg.press_abs))
            if readings.notes:
                self.vehicle.note(tuple(readings.notes))
                readings.notes.clear()
            if sample is not None:
                self.send_command(sample.t_ms, self.vehicle.sample(sample))
        elif kind == "ATTITUDE":
            self.last_attitude_wall = time.monotonic()
            readings.attitude(
                int(msg.time_boot_ms), float(msg.pitch), float(msg.pitchspeed), float(msg.roll)
            )
        elif kind == "ESC_STATUS":
            readings.esc(float(msg.rpm[0]), float(msg.rpm[1]))
        elif kind == "BATTERY_STATUS":
            readings.battery(*battery_report(msg))
        elif kind == "SYS_STATUS":
            readings.leak_detector(leak_report(msg))
        elif kind == "SCALED_PRESSURE":  # the hull's own barometer
            readings.hull(int(msg.temperature) / 100.0)
        else:  # SIM_STATE: simulator truth, logged, never used for control
            readings.truth(-float(msg.alt), float(msg.pitch))

    def missing(self, now_s: float, timeout_s: float) -> str:
        """What has stopped when control samples stop: the depth alone, or the whole board."""
        return "depth data" if now_s - self.last_attitude_wall <= timeout_s else "board data"

    # ---- send -------------------------------------------------------------------------
    def send_command(self, t_ms: int, command: ActuatorCommand | None) -> None:
        """SET_ACTUATOR_CONTROL_TARGET for the sample at board time ``t_ms``."""
        if command is None or self.peer is None:
            return
        controls = [0.0] * CONTROLS
        controls[0], controls[1] = command.controls
        controls[PROPELLER], controls[STERNPLANES] = plane_controls(command, self.max_setpoint)
        controls[DROP_WEIGHT] = 1.0 if command.drop_weight else 0.0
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
            self.send_command(self.readings.pressure_ms or 0, STOP)
