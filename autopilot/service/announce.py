"""What the vehicle announces, performed off the control path: STATUSTEXT, MISSION_ITEM_REACHED,
MISSION_CURRENT, systemd READY, and each surface calibration persisted.

The core returns its announcements as events (:mod:`autopilot.core.vehicle.events`); the vehicle
queues them (:attr:`Vehicle.events`) and this part performs them, in order, as soon as the
control sample that made them has sent its command. A surface calibration is written in a
worker thread, after the ones before it, so a slow disk holds up neither the samples nor the
other announcements.
"""

from __future__ import annotations

import asyncio

from autopilot.core.vehicle.events import (
    CurrentItemChanged,
    Event,
    ItemReached,
    Ready,
    Say,
    Severity,
    SurfaceCalibrated,
)
from autopilot.mavlink import messages
from autopilot.service.ground import GroundStations
from autopilot.service.missions import Missions
from autopilot.service.parts import Part, Task
from autopilot.service.sdnotify import Notifier
from autopilot.service.stores import DiskWriter, SurfaceStore
from autopilot.service.vehicle import Vehicle


class Announcer(Part):
    """See the module docstring."""

    def __init__(
        self,
        vehicle: Vehicle,
        ground: GroundStations,
        missions: Missions,
        notifier: Notifier,
        writer: DiskWriter,
        surfaces: SurfaceStore,
    ) -> None:
        self.vehicle = vehicle
        self.ground = ground
        self.missions = missions
        self.notifier = notifier
        self.writer = writer
        self.surfaces = surfaces
        self.ready = asyncio.Event()
        """Set at the first state estimate (READY=1)."""
        self._calibrations: asyncio.Queue[float] = asyncio.Queue()

    def tasks(self) -> list[Task]:
        return [self._announce(), self._persist_calibrations()]

    def perform(self, event: Event) -> None:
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
            self._calibrations.put_nowait(event.hpa)

    async def _announce(self) -> None:
        events = self.vehicle.events
        while True:
            self.perform(await events.get())

    async def _persist_calibrations(self) -> None:
        while True:
            hpa = await self._calibrations.get()
            try:
                await self.writer.write(self.surfaces.save, hpa)
            except OSError as exc:
                self.ground.say(Severity.ERROR, f"surface calibration not saved: {exc.strerror}")
