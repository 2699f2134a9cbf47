"""The onboard service: the parts of the daemon, composed, and the one task group that runs them.

Control follows sensor time: each board sample at a control instant runs the pure control
sample (:mod:`autopilot.core.sample`) in the board link's receive callback, and its command goes
straight back to the board. Around it, each part owns its job and talks to the others through
narrow interfaces:

=====================  ===========================================================
:mod:`.vehicle`        the vehicle's state, changed only by the pure core
:mod:`.board`          the board link: samples in, the one place commands go out
:mod:`.ground`         the ground-station links: routing in, broadcast out
:mod:`.operator`       commands and mode changes, acknowledged
:mod:`.missions`       the mission protocol and the mission's writes
:mod:`.params`         parameters, changed at a sample boundary
:mod:`.supervision`    wall-clock checks: silent board, lost GCS, stalled loop
:mod:`.streams`        periodic telemetry
:mod:`.logs`           run log and tlog
:mod:`.log_transfer`   the logs listed, downloaded and erased over MAVLink
:mod:`.ftp`            MAVLink FTP: the packed parameter file
:mod:`.stores`         the state directory, written in a worker thread
=====================  ===========================================================

:class:`Autopilot` builds them and is the vehicle's :class:`~.vehicle.Outbox`: it turns the
core's effects into a command to the board, messages to ground stations and rows in the log.
"""

from __future__ import annotations

import asyncio
import logging
import time
from pathlib import Path

from autopilot.aio import serve_until
from autopilot.config import VehicleConfig
from autopilot.core import sample as cs
from autopilot.core.board_sample import BoardSample
from autopilot.core.events import (
    CurrentItemChanged,
    Event,
    ItemReached,
    Ready,
    Say,
    Severity,
    SurfaceCalibrated,
)
from autopilot.core.flight import Flight
from autopilot.core.mission import setpoints
from autopilot.core.params import Resolved, tuning_label
from autopilot.mavlink import messages
from autopilot.mavlink.links import Link
from autopilot.mavlink.peers import Message, Peer
from autopilot.mavlink.signing import SigningStore, keep_saved
from autopilot.runlog import Sample
from autopilot.service.board import Board
from autopilot.service.ftp import FileTransfer
from autopilot.service.ground import GroundStations
from autopilot.service.log_transfer import LogTransfer
from autopilot.service.logs import FlightLogs
from autopilot.service.missions import Missions
from autopilot.service.operator import Operator
from autopilot.service.params import LiveParams, build_controller
from autopilot.service.sdnotify import Notifier, WatchdogPolicy
from autopilot.service.stores import DiskWriter, MissionStore, SurfaceStore
from autopilot.service.streams import Streams, every
from autopilot.service.supervision import Supervision
from autopilot.service.vehicle import Vehicle

log = logging.getLogger(__name__)

LOG_FLUSH_S = 1.0
SAMPLES_FLOWING_S = 0.5
"""Board samples this recent mean a parameter change waits for the next sample boundary."""


