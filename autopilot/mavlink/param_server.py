"""The vehicle side of the MAVLink parameter protocol, sans I/O, over
:mod:`autopilot.core.vehicle.params`.

Three sets of values matter, and only one is ever echoed:

* ``values``: the set **in force and persisted**. PARAM_REQUEST_READ and PARAM_REQUEST_LIST
  answer from it, and so does every PARAM_VALUE, whether it confirms or refuses a PARAM_SET.
* the pending assignments: PARAM_SETs accepted but not yet applied, in arrival order. Each is
  checked against the set they compose to (``values`` with every pending one applied), so a
  change never reverts an earlier one, and a check such as Nc ≤ Np sees what will be in force.
* the batch in flight: every pending assignment taken at once by the service, which builds the
  controller off the control path, persists the set, swaps it in at a sample boundary and then
  calls :meth:`ParamServer.commit` (the PARAM_VALUEs to broadcast, one per parameter set or
  changed) — or :meth:`ParamServer.abandon` when it could not, which echoes the values still in
  force and rebases the assignments that arrived meanwhile onto them.

A refused PARAM_SET is answered with PARAM_VALUE carrying the value in force (the spec: "after
the value has been set (whether successful or not), the recipient should broadcast the current
value") and a reason for STATUSTEXT. Integers travel as their value in the float field (C-cast
encoding, MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST), as ArduPilot does.

Parameter lists are paced (:meth:`ParamServer.request_list`, :meth:`ParamServer.list_values`):
a peer gets at most one list per :data:`LIST_INTERVAL_S`, requests meanwhile are answered by
one more list once the interval is over, and lists to everyone together go out at most
:data:`LIST_VALUES_PER_S` values a second. A 14-byte request still earns one 814-byte list
(58×, the protocol's price), but no number of requests earns more than that bound
(docs/security.md).
"""

from __future__ import annotations

import math
from collections.abc import Hashable
from dataclasses import dataclass, field
from typing import Any

from autopilot.core.vehicle.params import INT, ParamTable, Resolved
from autopilot.errors import AutopilotError
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.param_pck import PackedParam

Message = Any

LIST_INTERVAL_S = 1.0
"""A peer gets at most one parameter list this often; a request meanwhile waits for it."""
LIST_VALUES_PER_S = 100.0
"""PARAM_VALUEs of lists to all peers together (3.7 kB/s unsigned): a few lists a second."""
MAX_PENDING_LISTS = 32
"""Peers waiting for a list; a request beyond is dropped (the table of peers is smaller)."""


@dataclass(frozen=True)
class Proposal:
    """An acceptable PARAM_SET: the set it composes to, not yet queued (see ParamServer.accept)."""

    name: str
    value: float
    values: dict[str, float]
    resolved: Resolved


@dataclass(frozen=True)
class Refusal:
    reply: Message
    reason: str


@dataclass(frozen=True)
class Batch:
    """Every pending assignment at once: the set to build, persist and install."""

    values: dict[str, float]
    resolved: Resolved
    names: tuple[str, ...]
    """The parameters to echo: each one set, and each one the sets changed (MPC_TUNING)."""


@dataclass
class _ListJob:
    not_before_s: float
    next_index: int = 0


@dataclass
class _ListPacer:
    jobs: dict[Hashable, _ListJob] = field(default_factory=dict)
    done_at: dict[Hashable, float] = field(default_factory=dict)
    tokens: float = 0.0
    refilled_at: float = -math.inf


