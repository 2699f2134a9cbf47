"""The pymavlink ground station: its heartbeats and its claim on a UDP port, over real sockets."""

from __future__ import annotations

import socket
import time

import pytest

from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot_tools.ground.gcs import GroundStation, PortTakenError
from tests.support.mavproxy import free_udp_port

PERIOD_S = 0.05
"""A short heartbeat period, so that waiting for a few of them takes little time."""
WAIT_S = 10.0
"""The most any of these waits may take before the test fails."""


class Vehicle:
    """A bare UDP socket speaking for the vehicle: it sends a heartbeat, collects what comes."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.encoder = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        self.decoder = mavlink2.MAVLink(None)
        self.decoder.robust_parsing = True

    @property
    def port(self) -> int:
        return int(self.sock.getsockname()[1])

    def heartbeat_to(self, port: int) -> None:
        msg = mavlink2.MAVLink_heartbeat_message(
            mavlink2.MAV_TYPE_SUBMARINE, mavlink2.MAV_AUTOPILOT_GENERIC, 0, 0, 3, 3
        )
        self.sock.sendto(bytes(msg.pack(self.encoder)), ("127.0.0.1", port))

    def heartbeats(self) -> list[object]:
        """The GCS heartbeats that have arrived (not waiting for more)."""
        found = []
        while True:
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                return found
            for msg in self.decoder.parse_buffer(data) or []:
                if msg.get_type() == "HEARTBEAT" and msg.type == mavlink2.MAV_TYPE_GCS:
                    found.append(msg)

    def close(self) -> None:
        self.sock.close()


def test_a_listening_station_heartbeats_once_it_hears_the_vehicle_and_while_it_waits() -> None:
    vehicle = Vehicle()
    gcs = GroundStation(f"udpin:127.0.0.1:{free_udp_port()}", heartbeat_period_s=PERIOD_S)
    try:
        gcs.recv(3 * PERIOD_S)
        assert vehicle.heartbeats() == [], "a udpin link knows nobody to send to yet"
        vehicle.heartbeat_to(gcs.port)
        assert gcs.wait_heartbeat(WAIT_S).get_srcSystem() == 1
        first = vehicle.heartbeats()
        assert len(first) == 1, "the first heartbeat goes out as soon as the vehicle is heard"
        assert first[0].autopilot == mavlink2.MAV_AUTOPILOT_INVALID
        seen = 0
        deadline = time.monotonic() + WAIT_S
        while seen < 3 and time.monotonic() < deadline:
            gcs.recv(PERIOD_S)  # waiting for the vehicle, as every command does
            seen += len(vehicle.heartbeats())
        assert seen >= 3, "heartbeats keep coming while the station waits"
    finally:
        gcs.close()
        vehicle.close()


def test_a_station_without_a_period_sends_no_heartbeat() -> None:
    """The tests' own stations stay silent unless told, so a GCS failsafe can be provoked."""
    vehicle = Vehicle()
    gcs = GroundStation(f"udpout:127.0.0.1:{vehicle.port}")
    try:
        gcs.recv(0.2)
        assert vehicle.heartbeats() == []
    finally:
        gcs.close()
        vehicle.close()


def test_a_port_another_listener_holds_is_refused_not_shared() -> None:
    """pymavlink (and MAVProxy) bind with SO_REUSEADDR; two such listeners would share the port
    and only one would get the vehicle's datagrams."""
    port = free_udp_port()
    holder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    holder.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    holder.bind(("0.0.0.0", port))
    try:
        for host in ("127.0.0.1", "0.0.0.0"):
            with pytest.raises(PortTakenError) as caught:
                GroundStation(f"udpin:{host}:{port}")
            assert caught.value.port == port
    finally:
        holder.close()
    GroundStation(f"udpin:127.0.0.1:{port}").close()
