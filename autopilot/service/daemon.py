"""The onboard service: its parts, assembled, a routing table and the one task group that runs them.

Control follows sensor time: each board sample at a control instant runs the pure control
sample in the board link's receive callback, and its command goes straight back to the board
(board link → vehicle → core → board link; :mod:`.board`). Around it, each part owns its job,
in one shape (:mod:`.parts`): it declares the ground-station messages it handles, answers them
with what to send, and may run tasks.

=====================  ===========================================================
:mod:`.vehicle`        the vehicle's state and the settings in force, changed only by the core
:mod:`.board`          the board link: samples in, the one place commands go out
:mod:`.ground`         the ground-station links: the routing table in, replies and broadcasts out
:mod:`.announce`       what the vehicle announces, performed off the control path
:mod:`.operator`       commands and mode changes, acknowledged
:mod:`.missions`       the mission protocol and the mission's writes
:mod:`.params`         parameters, changed at a sample boundary
:mod:`.supervision`    wall-clock checks: silent board, lost GCS, stalled loop
:mod:`.streams`        periodic telemetry
:mod:`.logs`           run log and tlog
:mod:`.log_transfer`   the logs listed, downloaded and erased over MAVLink
:mod:`.retention`      the log directory kept within its size and age limits
:mod:`.ftp`            MAVLink FTP: the packed parameter file
:mod:`.stores`         the state directory: each file read within its bound, written off the loop
=====================  ===========================================================

:class:`Autopilot` assembles them from the config (the vehicle's context by
:func:`autopilot.core.vehicle.assembly.assemble`, as the offline loop does), routes each
ground-station message type to its part, and runs every part's tasks until told to stop. It is
on no message's path.
"""

from __future__ import annotations

import asyncio
import logging
import time
from pathlib import Path

from autopilot.aio import serve_until
from autopilot.config import VehicleConfig
from autopilot.core.vehicle import assembly
from autopilot.core.vehicle import sample as cs
from autopilot.core.vehicle.events import Severity
from autopilot.core.vehicle.flight import Flight
from autopilot.core.vehicle.params import ParamTable
from autopilot.mavlink.mission_items import setpoints
from autopilot.service.announce import Announcer
from autopilot.service.board import Board
from autopilot.service.ftp import FileTransfer
from autopilot.service.ground import GroundStations
from autopilot.service.log_transfer import LogTransfer
from autopilot.service.logs import FlightLogs
from autopilot.service.missions import Missions
from autopilot.service.operator import Operator
from autopilot.service.params import LiveParams, initial
from autopilot.service.parts import Part
from autopilot.service.retention import Retention
from autopilot.service.sdnotify import Notifier, WatchdogPolicy
from autopilot.service.stores import (
    DiskWriter,
    MissionStore,
    ParamStore,
    SigningStore,
    SurfaceStore,
)
from autopilot.service.streams import Streams, every
from autopilot.service.supervision import Supervision
from autopilot.service.vehicle import Vehicle

log = logging.getLogger(__name__)

LOG_FLUSH_S = 1.0


