"""Who a ground-station link sends to, and for how long.

A real :class:`~autopilot.mavlink.links.Link` on a loopback UDP port, with a clock the test
moves, and plain sockets for the ground stations and the strangers. Loopback delivery is done
by the time ``sendto`` returns, and a link reads its socket in arrival order, so once a
control station's frame has been handled everything sent before it has been judged, and once
a broadcast has been sent a socket that did not get it never will.
"""

from __future__ import annotations

import asyncio
import socket
import time
from collections.abc import Awaitable, Callable
from typing import Any

from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.links import Link
from autopilot.mavlink.peers import MAX_PEERS, MAX_PROVISIONAL, PEER_EXPIRY_S, Peer
from autopilot.mavlink.ratelimit import RateLimit
from autopilot.mavlink.signing import MAX_STREAMS, SigningState, clock_timestamp
from tests.support.signing import KEY, signed_frame, unsigned_frame

HANDLED_TIMEOUT_S = 5.0
VEHICLE = (1, 1)
HEARTBEAT = mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
GCS_RATE = RateLimit(500.0, 100_000.0)
"""As configs/delphin2.yaml limits every ground-station peer."""
FLOOD_DATAGRAMS = 4000
"""Of 280 bytes: over 1 MB, several times what the default receive buffer (208 KiB) holds."""


class Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


class Station:
    """A socket on 127.0.0.1 that sends raw frames to the link and collects what comes back."""

    def __init__(self, link: Link) -> None:
        assert link.local_address is not None
        self.link_address = ("127.0.0.1", link.local_address[1])
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()
        self.decoder = mavlink2.MAVLink(None)

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.link_address)

    def received(self) -> list[bytes]:
        """The datagrams waiting, without waiting for more."""
        got = []
        while True:
            try:
                got.append(self.sock.recv(65536))
            except BlockingIOError:
                return got

    def kinds(self) -> list[str]:
        return [
            m.get_type() for data in self.received() for m in self.decoder.parse_buffer(data) or []
        ]

    def close(self) -> None:
        self.sock.close()


class Harness:
    def __init__(self, link: Link, handled: list[tuple[Any, Any]], clock: Clock) -> None:
        self.link = link
        self.handled = handled
        self.clock = clock
        self._event = asyncio.Event()

    def on_message(self, _link: Link, peer: Peer, msg: Any) -> None:
        self.handled.append((peer.address, msg))
        self._event.set()

    async def handled_from(self, station: Station, kind: str = "HEARTBEAT") -> None:
        """Wait until a ``kind`` from ``station`` has been handled."""

        def seen() -> bool:
            return any(a == station.address and m.get_type() == kind for a, m in self.handled)

        deadline = time.monotonic() + HANDLED_TIMEOUT_S
        while not seen():
            self._event.clear()
            await asyncio.wait_for(self._event.wait(), max(0.0, deadline - time.monotonic()))

    def broadcast(self) -> None:
        self.link.send(mavlink2.MAVLink_system_time_message(0, 0))


def run(
    scenario: Callable[[Harness], Awaitable[None]], signing: SigningState | None = None
) -> None:
    async def main() -> None:
        clock = Clock()
        handled: list[tuple[Any, Any]] = []
        harness: Harness

        def on_message(link: Link, peer: Peer, msg: Any) -> None:
            harness.on_message(link, peer, msg)

        link = Link(
            "gcs0",
            "udpin:127.0.0.1:0",
            *VEHICLE,
            on_message,
            rate_limit=GCS_RATE,
            clock=clock,
            signing=signing,
        )
        harness = Harness(link, handled, clock)
        await link.open()
        try:
            await scenario(harness)
        finally:
            await link.aclose()

    asyncio.run(main())


def hello(station: Station, signing: bool = False, source: tuple[int, int] = (255, 190)) -> None:
    if signing:
        station.send(signed_frame(HEARTBEAT, KEY, clock_timestamp(time.time()), source=source))
    else:
        station.send(unsigned_frame(HEARTBEAT, source))


def test_a_datagram_that_is_not_mavlink_earns_nothing_a_heartbeat_earns_telemetry() -> None:
    async def scenario(h: Harness) -> None:
        stranger, gcs = Station(h.link), Station(h.link)
        stranger.send(b"\x00")
        hello(gcs)
        await h.handled_from(gcs)
        h.broadcast()
        assert gcs.kinds() == ["SYSTEM_TIME"]
        assert stranger.received() == [], "one byte buys no telemetry"

    run(scenario)