class ParamServer:
    """Answers the parameter protocol for one parameter table; see the module docstring."""

    def __init__(self, table: ParamTable, values: dict[str, float]) -> None:
        self.table = table
        self.values = dict(values)
        self.names = [d.name for d in table.defs]
        self._pending: list[tuple[str, float]] = []
        self._latest = dict(values)
        """``values`` with the batch in flight and every pending assignment applied."""
        self._in_flight: Batch | None = None
        self._lists = _ListPacer()

    def strictest(self, name: str) -> tuple[float, float]:
        """``name``'s value in force and its value once the batch in flight and every pending
        assignment are applied: a check of something else (a mission against FS_MAX_DEPTH)
        must hold against both, or a change already echoed could undo it."""
        return self.values[name], self._latest[name]

    # ---- answers -----------------------------------------------------------------------
    def value_message(self, name: str) -> Message:
        """PARAM_VALUE of the value in force."""
        definition = self.table.by_name[name]
        kind = (
            mavlink2.MAV_PARAM_TYPE_INT32
            if definition.kind == INT
            else mavlink2.MAV_PARAM_TYPE_REAL32
        )
        return mavlink2.MAVLink_param_value_message(
            name.encode("ascii"),
            float(self.values[name]),
            kind,
            len(self.names),
            self.names.index(name),
        )

    def all_values(self) -> list[Message]:
        return [self.value_message(name) for name in self.names]

    def in_force(self) -> list[PackedParam]:
        """Every parameter in force, in index order, with the config's default: what
        ``@PARAM/param.pck`` carries (:mod:`autopilot.mavlink.param_pck`)."""
        defaults = self.table.defaults()
        return [
            PackedParam(
                name, self.table.by_name[name].kind == INT, self.values[name], defaults[name]
            )
            for name in self.names
        ]

    def read(self, param_id: str, param_index: int) -> Message | str:
        """PARAM_REQUEST_READ: the PARAM_VALUE, or why there is none (for STATUSTEXT)."""
        if param_index >= 0:
            if param_index < len(self.names):
                return self.value_message(self.names[param_index])
            return f"no parameter index {param_index} (0..{len(self.names) - 1})"
        name = param_id.strip("\x00")
        if name in self.table.by_name:
            return self.value_message(name)
        return f"no parameter {name.encode('ascii', 'replace').decode()[:16]}"

    # ---- lists ---------------------------------------------------------------------------
    def request_list(self, peer: Hashable, now_s: float) -> bool:
        """PARAM_REQUEST_LIST from ``peer``; False when dropped (too many peers waiting)."""
        lists = self._lists
        if peer in lists.jobs:
            return True  # the list on its way (or due) answers this request too
        for key in [k for k, t in lists.done_at.items() if now_s - t >= LIST_INTERVAL_S]:
            del lists.done_at[key]
        if len(lists.jobs) >= MAX_PENDING_LISTS:
            return False
        due = lists.done_at.get(peer, -math.inf) + LIST_INTERVAL_S
        lists.jobs[peer] = _ListJob(max(now_s, due))
        return True

    @property
    def lists_pending(self) -> bool:
        return bool(self._lists.jobs)

    def list_pending_for(self, peer: Hashable) -> bool:
        return peer in self._lists.jobs

    def list_values(self, now_s: float) -> list[tuple[Hashable, Message]]:
        """The PARAM_VALUEs of lists due now, within the shared rate: (peer, message) pairs."""
        lists = self._lists
        burst = float(len(self.names))  # an idle vehicle sends one whole list at once
        elapsed = max(0.0, now_s - lists.refilled_at)
        lists.tokens = min(burst, lists.tokens + elapsed * LIST_VALUES_PER_S)
        lists.refilled_at = now_s
        out: list[tuple[Hashable, Message]] = []
        for peer, job in list(lists.jobs.items()):
            if lists.tokens < 1.0:
                break
            if job.not_before_s > now_s:
                continue
            while lists.tokens >= 1.0 and job.next_index < len(self.names):
                out.append((peer, self.value_message(self.names[job.next_index])))
                job.next_index += 1
                lists.tokens -= 1.0
            if job.next_index >= len(self.names):
                del lists.jobs[peer]
                lists.done_at[peer] = now_s
        return out

    # ---- changes -------------------------------------------------------------------------
    def propose(self, param_id: str, value: float) -> Proposal | Refusal | None:
        """Check a PARAM_SET against the pending set. None: unknown parameter (not answered)."""
        name = param_id.strip("\x00")
        if name not in self.table.by_name:
            return None
        updated, reason = self.table.propose(self._latest, name, value)
        resolved, build_reason = self.table.build(updated)
        if reason is not None or resolved is None:
            return Refusal(self.value_message(name), reason or build_reason or "invalid")
        return Proposal(name, value, updated, resolved)

    def accept(self, proposal: Proposal) -> None:
        """Queue a proposal made against the current pending set."""
        self._pending.append((proposal.name, proposal.value))
        self._latest = dict(proposal.values)

    def take_batch(self) -> Batch | None:
        """Every pending assignment as one batch to apply, or None when nothing is pending."""
        if not self._pending or self._in_flight is not None:
            return None
        resolved, _ = self.table.build(self._latest)
        if resolved is None:  # every assignment was checked on the way in
            raise AutopilotError("the pending parameter set does not build")
        assigned = {name for name, _ in self._pending}
        base = self.values
        names = tuple(n for n in self.names if n in assigned or self._latest[n] != base[n])
        batch = Batch(dict(self._latest), resolved, names)
        self._pending = []
        self._in_flight = batch
        return batch

    def commit(self, batch: Batch) -> list[Message]:
        """The batch is in force and persisted: the PARAM_VALUE messages to broadcast."""
        self.values = dict(batch.values)
        self._in_flight = None
        return [self.value_message(name) for name in batch.names]

    def abandon(self, batch: Batch) -> tuple[list[Message], list[Refusal]]:
        """The batch could not be applied: PARAM_VALUEs of the values still in force, and the
        refusals of pending assignments that no longer fit once rebased onto them."""
        self._in_flight = None
        pending, self._pending = self._pending, []
        self._latest = dict(self.values)
        refused = []
        for name, value in pending:
            outcome = self.propose(name, value)
            if isinstance(outcome, Proposal):
                self.accept(outcome)
            elif isinstance(outcome, Refusal):
                refused.append(outcome)
        return [self.value_message(name) for name in batch.names], refused
