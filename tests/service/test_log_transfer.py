"""The service's side of logs over the link: the directory as it is listed and erased, and a
download over a real UDP socket.

What :class:`~autopilot.service.logs.FlightLogs` writes is what :func:`scan` lists (one owner of
the names, checked here), oldest first, and nothing else in the directory is listed or erased.
"""

from __future__ import annotations

import asyncio
import os
import socket
from pathlib import Path

from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.links import Link
from autopilot.mavlink.log_server import DATA_LEN
from autopilot.service.log_transfer import (
    PER_DATAGRAM,
    QUIET_S,
    LogTransfer,
    read_range,
    remove,
    scan,
)
from autopilot.service.logs import FlightLogs

STAMPS = ("20260101-120000", "20260101-120000-2", "20260101-120000-10", "20260102-090000")
"""Oldest first: a second and a tenth service start within the same second, then a day later."""
BIG_BYTES = 10_000_000
"""Far more than goes out before the test makes the ground station fall silent."""
DATAGRAMS = 5
TIMEOUT_S = 10.0


def touch(path: Path, size: int, mtime: int) -> None:
    path.write_bytes(b"x" * size)
    os.utime(path, (mtime, mtime))


def test_the_files_flight_logs_writes_are_the_ones_listed_and_marked_being_written(
    tmp_path: Path,
) -> None:
    logs = FlightLogs(tmp_path)
    logs.open()
    try:
        writing = frozenset(p.name for p in logs.writing())
        assert len(writing) == 2
        listing = scan(tmp_path, writing)
        assert {f.name for f in listing} == writing and all(f.writing for f in listing)
        assert listing[0].name.startswith("run-") and listing[1].name.startswith("flight-")
    finally:
        logs.close()


def test_logs_are_listed_oldest_first_with_size_and_time_and_nothing_else(tmp_path: Path) -> None:
    expected = []
    for i, stamp in enumerate(STAMPS):
        for kind, ext in (("run", "csv"), ("flight", "tlog")):
            name = f"{kind}-{stamp}.{ext}"
            touch(tmp_path / name, 100 * i + len(kind), 1_700_000_000 + i)
            expected.append((name, 100 * i + len(kind), 1_700_000_000 + i))
    for stray in ("run-20260101-120000.tlog", "flight-1.tlog", "notes.txt", "params.json"):
        touch(tmp_path / stray, 1, 0)
    (tmp_path / "run-20260103-000000.csv").mkdir()
    (tmp_path / "flight-20260103-000000.tlog").symlink_to(tmp_path / "notes.txt")
    listing = scan(tmp_path, frozenset({"run-20260102-090000.csv"}))
    assert [(f.name, f.size, f.time_utc) for f in listing] == expected
    assert [f.name for f in listing if f.writing] == ["run-20260102-090000.csv"]


def test_no_directory_lists_no_logs(tmp_path: Path) -> None:
    assert scan(None, frozenset()) == ()
    assert scan(tmp_path / "never-made", frozenset()) == ()


def test_remove_deletes_what_it_can_and_says_why_not(tmp_path: Path) -> None:
    touch(tmp_path / "a.csv", 1, 0)
    (tmp_path / "b.csv").mkdir()  # something unlink refuses, whoever runs the test
    removed, failed = remove(tmp_path, ("a.csv", "gone.csv", "b.csv"))
    assert removed == ("a.csv", "gone.csv"), "one already gone is gone"
    assert failed == (("b.csv", "Is a directory"),)
    assert not (tmp_path / "a.csv").exists()


def test_read_range_reads_from_an_offset_and_stops_at_the_end(tmp_path: Path) -> None:
    (tmp_path / "f").write_bytes(bytes(range(100)))
    assert read_range(tmp_path / "f", 95, 10) == bytes(range(95, 100))
    assert read_range(tmp_path / "f", 200, 10) == b""


def test_a_download_over_a_socket_comes_in_batches_and_stops_when_the_peer_falls_silent(
    tmp_path: Path,
) -> None:
    content = os.urandom(BIG_BYTES)
    (tmp_path / "flight-20200101-000000.tlog").write_bytes(content)
    clock = [0.0]

    async def scenario() -> tuple[list[bytes], bool]:
        transfer = LogTransfer(FlightLogs(tmp_path), lambda msg: None)
        link = Link("gcs0", "udpin:127.0.0.1:0", 1, 1, transfer.handle, clock=lambda: clock[0])
        await link.open()
        assert link.local_address is not None
        loop = asyncio.get_running_loop()
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as gcs:
            gcs.bind(("127.0.0.1", 0))
            gcs.setblocking(False)
            encoder = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
            request = mavlink2.MAVLink_log_request_data_message(1, 1, 1, 0, 0xFFFFFFFF)
            await loop.sock_sendto(gcs, bytes(request.pack(encoder)), link.local_address)
            async with asyncio.TaskGroup() as group:
                (task,) = transfer.tasks()
                serving = group.create_task(task)
                datagrams = [
                    await asyncio.wait_for(loop.sock_recv(gcs, 65536), TIMEOUT_S)
                    for _ in range(DATAGRAMS)
                ]
                clock[0] = QUIET_S  # the ground station heard from last at 0: silent now
                async with asyncio.timeout(TIMEOUT_S):
                    while transfer.busy:
                        await asyncio.sleep(0.01)
                serving.cancel()
        await link.aclose()
        return datagrams, transfer.busy

    datagrams, busy = asyncio.run(scenario())
    assert not busy
    decoder = mavlink2.MAVLink(None)
    offset = 0
    for datagram in datagrams:
        frames = decoder.parse_buffer(datagram)
        assert 1 <= len(frames) <= PER_DATAGRAM
        for frame in frames:
            assert frame.get_type() == "LOG_DATA" and frame.ofs == offset
            assert bytes(frame.data[: frame.count]) == content[offset : offset + frame.count]
            offset += frame.count
    assert offset >= DATAGRAMS * DATA_LEN, "batches of several packets"
    assert offset < BIG_BYTES, "the transfer stopped before the end"