def test_peers_that_fall_silent_stop_getting_telemetry_after_the_expiry() -> None:
    async def scenario(h: Harness) -> None:
        gone, staying = Station(h.link), Station(h.link)
        hello(gone)
        hello(staying)
        await h.handled_from(staying)
        h.clock.t += PEER_EXPIRY_S - 1.0
        hello(staying)
        h.handled.clear()
        await h.handled_from(staying)
        h.clock.t += 1.5
        h.broadcast()
        assert staying.kinds() == ["SYSTEM_TIME"]
        assert "SYSTEM_TIME" not in gone.kinds(), "expired by age, though the table was not full"
        assert gone.address not in h.link.peers

    run(scenario)


def test_with_signing_only_a_correctly_signed_frame_earns_telemetry() -> None:
    async def scenario(h: Harness) -> None:
        unsigned, keyed = Station(h.link), Station(h.link)
        hello(unsigned)  # well-formed, unsigned: refused
        hello(keyed, signing=True)
        await h.handled_from(keyed)
        h.broadcast()
        assert keyed.kinds() == ["SYSTEM_TIME"]
        assert unsigned.received() == [], "no telemetry without a signed frame"

    run(scenario, SigningState(KEY, timestamp=clock_timestamp(time.time())))


def test_junk_from_many_addresses_cannot_keep_a_keyed_ground_station_out() -> None:
    async def scenario(h: Harness) -> None:
        junk = [Station(h.link) for _ in range(3 * MAX_PROVISIONAL)]
        for station in junk:
            station.send(b"\x00")
            hello(station)  # unsigned: refused, but it holds a provisional slot
        keyed = Station(h.link)
        hello(keyed, signing=True)
        await h.handled_from(keyed)
        h.broadcast()
        assert keyed.kinds() == ["SYSTEM_TIME"]
        assert all(s.received() == [] for s in junk)
        assert len(h.link.peers) <= MAX_PEERS + MAX_PROVISIONAL
        for station in junk:
            station.close()

    run(scenario, SigningState(KEY, timestamp=clock_timestamp(time.time())))


def test_reflected_copies_of_our_own_signed_frames_earn_nothing_and_take_no_stream() -> None:
    signing = SigningState(KEY, timestamp=clock_timestamp(time.time()))

    async def scenario(h: Harness) -> None:
        gcs, reflector = Station(h.link), Station(h.link)
        hello(gcs, signing=True)
        await h.handled_from(gcs)
        streams = dict(signing.streams)
        for _ in range(MAX_STREAMS + 2):
            h.broadcast()
        for frame in gcs.received():  # the vehicle's own signed frames, sent back to it
            reflector.send(frame)
        hello(gcs, signing=True)
        h.handled.clear()
        await h.handled_from(gcs)
        assert set(signing.streams) == set(streams), "our own frames are not a ground station's"
        h.broadcast()
        assert reflector.received() == [], "and buy the reflector no telemetry"
        assert h.link.stats.rx_echoes == MAX_STREAMS + 2

    run(scenario, signing)


def test_an_unsigned_flood_of_well_formed_frames_keeps_earned_peers() -> None:
    async def scenario(h: Harness) -> None:
        operator = Station(h.link)
        hello(operator)
        await h.handled_from(operator)
        flood = [Station(h.link) for _ in range(3 * MAX_PEERS)]
        for station in flood:
            hello(station, source=(200, 1))
        hello(operator)
        h.handled.clear()
        await h.handled_from(operator)
        h.broadcast()
        assert "SYSTEM_TIME" in operator.kinds(), "the earned peer stays; newcomers wait"
        assert sum(p.earned for p in h.link.peers.values()) <= MAX_PEERS
        for station in flood:
            station.close()

    run(scenario)


def test_the_configured_ground_stations_datagrams_have_a_queue_of_their_own() -> None:
    """A udpout link's target gets a lane: a flood that overflows the shared socket's kernel
    queue before the daemon reads a byte of it cannot push the operator's heartbeat out."""

    async def main() -> None:
        operator = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        operator.bind(("127.0.0.1", 0))
        handled: list[tuple[Any, str]] = []
        seen = asyncio.Event()

        def on_message(_link: Link, peer: Peer, msg: Any) -> None:
            handled.append((peer.address, msg.get_type()))
            if peer.address == operator.getsockname():
                seen.set()

        link = Link(
            "gcs0",
            f"udpout:127.0.0.1:{operator.getsockname()[1]}",
            *VEHICLE,
            on_message,
            rate_limit=GCS_RATE,
        )
        await link.open()
        try:
            assert link.local_address is not None
            port = ("127.0.0.1", link.local_address[1])
            flood = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            packed = unsigned_frame(mavlink2.MAVLink_param_request_list_message(1, 1)) * 20
            for _ in range(FLOOD_DATAGRAMS):  # the loop does not run meanwhile: nothing is read
                flood.sendto(packed, port)
            operator.sendto(unsigned_frame(HEARTBEAT), port)
            await asyncio.wait_for(seen.wait(), HANDLED_TIMEOUT_S)
            flood.close()
        finally:
            await link.aclose()
            operator.close()

    asyncio.run(main())
