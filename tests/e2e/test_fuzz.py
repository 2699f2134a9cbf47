"""Hostile input on both links of the real daemon while the lockstep SITL flies it.

The SITL talks to the daemon through a relay (``tests/support/relay.py``) that can slip datagrams
onto the board's wire, so vehicle-link fuzz arrives from the board's own address, interleaved with
its sensor stream. Ground-station fuzz comes both from a stranger's socket and from the genuine
ground station's own socket. Each strategy is a hypothesis run; every example is a burst of
datagrams.

What must hold afterwards: the daemon is running and its log has no traceback; one run-log row
per 0.1 s sample with none missed; the SITL never had to advance on its lockstep timeout while
the daemon flew; the stored mission and every parameter are as they were.

What the fuzz may not send is what a correct vehicle must obey: a mission clear or upload start,
or a finite PARAM_SET, aimed at this vehicle; and sensor data in the board's own name (system
1, component 158), which the daemon must take as the truth. Those are retargeted while being
drawn and, as a backstop, filtered by decoding each burst as the daemon would.
"""

from __future__ import annotations

import asyncio
import math
import os
import re
import socket
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.links import Link
from autopilot.mavlink.peers import LinkStats, Peer
from autopilot.mavlink.udp import MAX_DATAGRAM_BYTES
from autopilot_tools.ground.gcs import GroundStation
from autopilot_tools.ground.missionfile import load_mission
from autopilot_tools.processes import Process, running_daemon, running_sitl
from tests.support import ROOT, mavfuzz
from tests.support.flight import READY_TIMEOUT_S, Flight

SCALE = float(os.environ.get("FUZZ_SCALE", "1"))
"""Multiplies every strategy's example count: FUZZ_SCALE=20 for a long campaign."""
BURST = 10
GCS_PERIOD_S = 0.002
"""At most 500 datagrams/s from the ground-station side: fuzz to be parsed, not rate-limited."""
BOARD_PERIOD_S = 0.001
SAMPLE_S = 0.1
STAMP_TOL_S = 1e-6
BOARD_ID = (1, mavlink2.MAV_COMP_ID_PERIPHERAL)
BOARD_SENSORS = {"ATTITUDE", "SCALED_PRESSURE2", "ESC_STATUS", "SIM_STATE"}
STORE_CHANGING = {"MISSION_CLEAR_ALL", "MISSION_COUNT", "MISSION_WRITE_PARTIAL_LIST", "PARAM_SET"}
TANK_TEST = ROOT / "configs" / "missions" / "tank_test.yaml"
RELAY_READY = re.compile(r"relay ready: ap=(\d+) inject=(\d+)")
SITL_TIMING = re.compile(r"(\d+) lockstep timeouts(?: \(first at t=([\d.]+) s\))?")


# ---- what the fuzz may not say -----------------------------------------------------------
def _aimed_at_vehicle(msg: mavfuzz.Message) -> bool:
    return getattr(msg, "target_system", 0) in (0, 1)


def changes_store(msg: mavfuzz.Message) -> bool:
    kind = msg.get_type()
    if kind not in STORE_CHANGING or not _aimed_at_vehicle(msg):
        return False
    return kind != "PARAM_SET" or math.isfinite(msg.param_value)


def board_data(msg: mavfuzz.Message) -> bool:
    source = (msg.get_srcSystem(), msg.get_srcComponent())
    return msg.get_type() in BOARD_SENSORS and source == BOARD_ID


def decodes_to(burst: list[bytes], forbidden: Callable[[mavfuzz.Message], bool]) -> bool:
    """Decode a burst datagram by datagram, as the daemon does, and look for a forbidden one."""
    for datagram in burst:
        if len(datagram) > MAX_DATAGRAM_BYTES:
            continue  # dropped unread
        decoder = mavlink2.MAVLink(None)
        decoder.robust_parsing = True
        try:
            parsed = decoder.parse_buffer(datagram) or []
        except Exception:  # the daemon drops the rest of such a datagram too
            continue
        if any(m.get_type() != "BAD_DATA" and forbidden(m) for m in parsed):
            return True
    return False


def keep_store(name: str, payload: bytearray, draw: st.DrawFn) -> None:
    if name == "PARAM_SET" and not math.isfinite(mavfuzz.field(name, payload, "param_value")):
        return  # a non-finite value aimed at the vehicle must be refused: keep it aimed
    if name in STORE_CHANGING:
        mavfuzz.patch(name, payload, "target_system", draw(st.integers(2, 255)))