class Autopilot:
    """The service: builds its parts (module docstring) and runs them until told to stop."""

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
        self.ready = asyncio.Event()
        self.writer = DiskWriter()
        urls = gcs_urls if gcs_urls is not None else svc.gcs_links
        self.ground = GroundStations(urls, svc, self.signing, self._route)
        self.live = LiveParams(config, state_dir, self._report, veto=self._params_against_mission)
        self.ftp = FileTransfer(self.live.server)
        self.log_transfer = LogTransfer(self.logs, self.ground.broadcast)
        resolved = self.live.resolved
        controller = build_controller(config, resolved)
        self.board = Board(
            vehicle_url or svc.vehicle_link,
            svc.system_id,
            svc.component_id,
            config.controller.sample_time_s,
            controller.thrust_map,
            self._on_board_sample,
            lambda: self.live.resolved.failsafe.sensor_timeout_s,
        )
        mission_store = MissionStore(state_dir)
        items = mission_store.load(resolved.failsafe.max_depth_m)
        self.surface_store = SurfaceStore(state_dir)
        ctx = cs.context(
            config,
            controller,
            resolved,
            tuning_label(resolved.tuning_name, resolved.tuning),
            svc.surface_pressure_hpa,
        )
        state = cs.start(Flight(plan=setpoints(items)), ctx.surface, self.surface_store.load())
        self.vehicle = Vehicle(ctx, state, self)
        self.missions = Missions(
            self.vehicle,
            (svc.system_id, svc.component_id),
            mission_store,
            items,
            self.writer,
            self.ground.broadcast,
            self.live.max_depth_m,  # in force, committed or pending: the strictest
        )
        self.streams = Streams(
            config, self.vehicle, self.board, self.ground, self.missions, self.logs, self.notifier
        )
        self.operator = Operator(
            self.vehicle, self.missions, svc.system_id, self.streams.requested, self.ground.say
        )
        watchdog = WatchdogPolicy(self.notifier.watchdog_timeout_s)
        self.supervision = Supervision(
            self.vehicle, self.board, self.ground, self.notifier, watchdog
        )
        self._surfaces: asyncio.Queue[float] = asyncio.Queue()

    # ---- lifecycle ---------------------------------------------------------------------
    async def run(self, stop: asyncio.Event) -> None:
        """Open links and logs, serve until ``stop`` is set, then stop the thrusters and close."""
        links = [self.board.link, *self.ground.links]
        self.logs.open()
        if self.logs.tlog is not None:
            for link in links:
                link.tlog = self.logs.tlog
        if self.live.note is not None:
            log.warning("%s", self.live.note)
        try:
            for link in links:
                await link.open()
            if self.logs.problem is not None:
                self.ground.say(Severity.ERROR, f"logging off: {self.logs.problem}")
            await serve_until(
                stop,
                *self.streams.jobs(),
                every(LOG_FLUSH_S, self._flush_logs),
                self.missions.run(),
                self.live.apply_changes(
                    self._samples_flowing, self._install_pending, self.ground.broadcast
                ),
                self.supervision.run(),
                self.log_transfer.run(),
                self._keep_surfaces(),
                *([keep_saved(self.signing_store, self.signing)] if self.signing else []),
            )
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
        if self.logs.reopened is not None:
            self.ground.say(Severity.WARNING, self.logs.reopened)
            self.logs.reopened = None

    async def _keep_surfaces(self) -> None:
        """Persist each surface calibration, off the control path."""
        while True:
            hpa = await self._surfaces.get()
            try:
                await self.writer.write(self.surface_store.save, hpa)
            except OSError as exc:
                self.ground.say(Severity.ERROR, f"surface calibration not saved: {exc.strerror}")

    # ---- the control path ----------------------------------------------------------------
    def _on_board_sample(self, board: BoardSample) -> None:
        if self.live.pending is not None:
            self._install_pending()  # a parameter change takes effect at this sample boundary
        self.vehicle.sample(board)
        if self.vehicle.controlling:
            self.supervision.kick()

    def _samples_flowing(self) -> bool:
        recent = time.monotonic() - self.board.last_sample_wall < SAMPLES_FLOWING_S
        return self.vehicle.controlling and recent

    def _install_pending(self) -> None:
        pending = self.live.take_pending()
        if pending is None:
            return
        controller, resolved = pending
        self.vehicle.install(
            controller, resolved, tuning_label(resolved.tuning_name, resolved.tuning)
        )
        log.info(
            "controller now %s: %s, %s", resolved.tuning_name, resolved.tuning, resolved.limits
        )

    # ---- the vehicle's outbox ------------------------------------------------------------
    def thrust(self, t_ms: int, thrust_n: tuple[float, float]) -> None:
        self.board.send_thrust(t_ms, thrust_n)

    def event(self, event: Event) -> None:
        if isinstance(event, Say):
            self.ground.say(event.severity, event.text)
        elif isinstance(event, ItemReached):
            self.ground.broadcast(messages.mission_item_reached(event.seq))
        elif isinstance(event, CurrentItemChanged):
            self.ground.broadcast(self.missions.mission_current())
        elif isinstance(event, Ready):
            self.ready.set()
            self.notifier.ready("links up, first state estimate: ready")
        elif isinstance(event, SurfaceCalibrated):
            self._surfaces.put_nowait(event.hpa)

    def row(self, sample: Sample) -> None:
        self.logs.write(sample)

    # ---- ground stations -----------------------------------------------------------------
    def _route(self, link: Link, peer: Peer, msg: Message) -> None:
        kind = msg.get_type()
        if kind == "SET_MODE":
            self.operator.on_set_mode(link, peer, msg)
            return
        if not self.ground.targets_us(msg):
            return
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            self.operator.on_command(link, peer, msg)
        elif kind.startswith("PARAM_"):
            self.live.handle(link, peer, msg)
        elif kind.startswith("MISSION_"):
            self.missions.handle(link, peer, msg)
        elif kind == "FILE_TRANSFER_PROTOCOL":
            self.ftp.handle(link, peer, msg)
        elif kind.startswith("LOG_"):
            self.log_transfer.handle(link, peer, msg)

    def _report(self, severity: int, text: str) -> None:
        self.ground.say(Severity(severity), text)

    def _params_against_mission(self, resolved: Resolved) -> str | None:
        """A parameter set is checked against every mission in play: flown, stored, being
        written or being uploaded (issue 13.2: a race left a mission the next start refused)."""
        flown = max((sp.deepest_m for sp in self.vehicle.flight.plan), default=0.0)
        deepest = max(flown, self.missions.deepest_in_play_m())
        if resolved.failsafe.max_depth_m < deepest:
            return f"FS_MAX_DEPTH below the mission's {deepest:g} m set-point"
        return None
