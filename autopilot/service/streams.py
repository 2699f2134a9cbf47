"""Telemetry streams to ground stations, on wall-clock timers, from one snapshot of the vehicle.

HEARTBEAT (also to the board, which learns from it where the autopilot is) at 1 Hz, ATTITUDE
at ``service.attitude_hz``, GLOBAL_POSITION_INT and VFR_HUD at ``service.position_hz``,
SYS_STATUS and MISSION_CURRENT at 1 Hz; and any of them on MAV_CMD_REQUEST_MESSAGE. The
messages are the pure builders of :mod:`autopilot.service.telemetry`.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable

from autopilot import __version__
from autopilot.config import VehicleConfig
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.peers import Message
from autopilot.service import telemetry
from autopilot.service.board import Board
from autopilot.service.ground import GroundStations
from autopilot.service.logs import FlightLogs
from autopilot.service.missions import Missions
from autopilot.service.parts import Part, Task
from autopilot.service.sdnotify import Notifier
from autopilot.service.telemetry import Snapshot
from autopilot.service.vehicle import Vehicle

log = logging.getLogger(__name__)

_MAJOR, _MINOR, _PATCH = (int(x) for x in __version__.split(".")[:3])
SOFTWARE_VERSION = (_MAJOR, _MINOR, _PATCH)


class Streams(Part):
    """See the module docstring."""

    def __init__(
        self,
        config: VehicleConfig,
        vehicle: Vehicle,
        board: Board,
        ground: GroundStations,
        missions: Missions,
        logs: FlightLogs,
        notifier: Notifier,
    ) -> None:
        self.config = config
        self.vehicle = vehicle
        self.board = board
        self.ground = ground
        self.missions = missions
        self.logs = logs
        self.notifier = notifier
        self.boot = time.monotonic()

    def time_boot_ms(self) -> int:
        return int((time.monotonic() - self.boot) * 1000.0) & 0xFFFFFFFF

    def snapshot(self) -> Snapshot:
        vehicle = self.vehicle
        flight, st = vehicle.flight, vehicle.state
        if flight.failsafes.severe:
            status = mavlink2.MAV_STATE_EMERGENCY
        elif flight.failsafes.active is not None:
            status = mavlink2.MAV_STATE_CRITICAL
        elif flight.armed:
            status = mavlink2.MAV_STATE_ACTIVE
        elif st.surface.hpa is None or st.ctrl is None:
            status = mavlink2.MAV_STATE_BOOT
        else:
            status = mavlink2.MAV_STATE_STANDBY
        # Sensor-derived telemetry carries the board's time: when the data was measured.
        stamp = st.t_ms if st.t_ms is not None else self.time_boot_ms()
        return Snapshot(
            time_boot_ms=stamp,
            armed=flight.armed,
            mode=flight.mode,
            system_status=status,
            depth_m=telemetry.finite_or(st.depth_m, 0.0),
            heave_m_s=telemetry.finite_or(st.heave_m_s, 0.0),
            pitch_rad=st.pitch_rad,
            pitch_rate_rad_s=st.pitch_rate_rad_s,
            thrust_n=st.u_n,
            max_thrust_n=max(self.config.limits.u_max_n),
            sensors_healthy=vehicle.sensors_healthy,
            surge_m_s=telemetry.finite_or(st.surge_m_s, 0.0),
            propeller_share=(
                st.propeller_setpoint / plane.propeller.max_setpoint
                if (plane := self.config.vertical_plane) is not None and vehicle.context.plane
                else None
            ),
            logging_ok=self.logs.problem is None,
            prearm_ok=flight.armed or not vehicle.prearm(),
        )

    def requested(self, msg_id: int, param2: float = 0.0) -> list[Message]:
        """What MAV_CMD_REQUEST_MESSAGE asks for (empty if it is not one of ours); param2
        selects AVAILABLE_MODES's mode (0: every one)."""
        if msg_id == mavlink2.MAVLINK_MSG_ID_AVAILABLE_MODES:
            index = int(param2) if 0.0 <= param2 <= 255.0 else 255  # NaN: none
            return list(telemetry.available_modes(index))
        builders: dict[int, Callable[[], Message]] = {
            mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION: lambda: telemetry.autopilot_version(
                self.config.service.system_id, SOFTWARE_VERSION
            ),
            mavlink2.MAVLINK_MSG_ID_HEARTBEAT: lambda: telemetry.heartbeat(self.snapshot()),
            mavlink2.MAVLINK_MSG_ID_ATTITUDE: lambda: telemetry.attitude(self.snapshot()),
            mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: lambda: telemetry.global_position(
                self.snapshot()
            ),
            mavlink2.MAVLINK_MSG_ID_VFR_HUD: lambda: telemetry.vfr_hud(self.snapshot()),
            mavlink2.MAVLINK_MSG_ID_SYS_STATUS: lambda: telemetry.sys_status(self.snapshot()),
            mavlink2.MAVLINK_MSG_ID_MISSION_CURRENT: self.missions.mission_current,
            mavlink2.MAVLINK_MSG_ID_CURRENT_MODE: lambda: telemetry.current_mode(self.snapshot()),
        }
        builder = builders.get(msg_id)
        return [builder()] if builder is not None else []

    def heartbeats(self) -> None:
        snap = self.snapshot()
        vehicle = self.vehicle
        if vehicle.controlling:
            flight = vehicle.flight
            state = "armed" if flight.armed else "disarmed"
            failsafe = f", FAILSAFE {flight.failsafes.active}" if flight.failsafes.active else ""
            samples = vehicle.state.samples
            self.notifier.status(f"{flight.mode.name} {state}{failsafe}, {samples} samples")
        self.ground.broadcast(telemetry.heartbeat(snap))
        self.ground.broadcast(telemetry.current_mode(snap))
        self.board.send(telemetry.heartbeat(snap))

    def attitude(self) -> None:
        self.ground.broadcast(telemetry.attitude(self.snapshot()))

    def position(self) -> None:
        snap = self.snapshot()
        self.ground.broadcast(telemetry.global_position(snap))
        self.ground.broadcast(telemetry.vfr_hud(snap))

    def status(self) -> None:
        self.ground.broadcast(telemetry.sys_status(self.snapshot()))
        self.ground.broadcast(self.missions.mission_current())

    def tasks(self) -> list[Task]:
        svc = self.config.service
        return [
            every(1.0, self.heartbeats),
            every(1.0 / svc.attitude_hz, self.attitude),
            every(1.0 / svc.position_hz, self.position),
            every(1.0, self.status),
        ]


async def every(period_s: float, action: Callable[[], None]) -> None:
    """Run ``action`` every ``period_s`` of wall time, on schedule; a failure is logged."""
    loop = asyncio.get_running_loop()
    deadline = loop.time()
    while True:
        try:
            action()
        except Exception:
            log.exception("periodic %s failed", getattr(action, "__name__", action))
        deadline += period_s
        now = loop.time()
        deadline = max(deadline, now)
        await asyncio.sleep(deadline - now)
