"""A MAVLink 2 link on asyncio transports: its peers, what it admits of their bytes, and what it
sends them.

A link's URL is written as pymavlink and MAVProxy users write them; its transports are opened
by :class:`~autopilot.mavlink.endpoint.Endpoint` (UDP: :mod:`autopilot.mavlink.udp`, TCP:
:mod:`autopilot.mavlink.tcp`, serial: :mod:`autopilot.mavlink.serialport`), which hand it what
they receive. Each peer (:mod:`autopilot.mavlink.peers`) has its own parser, and a link may
bound what one peer can make it parse (:class:`~autopilot.mavlink.ratelimit.RateLimit`), so
that a flood costs a counter, not control time. Frames carrying the link's own system and
component ids (our own, reflected back) are dropped before anything else looks at them.
Every frame sent and received can be recorded in a telemetry log (:mod:`autopilot.mavlink.tlog`),
signatures removed. A link given a :class:`~autopilot.mavlink.signing.SigningState` signs what it
sends and hands on only frames that state accepts (see :mod:`autopilot.mavlink.signing`).
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections.abc import Callable
from typing import Any

from autopilot.errors import LinkError
from autopilot.linkurl import LinkUrl, parse_url
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.endpoint import Endpoint
from autopilot.mavlink.frames import V2, first_frame, reset_parser
from autopilot.mavlink.peers import (
    MAX_PEERS,
    MAX_PROVISIONAL,
    PEER_EXPIRY_S,
    LinkStats,
    Message,
    Peer,
)
from autopilot.mavlink.ratelimit import CROWD_SHARE, SHARED_BURST_S, RateLimit, TokenBucket
from autopilot.mavlink.signing import SigningState, Verdict, strip_signature
from autopilot.mavlink.tlog import TlogWriter

log = logging.getLogger(__name__)


MAX_FEED_S = 0.002
"""What one datagram (or stream chunk) from a rate-limited peer may cost the event loop."""
UNLOGGED = frozenset({mavlink2.MAVLINK_MSG_ID_SETUP_SIGNING})
"""Never written to a telemetry log: SETUP_SIGNING carries a secret key (the signing spec)."""
UNLOGGED_SENT = frozenset({mavlink2.MAVLINK_MSG_ID_LOG_DATA})
"""Not written to the telemetry log when sent: LOG_DATA carries the vehicle's own log files,
already on its disk; downloading a tlog would otherwise grow the current one by as much again."""


MessageHandler = Callable[["Link", Peer, Message], None]


class Link:
    """One MAVLink link. ``on_message(link, peer, msg)`` is called for every good message."""

    def __init__(
        self,
        name: str,
        url: str | LinkUrl,
        system_id: int,
        component_id: int,
        on_message: MessageHandler,
        tlog: TlogWriter | None = None,
        rate_limit: RateLimit | None = None,
        clock: Callable[[], float] | None = None,
        signing: SigningState | None = None,
        link_id: int = 0,
    ) -> None:
        self.name = name
        self.url = url if isinstance(url, LinkUrl) else parse_url(url)
        self.system_id = system_id
        self.component_id = component_id
        self.on_message = on_message
        self.tlog = tlog
        self.rate_limit = rate_limit
        self.stats = LinkStats()
        self.encoder = mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.signing = signing
        self._rejections_noted: set[tuple[Any, Verdict]] = set()
        if signing is not None:
            self.encoder.signing.secret_key = signing.key
            self.encoder.signing.sign_outgoing = True
            self.encoder.signing.link_id = link_id
        self.peers: dict[Any, Peer] = {}
        self._clock = clock
        self._datagram_decoder = self._decoder()
        shared = rate_limit.scaled if rate_limit is not None else None
        self._strangers = TokenBucket(shared(1.0, SHARED_BURST_S) if shared else None)
        """Shared by every provisional peer: junk from many addresses costs one peer's rate."""
        self._crowd = TokenBucket(shared(CROWD_SHARE, SHARED_BURST_S) if shared else None)
        """Shared by every peer but the pinned ones."""
        self._endpoint = Endpoint(name, self.url, self)

    # ---- set-up -------------------------------------------------------------------------
    def now(self) -> float:
        return self._clock() if self._clock is not None else asyncio.get_running_loop().time()

    async def open(self) -> None:
        try:
            await self._endpoint.open()
        except OSError as exc:
            raise LinkError(f"{self.name} link {self.url}: {exc.strerror or exc}") from exc
        log.info("%s link open on %s (local %s)", self.name, self.url, self.local_address)

    @property
    def local_address(self) -> tuple[str, int] | None:
        return self._endpoint.local_address

    async def aclose(self) -> None:
        """Close the sockets and stop reconnecting; safe to call twice."""
        if not self._endpoint.closed:
            st = self.stats
            log.info(
                "%s link closed: in %d messages (%d bytes), %d dropped, %d bad, %d refused, "
                "%d own echoes; out %d messages",
                self.name,
                st.rx_messages,
                st.rx_bytes,
                st.rx_dropped,
                st.rx_errors,
                st.rx_rejected,
                st.rx_echoes,
                st.tx_messages,
            )
        self._endpoint.close()
        for peer in self.peers.values():
            if peer.stream is not None:
                peer.stream.close()
        self.peers.clear()
        await self._endpoint.stop_reconnecting()

    # ---- peers --------------------------------------------------------------------------
    def _decoder(self) -> mavlink2.MAVLink:
        decoder = mavlink2.MAVLink(None, srcSystem=self.system_id, srcComponent=self.component_id)
        decoder.robust_parsing = True
        return decoder

    def _new_peer(self, address: Any, stream: asyncio.Transport | None, now: float) -> Peer:
        # Datagrams are parsed from a clean state each, so UDP peers can share one parser;
        # a byte stream (TCP, serial) needs its own. Making one costs some 30 µs.
        datagrams = stream is None and self._endpoint.serial is None
        decoder = self._datagram_decoder if datagrams else self._decoder()
        return Peer(
            address,
            decoder,
            last_heard=now,
            bucket=self._full_bucket(now),
            stream=stream,
        )

    def _full_bucket(self, now: float) -> TokenBucket:
        limit = self.rate_limit
        if limit is None:
            return TokenBucket(None)
        return TokenBucket(
            limit, limit.datagrams_per_s * limit.burst_s, limit.bytes_per_s * limit.burst_s, now
        )

    def pin(self, address: Any) -> None:
        """The udpout target or a serial device: always sent to, never forgotten."""
        peer = self._new_peer(address, None, self.now())
        peer.pinned = True
        self.peers[address] = peer

    def peer_for(self, address: Any, stream: asyncio.Transport | None = None) -> Peer:
        """The peer at ``address``; a new one is provisional, and may displace the oldest."""
        peer = self.peers.get(address)
        if peer is not None:
            return peer
        now = self.now()
        self._expire(now)
        provisional = [p for p in self.peers.values() if not p.earned and not p.pinned]
        if len(provisional) >= MAX_PROVISIONAL:
            self._drop(min(provisional, key=lambda p: p.last_heard))
        peer = self._new_peer(address, stream, now)
        self.peers[address] = peer
        return peer

    def _earn(self, peer: Peer, now: float) -> None:
        """An accepted frame from ``peer``: it gets broadcasts, if there is room."""
        peer.last_accepted = now
        if peer.earned or peer.pinned:
            return
        self._expire(now)
        if sum(p.earned for p in self.peers.values()) < MAX_PEERS:
            peer.earned = True

    def _expire(self, now: float) -> None:
        cutoff = now - PEER_EXPIRY_S
        for peer in list(self.peers.values()):
            if peer.pinned or peer.stream is not None:
                continue
            last = peer.last_accepted if peer.earned else peer.last_heard
            if last < cutoff:
                del self.peers[peer.address]

    def _drop(self, peer: Peer) -> None:
        del self.peers[peer.address]
        if peer.stream is not None:
            peer.stream.close()

    def forget(self, address: Any) -> None:
        self.peers.pop(address, None)

    # ---- receive ------------------------------------------------------------------------
    def is_echo(self, data: bytes) -> bool:
        """The first frame carries our own system and component ids: ours, reflected back."""
        if len(data) < 10:
            return False
        ids = (data[5], data[6]) if data[0] == V2 else (data[3], data[4])
        return ids == (self.system_id, self.component_id)

    def could_pay(self, peer: Peer | None, size: int, now: float) -> bool:
        """Whether a datagram of ``size`` bytes from ``peer`` (None: an address not known yet)
        would be admitted; its frames are counted only if so."""
        if self.rate_limit is None:
            return True
        buckets = (self._crowd, self._strangers) if peer is None else self._buckets(peer)
        return all(b.affords(size, now) for b in buckets)

    def feed(
        self, peer: Peer, data: bytes, frames: int | None = None, now: float | None = None
    ) -> None:
        """Parse bytes from one peer and hand every good message to ``on_message``.

        ``frames``: a datagram's frames, counted from their headers and paid for before any
        parsing; None for a chunk of a byte stream, which pays for each message as it goes.
        """
        now = self.now() if now is None else now
        if not self._admit(peer, data, now, frames):
            return
        try:
            messages = peer.decoder.parse_buffer(data) or []
        except Exception:  # pymavlink raises a variety of errors on hostile input
            self.stats.rx_errors += 1
            reset_parser(peer.decoder)
            return
        deadline = time.perf_counter() + MAX_FEED_S if self.rate_limit is not None else math.inf
        for index, msg in enumerate(messages):
            # The first message is always handled: the datagram paid for it, and a loop turn
            # lost to the scheduler between parsing and here must not drop it.
            if index and (
                not (index < frames if frames is not None else self._pay_message(peer))
                or time.perf_counter() > deadline
            ):
                self.stats.rx_dropped += len(messages) - index
                break
            self._handle(peer, msg, now)

    def _buckets(self, peer: Peer) -> tuple[TokenBucket, ...]:
        if peer.pinned:
            return (peer.bucket,)
        if peer.earned:
            return (peer.bucket, self._crowd)
        return (peer.bucket, self._crowd, self._strangers)

    def _pay_message(self, peer: Peer) -> bool:
        buckets = self._buckets(peer)
        if all(b.limit is None or b.datagrams >= 1.0 for b in buckets):
            return all(b.take_message() for b in buckets)
        return False

    def _admit(self, peer: Peer, data: bytes, now: float, frames: int | None) -> bool:
        """Whether ``data`` is parsed at all: not our own, paid for, and on a signed link from
        a stranger, signed with the key (one hash, cheaper than a parse)."""
        kind, system_id, component_id = first_frame(data)
        if (system_id, component_id) == (self.system_id, self.component_id):
            self.stats.rx_echoes += 1  # our own frames come back: never a sender's credential
            return False
        if not peer.gets_broadcasts and self.signing is not None:
            refusal = self.signing.screen(data)
            if refusal is not None:
                self._refuse(peer, refusal, kind, system_id, component_id)
                return False
        cost = frames if frames is not None else 1
        buckets = self._buckets(peer)
        if not all(b.affords(len(data), now) for b in buckets):
            self.stats.rx_dropped += 1
            return False
        for bucket in buckets:
            bucket.spend(cost, len(data))
        peer.last_heard = now
        self.stats.rx_bytes += len(data)
        return True

    def _handle(self, peer: Peer, msg: Message, now: float) -> None:
        if msg.get_type() == "BAD_DATA":
            self.stats.rx_errors += 1
            return
        if (msg.get_srcSystem(), msg.get_srcComponent()) == (self.system_id, self.component_id):
            self.stats.rx_echoes += 1
            return
        if self.signing is not None:
            verdict = self.signing.verify(msg.get_msgbuf(), msg.get_msgId())
            if not verdict.passes:
                self._refuse(
                    peer, verdict, msg.get_type(), msg.get_srcSystem(), msg.get_srcComponent()
                )
                return
            if verdict is Verdict.ACCEPTED:
                self._earn(peer, now)
        else:
            self._earn(peer, now)
        self.stats.rx_messages += 1
        peer.system_id = msg.get_srcSystem()
        peer.component_id = msg.get_srcComponent()
        if self.tlog is not None and msg.get_msgId() not in UNLOGGED:
            self.tlog.write(strip_signature(msg.get_msgbuf()))
        try:
            self.on_message(self, peer, msg)
        except Exception:
            log.exception("%s link: handler failed on %s", self.name, msg.get_type())

    def _refuse(
        self, peer: Peer, verdict: Verdict, kind: str, system_id: int, component_id: int
    ) -> None:
        self.stats.rx_rejected += 1
        if (peer.address, verdict) in self._rejections_noted:
            return
        if len(self._rejections_noted) < 4 * (MAX_PEERS + MAX_PROVISIONAL):
            self._rejections_noted.add((peer.address, verdict))
        log.warning(
            "%s link: refusing %s frames from %s (first: %s from %d/%d); counting the rest",
            self.name,
            verdict.value,
            peer.address,
            kind,
            system_id,
            component_id,
        )

    # ---- send ---------------------------------------------------------------------------
    def encode(self, msg: Message) -> bytes:
        if self.signing is not None:
            self.encoder.signing.timestamp = self.signing.next_timestamp(time.time())
        buf: bytes = msg.pack(self.encoder)
        self.encoder.seq = (self.encoder.seq + 1) % 256
        self.encoder.total_packets_sent += 1
        self.encoder.total_bytes_sent += len(buf)
        return buf

    def send(self, msg: Message, peer: Peer | None = None) -> None:
        """Send to one peer, or to every known peer (and the udpout target) when None."""
        self.send_together((msg,), peer)

    def send_together(self, msgs: tuple[Message, ...], peer: Peer | None = None) -> None:
        """Several messages in one write (one datagram on UDP), as a board sends one sample."""
        frames = []
        for msg in msgs:
            try:
                buf = self.encode(msg)
            except Exception:
                self.stats.tx_errors += 1
                log.exception("%s link: cannot encode %s", self.name, msg.get_type())
                continue
            if self.tlog is not None and msg.get_msgId() not in UNLOGGED_SENT:
                self.tlog.write(strip_signature(buf) if self.signing is not None else buf)
            frames.append(buf)
        if not frames:
            return
        data = b"".join(frames)
        if peer is None:
            self._expire(self.now())
            targets = [p for p in self.peers.values() if p.gets_broadcasts]
        else:
            targets = [peer]
        for target in targets:
            if not self._endpoint.write(target, data):
                self.stats.tx_errors += 1
        self.stats.tx_messages += len(frames)

    @property
    def has_peers(self) -> bool:
        return any(p.gets_broadcasts for p in self.peers.values())
