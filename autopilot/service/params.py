"""Live parameters: the protocol answers, and changes applied without a glitch.

A PARAM_SET that the table accepts joins the pending assignments (each checked against the set
the ones before it compose to; :mod:`autopilot.mavlink.param_server`). A worker takes every
pending assignment as one batch, builds the new controller in a thread (the control loop keeps
flying the old one), persists the set, hands the controller to the control loop, which installs
it at its next sample boundary, and only then broadcasts PARAM_VALUE for each parameter set. So
what is echoed is in force and on disk; a batch that cannot be persisted (a read-only or full
state directory) is not installed, and its PARAM_VALUEs carry the values still in force. The
rate limit carries across the swap because the new QP starts from u(k−1).

Parameter lists go out paced (one per peer per second, a shared rate for all), from a second
loop beside the worker.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable, Hashable
from pathlib import Path

from autopilot.config import VehicleConfig
from autopilot.core.control.controller import Controller
from autopilot.core.vehicle.params import MAX_DEPTH_PARAM, ParamTable, Resolved
from autopilot.errors import AutopilotError
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.links import Link
from autopilot.mavlink.messages import statustext_chunks
from autopilot.mavlink.param_server import Batch, ParamServer, ParamStore, Proposal, Refusal
from autopilot.mavlink.peers import Message, Peer

log = logging.getLogger(__name__)

Report = Callable[[int, str], None]
LIST_TICK_S = 0.02
"""How often paced parameter lists are continued."""


def build_controller(config: VehicleConfig, resolved: Resolved) -> Controller:
    return Controller(
        config,
        tuning=resolved.tuning,
        limits=resolved.limits,
        solver=resolved.solver,
        max_fallback=resolved.failsafe.solver_fallback_samples,
    )


Veto = Callable[[Resolved], str | None]
"""The service's own objection to a parameter set (e.g. a maximum depth above the mission)."""


class LiveParams:
    def __init__(
        self,
        config: VehicleConfig,
        state_dir: Path | None,
        report: Report,
        veto: Veto = lambda resolved: None,
    ) -> None:
        self.config = config
        self.table = ParamTable(config)
        self.store = ParamStore(state_dir / "params.json") if state_dir is not None else None
        if self.store is not None:
            values, self.note = self.store.load(self.table)
        else:
            values, self.note = self.table.defaults(), None
        resolved, reason = self.table.build(values)
        if resolved is None:  # the defaults come from a validated config
            raise AutopilotError(f"parameters from the config are invalid: {reason}")
        self.resolved = resolved
        self.server = ParamServer(self.table, values)
        self.report = report
        self._work = asyncio.Event()
        self._lists_due = asyncio.Event()
        self._list_peers: dict[Hashable, tuple[Link, Peer]] = {}
        self._broadcast: Callable[[Message], None] | None = None
        self.pending: tuple[Controller, Resolved] | None = None
        self.veto = veto
        """Asked when a PARAM_SET arrives and again just before its batch is persisted."""
        self._installed = asyncio.Event()

    def handle(self, link: Link, peer: Peer, msg: Message) -> None:
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            key = (link.name, peer.address)
            if self.server.list_pending_for(key):
                return  # the list on its way answers this request too: the cheap case of a flood
            if self.server.request_list(key, time.monotonic()):
                self._list_peers[key] = (link, peer)
                self._send_lists()
        elif kind == "PARAM_REQUEST_READ":
            reply = self.server.read(str(msg.param_id), int(msg.param_index))
            if isinstance(reply, str):
                for text in statustext_chunks(mavlink2.MAV_SEVERITY_WARNING, reply, 0):
                    link.send(text, peer)  # to the asker only: nobody else asked
            else:
                link.send(reply, peer)
        elif kind == "PARAM_SET":
            outcome = self.server.propose(str(msg.param_id), float(msg.param_value))
            if outcome is None:
                return  # the spec: an unknown parameter is not answered
            if isinstance(outcome, Proposal) and (veto := self.veto(outcome.resolved)):
                outcome = Refusal(self.server.value_message(outcome.name), veto)
            if isinstance(outcome, Refusal):
                self._echo(link, outcome.reply)
                self.report(mavlink2.MAV_SEVERITY_WARNING, f"refused {outcome.reason}")
                return
            self.server.accept(outcome)
            self._work.set()

    def _echo(self, link: Link, msg: Message) -> None:
        """PARAM_VALUE to every ground station (every peer of ``link`` before the worker runs)."""
        if self._broadcast is not None:
            self._broadcast(msg)
        else:
            link.send(msg)

    def max_depth_m(self) -> float:
        """The shallowest FS_MAX_DEPTH that is in force, committed (not yet installed at a
        sample) or pending: what a mission uploaded now must respect (issue 13.2)."""
        in_force = self.resolved.failsafe.max_depth_m
        return min(in_force, *self.server.strictest(MAX_DEPTH_PARAM))

    def take_pending(self) -> tuple[Controller, Resolved] | None:
        """For the control loop, at a sample boundary: the controller to switch to, if any."""
        pending, self.pending = self.pending, None
        if pending is not None:
            self.resolved = pending[1]
            self._installed.set()
        return pending

    async def apply_changes(
        self,
        samples_flowing: Callable[[], bool],
        install_now: Callable[[], None],
        broadcast: Callable[[Message], None],
    ) -> None:
        """The worker, one batch at a time, built off the control path; and the paced lists."""
        self._broadcast = broadcast
        async with asyncio.TaskGroup() as group:
            group.create_task(self._pace_lists(), name="param-lists")
            while True:
                await self._work.wait()
                self._work.clear()
                batch = self.server.take_batch()
                if batch is not None:
                    await self._apply(batch, samples_flowing, install_now, broadcast)
                    self._work.set()  # whatever arrived meanwhile is the next batch

    async def _apply(
        self,
        batch: Batch,
        samples_flowing: Callable[[], bool],
        install_now: Callable[[], None],
        broadcast: Callable[[Message], None],
    ) -> None:
        names = ", ".join(batch.names)
        veto = self.veto(batch.resolved)
        if veto is not None:
            self._abandon(batch, broadcast, f"refused {veto}")
            return
        controller = None
        if batch.resolved != self.resolved:
            try:
                controller = await asyncio.to_thread(build_controller, self.config, batch.resolved)
            except Exception as exc:  # an OSQP setup failure must not end the worker
                log.exception("controller for %s failed to build", batch.resolved)
                self._abandon(batch, broadcast, f"refused {names}: {exc}")
                return
        if self.store is not None:
            try:
                await asyncio.to_thread(self.store.save, batch.values)
            except OSError as exc:
                self._abandon(batch, broadcast, f"not saved ({exc.strerror}): {names} unchanged")
                return
        if controller is not None:
            self._installed.clear()
            self.pending = (controller, batch.resolved)
            if not samples_flowing():
                install_now()
            await self._installed.wait()
        for reply in self.server.commit(batch):
            broadcast(reply)
        changes = ", ".join(f"{n}={batch.values[n]:g}" for n in batch.names)
        self.report(mavlink2.MAV_SEVERITY_INFO, f"set {changes}")

    def _abandon(self, batch: Batch, broadcast: Callable[[Message], None], reason: str) -> None:
        echoed, refused = self.server.abandon(batch)
        for reply in echoed:
            broadcast(reply)
        self.report(mavlink2.MAV_SEVERITY_WARNING, f"params {reason}")
        for refusal in refused:
            broadcast(refusal.reply)
            self.report(mavlink2.MAV_SEVERITY_WARNING, f"refused {refusal.reason}")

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