class Autopilot:
    """The service: assembles its parts (module docstring) and runs them until told to stop."""

    def __init__(
        self,
        config: VehicleConfig,
        vehicle_url: str | None = None,
        gcs_urls: tuple[str, ...] | None = None,
        log_dir: Path | None = None,
        state_dir: Path = Path("runs/state"),
        gcs_signing: str | None = None,
    ) -> None:
        svc = config.service
        self.config = config
        self.signing_store = SigningStore(state_dir)
        self.signing = self.signing_store.open(gcs_signing or svc.gcs_signing, time.time())
        self.logs = FlightLogs(log_dir)
        self.notifier = Notifier()
        self.writer = DiskWriter()
        urls = gcs_urls if gcs_urls is not None else svc.gcs_links
        self.ground = GroundStations(urls, svc, self.signing)
        table = ParamTable(config)
        param_store = ParamStore(state_dir)
        values, resolved = initial(table, param_store)
        mission_store = MissionStore(state_dir, config.vehicle.max_speed_m_s)
        items = mission_store.load(resolved.failsafe.max_depth_m)
        self.surface_store = SurfaceStore(state_dir)
        context = assembly.assemble(config, resolved, svc.surface_pressure_hpa)
        stored_hpa = self.surface_store.load(svc.atmospheric_hpa)
        state = cs.start(Flight(plan=setpoints(items)), context.surface, stored_hpa)
        self.start_notes = [
            *self.signing_store.notes,
            *param_store.notes,
            *mission_store.notes,
            *self.surface_store.notes,
        ]
        """What the stores refused or found odd at start, said to ground stations once the
        links are up (each is in the log already)."""
        watchdog = WatchdogPolicy(self.notifier.watchdog_timeout_s)
        self.vehicle = Vehicle(context, state, self.logs, self.notifier, watchdog)
        self.board = Board(
            vehicle_url or svc.vehicle_link,
            svc.system_id,
            svc.component_id,
            self.vehicle,
            config.controller.sample_time_s,
            plane.propeller.max_setpoint if (plane := config.vertical_plane) is not None else 0.0,
        )
        self.params = LiveParams(
            config, table, values, param_store, self.writer, self.vehicle, self.ground
        )
        self.missions = Missions(
            self.vehicle,
            (svc.system_id, svc.component_id),
            mission_store,
            items,
            self.writer,
            self.ground,
            self.params,
            config.vehicle.max_speed_m_s,
        )
        self.params.check_against(self.missions)
        self.streams = Streams(
            config, self.vehicle, self.board, self.ground, self.missions, self.logs, self.notifier
        )
        self.operator = Operator(self.vehicle, self.missions, self.ground, self.streams.requested)
        self.supervision = Supervision(self.vehicle, self.board, self.ground, self.logs)
        self.announcer = Announcer(
            self.vehicle, self.ground, self.missions, self.notifier, self.writer, self.surface_store
        )
        self.ftp = FileTransfer(self.params.server)
        self.log_transfer = LogTransfer(self.logs, self.ground.broadcast)
        self.retention = Retention(svc.log_retention, self.logs, self.ground.say)
        self.parts: tuple[Part, ...] = (
            self.operator,
            self.missions,
            self.params,
            self.ftp,
            self.log_transfer,
            self.streams,
            self.supervision,
            self.announcer,
            self.retention,
        )
        self.ground.route(self.parts)

    @property
    def ready(self) -> asyncio.Event:
        """Set at the first state estimate."""
        return self.announcer.ready

    # ---- lifecycle ---------------------------------------------------------------------
    async def run(self, stop: asyncio.Event) -> None:
        """Open links and logs, serve until ``stop`` is set, then stop the thrusters and close."""
        links = [self.board.link, *self.ground.links]
        self.logs.open()
        if self.logs.log_dir is not None:  # before any board data: never armed unlogged
            self.vehicle.logging(self.logs.problem)
        if self.logs.tlog is not None:
            for link in links:
                link.tlog = self.logs.tlog
        try:
            for link in links:
                await link.open()
            if self.logs.problem is not None:
                self.ground.say(Severity.ERROR, f"logging off: {self.logs.problem}")
            for note in self.start_notes:
                self.ground.say(Severity.WARNING, note, logged=False)
            for advice in self.params.advice():
                self.ground.say(Severity.WARNING, advice)
            tasks = [task for part in self.parts for task in part.tasks()]
            if self.signing:
                tasks.append(self.signing_store.keep_saved(self.signing, self.writer))
            await serve_until(stop, *tasks, every(LOG_FLUSH_S, self._flush_logs))
        finally:
            self.signing_store.close(self.signing)
            self.notifier.stopping("stopping: thrusters off, logs flushed")
            self.board.safe_stop()
            self.logs.close()
            for link in links:
                await link.aclose()
            log.info("stopped after %d control samples", self.vehicle.state.samples)
            self.notifier.close()

    def _flush_logs(self) -> None:
        before = self.logs.problem
        self.logs.flush()
        if self.logs.problem is not None and before is None:
            self.ground.say(Severity.ERROR, f"logging stopped: {self.logs.problem}")
            self.vehicle.logging(self.logs.problem)
        if self.logs.reopened is not None:
            self.ground.say(Severity.WARNING, self.logs.reopened)
            self.logs.reopened = None