def not_the_board(name: str, draw: st.DrawFn) -> tuple[int, int]:
    system, component = draw(st.integers(0, 255)), draw(st.integers(0, 255))
    if name in BOARD_SENSORS and (system, component) == BOARD_ID:
        component += 1
    return system, component


def as_the_board(_name: str, _draw: st.DrawFn) -> tuple[int, int]:
    return BOARD_ID


# ---- the processes -----------------------------------------------------------------------
@dataclass
class Rig:
    flight: Flight
    relay: Process
    inject: tuple[str, int]
    daemon_gcs: tuple[str, int]
    """The daemon's ground-station socket, as the ground station heard it."""


@contextmanager
def relayed_flight(tmp_path: Path) -> Iterator[Rig]:
    gcs = GroundStation()
    try:
        with running_sitl(tmp_path) as (sitl, sitl_port):
            relay = Process(
                [sys.executable, "-m", "tests.support.relay", "--sitl", str(sitl_port)],
                tmp_path / "relay.log",
            )
            try:
                match = RELAY_READY.search(relay.read_line())
                assert match is not None, relay.log()
                relay.drain_stdout()
                ap_port, inject_port = int(match.group(1)), int(match.group(2))
                with running_daemon(ap_port, gcs.port, tmp_path) as daemon:
                    f = Flight(sitl, daemon, gcs, tmp_path, ap_port)
                    gcs.wait_heartbeat(READY_TIMEOUT_S)
                    f.wait_status(mavlink2.MAV_STATE_STANDBY)
                    (address,) = gcs.conn.clients  # the daemon's the only one it heard
                    yield Rig(f, relay, ("127.0.0.1", inject_port), (address[0], address[1]))
            finally:
                relay.stop()
    finally:
        gcs.close()


def drain(sock: socket.socket) -> None:
    """Discard what a non-blocking socket holds."""
    while True:
        try:
            sock.recv(65536)
        except BlockingIOError:
            return


class Pacer:
    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self.next = time.monotonic()

    def wait(self) -> None:
        now = time.monotonic()
        if self.next > now:
            time.sleep(self.next - now)  # rate control, not waiting for an event
        self.next = max(self.next, now) + self.period_s


@dataclass
class Tally:
    name: str
    examples: int = 0
    datagrams: int = 0
    seconds: float = 0.0

    def __str__(self) -> str:
        return (
            f"{self.name}: {self.examples} examples, {self.datagrams} datagrams "
            f"in {self.seconds:.1f} s"
        )


def fuzz(
    name: str,
    strategy: st.SearchStrategy[bytes],
    examples: int,
    send: Callable[[bytes, bool], None],
    forbidden: Callable[[mavfuzz.Message], bool],
    alive: Callable[[], None],
) -> Tally:
    """Run one strategy: each example a burst of datagrams, each from one of two sources."""
    tally = Tally(name)
    started = time.monotonic()

    @settings(
        max_examples=max(1, round(examples * SCALE)),
        database=None,
        deadline=None,
        derandomize=SCALE == 1,
        suppress_health_check=list(HealthCheck),
    )
    @given(st.lists(st.tuples(strategy, st.booleans()), min_size=1, max_size=BURST))
    def run(burst: list[tuple[bytes, bool]]) -> None:
        if decodes_to([data for data, _ in burst], forbidden):
            return
        tally.examples += 1
        for data, other_source in burst:
            send(data, other_source)
            tally.datagrams += 1
        alive()

    run()
    tally.seconds = time.monotonic() - started
    print(tally)
    return tally


