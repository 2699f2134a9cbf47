"""What one peer may make a link parse (the rate limit a link is given and its token buckets),
and what a protocol server may send (:class:`SendBudget`).

A link may bound what one peer can make it parse (:class:`RateLimit`), so that a flood costs a
counter, not control time. Every peer has a :class:`TokenBucket` of its own; the peers a link
has not pinned also share buckets (:data:`CROWD_SHARE`, :data:`SHARED_BURST_S`: see
:class:`autopilot.mavlink.links.Link`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

CROWD_SHARE = 2.0
"""Every peer but the udpout target together may send this many times one peer's rate."""
SHARED_BURST_S = 0.25
"""The burst of the shared buckets: a flood's first moment costs a quarter second's worth."""


@dataclass
class RateLimit:
    """A token bucket per peer: at most ``datagrams_per_s`` and ``bytes_per_s`` sustained.

    Every frame in a datagram costs a datagram token, counted from the frame headers before
    anything is parsed, so frames packed into one datagram buy no extra work and a datagram
    that cannot pay is never parsed. Besides its own bucket, every peer but the udpout target
    (the configured ground station) draws from a bucket shared by all of them
    (:data:`CROWD_SHARE` times this rate), and an address that has not earned broadcasts from
    one more shared by all such addresses (this rate); per loop turn they are parsed at most
    :data:`~autopilot.mavlink.udp.MAX_CROWD_FRAMES_PER_TURN` frames. A link with a limit also
    stops handling one datagram's messages after :data:`~autopilot.mavlink.links.MAX_FEED_S`:
    a loop turn spent on one peer's input stays bounded whatever its messages ask for.
    """

    datagrams_per_s: float
    bytes_per_s: float
    burst_s: float = 1.0

    def scaled(self, factor: float, burst_s: float) -> RateLimit:
        return RateLimit(self.datagrams_per_s * factor, self.bytes_per_s * factor, burst_s)


@dataclass
class TokenBucket:
    """Datagram (frame) and byte tokens, refilled at ``limit``'s rates up to its burst; no limit
    means no bound."""

    limit: RateLimit | None
    datagrams: float = 0.0
    bytes: float = 0.0
    refilled_at: float = -math.inf

    def _refill(self, now: float) -> RateLimit | None:
        limit = self.limit
        if limit is not None and now != self.refilled_at:
            elapsed = max(0.0, now - self.refilled_at)
            self.refilled_at = now
            cap_d, cap_b = limit.datagrams_per_s * limit.burst_s, limit.bytes_per_s * limit.burst_s
            self.datagrams = min(cap_d, self.datagrams + elapsed * limit.datagrams_per_s)
            self.bytes = min(cap_b, self.bytes + elapsed * limit.bytes_per_s)
        return limit

    def affords(self, size: int, now: float) -> bool:
        """A datagram of ``size`` bytes may be parsed: a token and its bytes are there."""
        if self._refill(now) is None:
            return True
        return self.datagrams >= 1.0 and self.bytes >= size

    def spend(self, frames: int, size: int) -> None:
        """Pay for an admitted datagram's frames: the bucket may go into debt by the frames
        after the first, repaid before the next is admitted. So the frames of a datagram are
        counted only when it is admitted, never for the many a flood has dropped."""
        if self.limit is not None:
            self.datagrams -= frames
            self.bytes -= size

    def take_message(self) -> bool:
        """One more message in an admitted stream chunk: a token, if one is left."""
        if self.limit is None:
            return True
        if self.datagrams < 1.0:
            return False
        self.datagrams -= 1.0
        return True


@dataclass
class SendBudget:
    """What a server may send, all peers together: ``per_s`` messages sustained, ``burst`` at
    once (full at first). Asking costs nothing; each message sent takes one."""

    per_s: float
    burst: float
    tokens: float = 0.0
    refilled_at: float = -math.inf

    def available(self, now: float) -> int:
        """Whole messages that may go now."""
        elapsed = max(0.0, now - self.refilled_at)
        self.tokens = min(self.burst, self.tokens + elapsed * self.per_s)
        self.refilled_at = now
        return int(self.tokens)

    def take(self, messages: int) -> None:
        self.tokens -= messages
