"""Live parameters: the protocol answered, and changes applied without a glitch.

A PARAM_SET takes one path: ground link → this part → vehicle. The sans-IO server
(:mod:`autopilot.mavlink.param_server`) checks it against the set the pending assignments
compose to; the mission in play is checked against it by the core's rule
(:func:`autopilot.core.vehicle.params.mission_conflict`). An accepted one joins the pending
assignments. A worker takes every pending assignment as one batch, assembles the new context
(:func:`autopilot.core.vehicle.assembly.assemble`: the controller, built in a thread while the
old one keeps flying), persists the set, offers the context to the vehicle, which puts it in
force at its next sample boundary, and only then broadcasts PARAM_VALUE for each parameter set.
So what is echoed is in force and on disk; a batch that cannot be persisted (a read-only or
full state directory) is not installed, and its PARAM_VALUEs carry the values still in force.
The rate limit carries across the swap because the new QP starts from u(k−1). The parameters
in force have one owner, the vehicle (:attr:`~autopilot.service.vehicle.Vehicle.resolved`).

Parameter lists go out paced (one per peer per second, a shared rate for all), from a second
loop beside the worker.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Hashable
from typing import ClassVar, Protocol

from autopilot.config import VehicleConfig
from autopilot.core.vehicle import assembly
from autopilot.core.vehicle.events import Severity
from autopilot.core.vehicle.params import MAX_DEPTH_PARAM, ParamTable, Resolved, mission_conflict
from autopilot.errors import AutopilotError
from autopilot.mavlink.links import Link
from autopilot.mavlink.messages import statustext_chunks
from autopilot.mavlink.param_server import Batch, ParamServer, Proposal, Refusal
from autopilot.mavlink.peers import Message, Peer
from autopilot.service.ground import GroundStations
from autopilot.service.parts import Part, Reply, Task
from autopilot.service.stores import DiskWriter, ParamStore
from autopilot.service.vehicle import Vehicle

log = logging.getLogger(__name__)

LIST_TICK_S = 0.02
"""How often paced parameter lists are continued."""


class MissionDepth(Protocol):
    """What the parameter part asks of the mission part."""

    def deepest_in_play_m(self) -> float: ...


def initial(table: ParamTable, store: ParamStore | None) -> tuple[dict[str, float], Resolved]:
    """The parameter set to start with: the stored one, else the config's, and what it stands
    for (why a stored set was refused is in ``store.notes``)."""
    values = store.load(table) if store is not None else table.defaults()
    resolved, reason = table.build(values)
    if resolved is None:  # the defaults come from a validated config, a stored set is checked
        raise AutopilotError(f"parameters from the config are invalid: {reason}")
    return values, resolved


class LiveParams(Part):
    """See the module docstring."""

    handles: ClassVar[frozenset[str]] = frozenset(
        {"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"}
    )

    def __init__(
        self,
        config: VehicleConfig,
        table: ParamTable,
        values: dict[str, float],
        store: ParamStore | None,
        writer: DiskWriter,
        vehicle: Vehicle,
        ground: GroundStations,
    ) -> None:
        """``values`` is the parameter set in force (the vehicle's context is built from it);
        ``store`` persists an accepted set (``save(values)``) through ``writer``, or None."""
        self.config = config
        self.server = ParamServer(table, values)
        self.store = store
        self.writer = writer
        self.vehicle = vehicle
        self.ground = ground
        self.missions: MissionDepth | None = None
        """The mission part, whose missions in play every change is checked against."""
        self._work = asyncio.Event()
        self._lists_due = asyncio.Event()
        self._list_peers: dict[Hashable, tuple[Link, Peer]] = {}

    def check_against(self, missions: MissionDepth) -> None:
        self.missions = missions

    def advice(self) -> list[str]:
        """Warnings for the values in force outside their advised ranges (said at start)."""
        table = self.server.table
        found = (table.by_name[name].advice(value) for name, value in self.server.values.items())
        return [text for text in found if text is not None]

    def handle(self, link: Link, peer: Peer, msg: Message) -> list[Reply]:
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            key = (link.name, peer.address)
            if self.server.list_pending_for(key):
                return []  # the list on its way answers this request too: a flood's cheap case
            if self.server.request_list(key, time.monotonic()):
                self._list_peers[key] = (link, peer)
                self._send_lists()
            return []
        if kind == "PARAM_REQUEST_READ":
            reply = self.server.read(str(msg.param_id), int(msg.param_index))
            if isinstance(reply, str):  # to the asker only: nobody else asked
                return [
                    Reply(text, (link, peer))
                    for text in statustext_chunks(Severity.WARNING, reply, 0)
                ]
            return [Reply(reply, (link, peer))]
        outcome = self.server.propose(str(msg.param_id), float(msg.param_value))
        if outcome is None:
            return []  # the spec: an unknown parameter is not answered
        if isinstance(outcome, Proposal) and (veto := self._veto(outcome.resolved)):
            outcome = Refusal(self.server.value_message(outcome.name), veto)
        if isinstance(outcome, Refusal):
            return [
                Reply(outcome.reply),
                *self.ground.statustext(Severity.WARNING, f"refused {outcome.reason}"),
            ]
        self.server.accept(outcome)
        self._work.set()
        advice = self.server.table.by_name[outcome.name].advice(outcome.value)
        return self.ground.statustext(Severity.WARNING, advice) if advice else []

    def _veto(self, resolved: Resolved) -> str | None:
        """A parameter set against every mission in play: flown, stored, being written or
        being uploaded."""
        flown = max((sp.deepest_m for sp in self.vehicle.flight.plan), default=0.0)
        in_play = self.missions.deepest_in_play_m() if self.missions is not None else 0.0
        return mission_conflict(resolved.failsafe.max_depth_m, max(flown, in_play))

    def strictest_max_depth_m(self) -> float:
        """The shallowest FS_MAX_DEPTH that is in force, committed (not yet installed at a
        sample) or pending: what a mission uploaded now must respect."""
        in_force = self.vehicle.max_depth_m
        return min(in_force, *self.server.strictest(MAX_DEPTH_PARAM))

    def tasks(self) -> list[Task]:
        return [self._apply_changes(), self._pace_lists()]

    async def _apply_changes(self) -> None:
        """The worker, one batch at a time, built off the control path."""
        while True:
            await self._work.wait()
            self._work.clear()
            batch = self.server.take_batch()
            if batch is not None:
                await self._apply(batch)
                self._work.set()  # whatever arrived meanwhile is the next batch

    async def _apply(self, batch: Batch) -> None:
        names = ", ".join(batch.names)
        veto = self._veto(batch.resolved)
        if veto is not None:
            self._abandon(batch, f"refused {veto}")
            return
        context = None
        if batch.resolved != self.vehicle.resolved:
            current = self.vehicle.context
            try:
                context = await asyncio.to_thread(
                    assembly.assemble,
                    self.config,
                    batch.resolved,
                    current.surface.configured_hpa,
                )
            except Exception as exc:  # an OSQP setup failure must not end the worker
                log.exception("controller for %s failed to build", batch.resolved)
                self._abandon(batch, f"refused {names}: {exc}")
                return
        if self.store is not None:
            try:
                await self.writer.write(self.store.save, batch.values)
            except OSError as exc:
                self._abandon(batch, f"not saved ({exc.strerror}): {names} unchanged")
                return
        if context is not None:
            await self.vehicle.offer(context)
            resolved = batch.resolved
            log.info(
                "controller now %s: %s, %s", resolved.tuning_name, resolved.tuning, resolved.limits
            )
        for reply in self.server.commit(batch):
            self.ground.broadcast(reply)
        changes = ", ".join(f"{n}={batch.values[n]:g}" for n in batch.names)
        self.ground.say(Severity.INFO, f"set {changes}")

    def _abandon(self, batch: Batch, reason: str) -> None:
        echoed, refused = self.server.abandon(batch)
        for reply in echoed:
            self.ground.broadcast(reply)
        self.ground.say(Severity.WARNING, f"params {reason}")
        for refusal in refused:
            self.ground.broadcast(refusal.reply)
            self.ground.say(Severity.WARNING, f"refused {refusal.reason}")

    def _send_lists(self) -> None:
        sent = self.server.list_values(time.monotonic())
        for key, msg in sent:
            link, peer = self._list_peers[key]
            link.send(msg, peer)
        for key in {key for key, _ in sent}:
            if not self.server.list_pending_for(key):
                del self._list_peers[key]
        if self.server.lists_pending:
            self._lists_due.set()

    async def _pace_lists(self) -> None:
        while True:
            await self._lists_due.wait()
            self._lists_due.clear()
            await asyncio.sleep(LIST_TICK_S)
            self._send_lists()
