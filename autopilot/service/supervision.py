"""Wall-clock supervision: a silent board, a lost ground station, a stalled loop.

The control path runs on board samples; this part runs on a 10 Hz wall-clock tick and hands
what it finds to the vehicle, whose pure core decides (:mod:`autopilot.core.vehicle.watch`):

* no board sample for FS_SENS_TOUT once controlling: the SENSOR failsafe, and the safe thrust
  sent at each tick in place of the samples that do not come (this tick is then the control
  path, so it pings the watchdog);
* no ground-station heartbeat for FS_GCS_TOUT while armed: the GCS failsafe;
* the run log or the tlog stopped (disk full, directory gone and not re-made): the LOGGING
  failsafe (FS_LOG_ENABLE);
* a tick that comes more than :data:`STALL_REPORT_S` late means the event loop itself was
  blocked (nothing on it may block: disk work runs in threads): reported, and longer than
  FS_SENS_TOUT the STALL failsafe. Such a tick does not judge the board, whose samples are
  still queued in the socket.

The systemd watchdog is pinged only from the control path (:meth:`Vehicle.controlled`), so a
stalled loop stops the pings (autopilot/service/sdnotify.py).
"""

from __future__ import annotations

import asyncio
import time

from autopilot.service.board import Board
from autopilot.service.ground import GroundStations
from autopilot.service.logs import FlightLogs
from autopilot.service.parts import Part, Task
from autopilot.service.vehicle import Vehicle

WATCH_PERIOD_S = 0.1
STALL_REPORT_S = 0.25
"""A tick this much later than due is reported as a stall of the event loop."""


class Supervision(Part):
    """See the module docstring."""

    def __init__(
        self, vehicle: Vehicle, board: Board, ground: GroundStations, logs: FlightLogs
    ) -> None:
        self.vehicle = vehicle
        self.board = board
        self.ground = ground
        self.logs = logs
        self.stalls = 0
        """Stalls of the event loop seen since start."""

    def check(self, now_s: float, since_last_tick_s: float) -> None:
        """One tick's checks at ``now_s`` (monotonic), ``since_last_tick_s`` after the last."""
        vehicle = self.vehicle
        if since_last_tick_s > WATCH_PERIOD_S + STALL_REPORT_S:
            self.stalls += 1
            vehicle.stalled(since_last_tick_s - WATCH_PERIOD_S)
            return
        if vehicle.controlling:
            silent_s = now_s - vehicle.last_sample_wall
            timeout_s = vehicle.resolved.failsafe.sensor_timeout_s
            if silent_s > timeout_s:
                command = vehicle.board_silent(silent_s, self.board.missing(now_s, timeout_s))
                self.board.send_command(vehicle.state.t_ms or 0, command)
        vehicle.idle()
        vehicle.ground_station(self.ground.quiet_s())
        if self.logs.log_dir is not None:
            vehicle.logging(self.logs.problem)

    def tasks(self) -> list[Task]:
        return [self._run()]

    async def _run(self) -> None:
        last = time.monotonic()
        while True:
            await asyncio.sleep(WATCH_PERIOD_S)
            now = time.monotonic()
            self.check(now, now - last)
            last = now
