"""A flood on a ground-station port does not delay the control loop.

Behaviour only, no timings: while a separate flooder process sends at least 10 000 datagrams
a second from 64 source ports, the lockstep SITL never has to advance on its timeout, the run
log has every 0.1 s sample, nothing escapes as a traceback, and the ground station is served
afterwards. ``python -m autopilot_tools.bench.flood`` measures the same in real time and prints the
figures (docs/security.md has them).
"""

from __future__ import annotations

import asyncio
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.links import Link
from autopilot.mavlink.peers import Peer
from autopilot.mavlink.serialport import STREAM_READ_BYTES
from autopilot_tools.bench.flood import _kernel_drops
from tests.support import ROOT
from tests.support.flight import flight

FLOOD_RATE = 12000.0
FLOOD_S = 4.0
SAMPLE_S = 0.1
STAMP_TOL_S = 1e-6
SITL_TIMING = re.compile(r"(\d+) lockstep timeouts(?: \(first at t=([\d.]+) s\))?")
LINK_TIMEOUT_S = 10.0
OPERATOR_FLOOD_S = 12.0
HEARTBEAT_PERIOD_S = 1.0


@pytest.mark.parametrize("kind", ["packed", "noise"])
def test_a_many_source_flood_misses_no_sample(tmp_path: Path, kind: str) -> None:
    with flight(tmp_path) as f:
        (address,) = f.gcs.conn.clients
        flooder = subprocess.run(
            [
                sys.executable,
                "-m",
                "autopilot_tools.bench.flood",
                "flood",
                "--target",
                f"{address[0]}:{address[1]}",
                "--rate",
                str(FLOOD_RATE),
                "--seconds",
                str(FLOOD_S),
                "--sources",
                "64",
                "--kind",
                kind,
            ],
            capture_output=True,
            text=True,
            timeout=60,
            cwd=ROOT,
            check=True,
        )
        print(flooder.stdout.strip())
        assert f.daemon.proc.poll() is None, f.daemon.log()
        assert f.gcs.arm(True) == mavlink2.MAV_RESULT_ACCEPTED, f"served after: {f.gcs.statustexts}"
        assert f.gcs.arm(False) == mavlink2.MAV_RESULT_ACCEPTED
        f.stop()
    log = f.daemon.log()
    assert "Traceback" not in log, log
    stamps = np.array([s.t_s for s in f.run_log()])
    np.testing.assert_allclose(
        np.diff(stamps), SAMPLE_S, atol=STAMP_TOL_S, err_msg="one row per sample, none missed"
    )
    timing = SITL_TIMING.search(f.sitl.log())
    assert timing is not None
    if timing.group(2) is not None:
        assert float(timing.group(2)) > stamps[-1], "the SITL never waited out a command"
    print(re.search(r"gcs0 link closed: .*", log).group(0))  # type: ignore[union-attr]


def operator_heartbeats_logged(tlog: Path) -> int:
    """HEARTBEATs from the test's ground station (255/190) that the daemon took in."""
    data = tlog.read_bytes()
    offset = heard = 0
    while offset < len(data):
        frame = data[offset + 8 :]
        v2 = frame[0] == 0xFD
        length = 12 + frame[1] if v2 else 8 + frame[1]
        msg_id = int.from_bytes(frame[7:10], "little") if v2 else frame[5]
        source = (frame[5], frame[6]) if v2 else (frame[3], frame[4])
        heard += msg_id == mavlink2.MAVLINK_MSG_ID_HEARTBEAT and source == (255, 190)
        offset += 8 + length
    return heard


def test_the_operators_heartbeats_are_not_lost_to_a_flood(tmp_path: Path) -> None:
    """Unsigned, holding depth in real time, the operator heartbeating at 1 Hz under
    PARAM_REQUEST_LISTs packed 20 to a datagram (280 bytes: small datagrams leave no room for a
    heartbeat in a full buffer) from 64 ports at 12 000 datagrams/s for 12 s: every heartbeat
    arrives, no GCS-lost failsafe (before the drain: 11 of 14 lost, FAILSAFE gcs, SURFACE)."""
    with flight(tmp_path, lockstep=False) as f:
        gcs = f.gcs
        gcs.heartbeat()
        assert gcs.arm(True) == mavlink2.MAV_RESULT_ACCEPTED
        assert gcs.set_mode(2) == mavlink2.MAV_RESULT_ACCEPTED
        (address,) = gcs.conn.clients
        flooder = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "autopilot_tools.bench.flood",
                "flood",
                "--target",
                f"{address[0]}:{address[1]}",
                "--rate",
                str(FLOOD_RATE),
                "--seconds",
                str(OPERATOR_FLOOD_S),
                "--sources",
                "64",
                "--kind",
                "packed",
                "--per-datagram",
                "20",
            ],
            stdout=subprocess.PIPE,
            text=True,
            cwd=ROOT,
        )
        sent = 0
        try:
            due = time.monotonic()
            while flooder.poll() is None:
                if time.monotonic() >= due:
                    gcs.heartbeat()
                    sent += 1
                    due += HEARTBEAT_PERIOD_S
                gcs.recv(min(0.1, max(0.0, due - time.monotonic())))
        finally:
            out, _ = flooder.communicate(timeout=60)
        print(out.strip(), f"; kernel dropped {_kernel_drops(int(address[1]))}")
        gcs.heartbeat()
        assert gcs.arm(False) == mavlink2.MAV_RESULT_ACCEPTED
        assert not [t for t in gcs.statustexts if "FAILSAFE" in t], gcs.statustexts
        f.stop()
    heard = operator_heartbeats_logged(f.tlog())
    assert heard >= sent + 1, f"{sent + 1 - heard} of the operator's {sent + 1} heartbeats lost"


class CountingLink(Link):
    chunks: list[int]

    def feed(self, peer: Peer, data: bytes) -> None:
        self.chunks.append(len(data))
        super().feed(peer, data)


def test_a_stream_peer_is_read_a_few_kilobytes_per_loop_turn() -> None:
    """TCP: asyncio would hand over 256 KiB at once; the link takes 4 KiB per turn."""
    heartbeat = mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
    frame = bytes(heartbeat.pack(mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)))
    count = 4000  # 84 KiB in one write
    chunks: list[int] = []
    CountingLink.chunks = chunks

    async def scenario() -> int:
        got = 0
        done = asyncio.Event()

        def on_message(_link: Link, _peer: Peer, _msg: object) -> None:
            nonlocal got
            got += 1
            if got == count:
                done.set()

        # No rate limit: with one, a chunk's ~195 messages must be handled within MAX_FEED_S
        # (2 ms) or the rest are dropped, which a loaded machine does not always manage.
        link = CountingLink("t", "tcpin:127.0.0.1:0", 1, 1, on_message)
        await link.open()
        assert link.local_address is not None
        _, writer = await asyncio.open_connection(*link.local_address)
        writer.write(frame * count)
        await writer.drain()
        try:
            await asyncio.wait_for(done.wait(), LINK_TIMEOUT_S)
        finally:
            writer.close()
            await link.aclose()
        return got

    assert asyncio.run(scenario()) == count
    assert max(chunks) <= STREAM_READ_BYTES and len(chunks) > 1