def test_fuzz_both_links_while_flying(tmp_path: Path) -> None:
    items = load_mission(TANK_TEST)
    with relayed_flight(tmp_path) as rig:
        f, gcs = rig.flight, rig.flight.gcs
        assert gcs.upload(items) == mavlink2.MAV_MISSION_ACCEPTED
        params = gcs.params()
        stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        stranger.bind(("127.0.0.1", 0))
        gcs_pace, board_pace = Pacer(GCS_PERIOD_S), Pacer(BOARD_PERIOD_S)

        def alive() -> None:
            assert f.daemon.proc.poll() is None, f"daemon died; log:\n{f.daemon.log()}"

        def to_gcs_link(data: bytes, from_stranger: bool) -> None:
            gcs_pace.wait()
            sock = stranger if from_stranger else gcs.conn.port
            sock.sendto(data, rig.daemon_gcs)

        def to_board_link(data: bytes, _: bool) -> None:
            board_pace.wait()
            stranger.sendto(data, rig.inject)

        gcs_frames = mavfuzz.frames(mavfuzz.GCS_TYPES, fix=keep_store)
        board_frames = mavfuzz.frames(mavfuzz.BOARD_TYPES, header=as_the_board)
        gcs_mutated = mavfuzz.mutated(gcs_frames)
        tallies = [
            fuzz("gcs structured", gcs_frames, 250, to_gcs_link, changes_store, alive),
            fuzz("gcs mutated", gcs_mutated, 250, to_gcs_link, changes_store, alive),
            fuzz("gcs noise", mavfuzz.noise(), 120, to_gcs_link, changes_store, alive),
            fuzz(
                "board structured",
                mavfuzz.frames(mavfuzz.BOARD_TYPES, header=not_the_board),
                250,
                to_board_link,
                board_data,
                alive,
            ),
            fuzz(
                "board mutated",
                mavfuzz.mutated(board_frames),
                250,
                to_board_link,
                board_data,
                alive,
            ),
            fuzz("board noise", mavfuzz.noise(), 120, to_board_link, board_data, alive),
        ]
        stranger.close()
        # The ground station did not read during the fuzz: its socket buffer is full of
        # telemetry and replies, and would drop the answers to the checks below.
        drain(gcs.conn.port)
        assert gcs.download() == items, "the stored mission is intact"
        assert gcs.params() == params, "every parameter is intact"
        f.stop()
    log = f.daemon.log()
    assert "Traceback" not in log, log
    samples = f.run_log()
    stamps = np.array([s.t_s for s in samples])
    np.testing.assert_allclose(
        np.diff(stamps), SAMPLE_S, atol=STAMP_TOL_S, err_msg="one row per sample, none missed"
    )
    timing = SITL_TIMING.search(f.sitl.log())
    assert timing is not None, f.sitl.log()
    if timing.group(2) is not None:
        assert float(timing.group(2)) > stamps[-1], (
            f"the SITL timed out waiting for a command at t={timing.group(2)} s, "
            f"while the daemon flew (last sample {stamps[-1]:.1f} s)"
        )
    total = sum(t.datagrams for t in tallies)
    print(f"fuzz: {total} datagrams; {len(samples)} samples flown, none missed")


# ---- the link-level fixes the fuzz led to, pinned over a real loopback socket -------------
MARKER = mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
LINK_TIMEOUT_S = 5.0


async def _link_receives(datagrams: list[bytes]) -> tuple[list[str], LinkStats]:
    """What a udpin Link hands on from these datagrams, sent in order, then a HEARTBEAT."""
    got: list[str] = []
    done = asyncio.Event()

    def on_message(_link: Link, _peer: Peer, msg: mavfuzz.Message) -> None:
        got.append(msg.get_type())
        if msg.get_type() == "HEARTBEAT":
            done.set()

    link = Link("t", "udpin:127.0.0.1:0", 1, 1, on_message)
    await link.open()
    assert link.local_address is not None
    encoder = mavlink2.MAVLink(None, srcSystem=1, srcComponent=158)
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for datagram in [*datagrams, MARKER.pack(encoder)]:
            sender.sendto(datagram, ("127.0.0.1", link.local_address[1]))
        await asyncio.wait_for(done.wait(), LINK_TIMEOUT_S)
    finally:
        sender.close()
        await link.aclose()
    return got, link.stats


def _board_frame(msg: mavfuzz.Message) -> bytes:
    return bytes(msg.pack(mavlink2.MAVLink(None, srcSystem=1, srcComponent=158)))


def test_a_truncated_frame_cannot_swallow_the_next_datagram() -> None:
    attitude = _board_frame(mavlink2.MAVLink_attitude_message(1000, 0, 0.1, 0, 0, 0, 0))
    pressure = _board_frame(mavlink2.MAVLink_scaled_pressure2_message(1000, 1013.0, 0, 1500))
    forged_length = bytes([attitude[0], 255]) + attitude[2:]
    got, _ = asyncio.run(_link_receives([attitude[:12], pressure, forged_length, pressure]))
    assert got == ["SCALED_PRESSURE2", "SCALED_PRESSURE2", "HEARTBEAT"]


def test_an_oversized_datagram_is_dropped_unparsed() -> None:
    pressure = _board_frame(mavlink2.MAVLink_scaled_pressure2_message(1000, 1013.0, 0, 1500))
    jumbo = pressure * (MAX_DATAGRAM_BYTES // len(pressure) + 1)
    got, stats = asyncio.run(_link_receives([jumbo]))
    assert got == ["HEARTBEAT"] and stats.rx_dropped == 1
