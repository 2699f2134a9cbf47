"""The one shape of the service's parts, after MAVProxy's modules.

A part declares the ground-station messages it handles (:attr:`Part.handles`, message type
names), answers each with what to send (:class:`Reply`), and may run tasks on the service's task
group (:meth:`Part.tasks`). The daemon is a routing table from message type to part and a task
group (:mod:`autopilot.service.daemon`); the ground-station links deliver what a part returns
(:mod:`autopilot.service.ground`). A part never calls back into the daemon: what it needs of
another part it asks that part, what it changes of the vehicle it asks the vehicle.
"""

from __future__ import annotations

from collections.abc import Coroutine
from dataclasses import dataclass
from typing import Any, ClassVar

from autopilot.mavlink.links import Link
from autopilot.mavlink.peers import Message, Peer

Task = Coroutine[Any, Any, None]


@dataclass(frozen=True)
class Reply:
    """A message to send: to one peer of one link, or (``to`` None) to every ground station."""

    msg: Message
    to: tuple[Link, Peer] | None = None


class Part:
    """A part of the service: see the module docstring. The defaults handle nothing and run
    nothing."""

    handles: ClassVar[frozenset[str]] = frozenset()
    """The ground-station message types this part answers."""

    def handle(self, link: Link, peer: Peer, msg: Message) -> list[Reply]:
        """Answer a message of one of :attr:`handles`, addressed to this vehicle."""
        return []

    def tasks(self) -> list[Task]:
        """What the part runs for as long as the service does."""
        return []
