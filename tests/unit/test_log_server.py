"""The vehicle side of the MAVLink log protocol, driven with real MAVLink 2 frames, in-process.

Requests are packed by a ground station's encoder and decoded by the vehicle's; LOG_ENTRY and
LOG_DATA go back the same way. The directory is a dict of file contents the test plays the disk
with: it hands the listing in and answers each read the server asks for, as the service does.
Time is the ``now_s`` argument, so the budget is exact and no test sleeps.
"""

from __future__ import annotations

import os
from collections.abc import Hashable
from typing import Any

import pytest

from autopilot.errors import AutopilotError
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.log_server import (
    BURST,
    DATA_LEN,
    MAX_RANGES,
    MAX_TRANSFERS,
    MESSAGES_PER_S,
    READ_CHUNK,
    Listing,
    LogFile,
    LogServer,
)
from autopilot.mavlink.messages import BROADCAST

VEHICLE = (1, 1)
ALL = 0xFFFF
WHOLE = 0xFFFFFFFF
TIME_UTC = 1_766_000_000


def files(*sizes: int) -> dict[str, bytes]:
    """Run logs and tlogs of the given sizes, oldest first (a run log and a tlog per start)."""
    disk = {}
    for i, size in enumerate(sizes):
        stamp = f"202601{i // 2 + 1:02d}-120000"
        disk[f"run-{stamp}.csv" if i % 2 == 0 else f"flight-{stamp}.tlog"] = os.urandom(size)
    return disk


def listing_of(disk: dict[str, bytes], writing: int = 0) -> Listing:
    names = list(disk)
    return tuple(
        LogFile(name, len(disk[name]), TIME_UTC + i, i >= len(names) - writing)
        for i, name in enumerate(names)
    )


class Station:
    """A ground station, and the service's part for it: the disk and the clock."""

    def __init__(self, server: LogServer, disk: dict[str, bytes], peer: Hashable = "gcs"):
        self.server = server
        self.disk = disk
        self.peer = peer
        self.writing = 0
        self.tx = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
        self.vehicle_rx = mavlink2.MAVLink(None)
        self.vehicle_tx = mavlink2.MAVLink(None, srcSystem=VEHICLE[0], srcComponent=VEHICLE[1])
        self.rx = mavlink2.MAVLink(None)
        self.now_s = 0.0
        self.reads = 0

    def decode(self, msg: Any) -> Any:
        (decoded,) = self.rx.parse_buffer(bytes(msg.pack(self.vehicle_tx)))
        return decoded

    def send(self, msg: Any) -> list[tuple[Any, Hashable]]:
        (decoded,) = self.vehicle_rx.parse_buffer(bytes(msg.pack(self.tx)))
        listing = None
        if self.server.needs_listing(decoded, self.peer):
            listing = listing_of(self.disk, self.writing)
        return [(self.decode(m), p) for m, p in self.server.handle(decoded, self.peer, listing)]

    def request_list(self, start: int = 0, end: int = ALL) -> list[tuple[Any, Hashable]]:
        return self.send(mavlink2.MAVLink_log_request_list_message(*VEHICLE, start, end))

    def request_data(self, log_id: int, ofs: int = 0, count: int = WHOLE) -> list[Any]:
        return self.send(mavlink2.MAVLink_log_request_data_message(*VEHICLE, log_id, ofs, count))

    def poll(self, alive: Any = lambda peer: True) -> list[tuple[Any, Hashable]]:
        """One turn of the service: what goes out now, and the reads it asks for, answered."""
        out = [(self.decode(m), p) for m, p in self.server.poll(self.now_s, alive)]
        for read in self.server.take_reads():
            self.reads += 1
            data = self.disk[read.name][read.offset : read.offset + read.length]
            out += [(self.decode(m), p) for m, p in self.server.supply(read, data)]
        return out

    def run(self, turns: int = 10_000) -> list[tuple[Any, Hashable]]:
        """Poll until nothing is under way, a budget's worth of time between turns."""
        out = []
        for _ in range(turns):
            out += self.poll()
            if not self.server.busy:
                return out
            self.now_s += BURST / MESSAGES_PER_S
        raise AssertionError("the server never finished")

    def mine(self, out: list[tuple[Any, Hashable]], kind: str) -> list[Any]:
        return [m for m, p in out if p == self.peer and m.get_type() == kind]


def texts(out: list[tuple[Any, Hashable]]) -> list[str]:
    return [m.text for m, _ in out if m.get_type() == "STATUSTEXT"]


def reassemble(packets: list[Any]) -> bytes:
    content = b""
    for packet in packets:
        assert packet.ofs == len(content), "in order, no gap, no repeat"
        content += bytes(packet.data[: packet.count])
    return content


@pytest.fixture
def server() -> LogServer:
    return LogServer()


# ---- listing -------------------------------------------------------------------------------
def test_the_list_numbers_logs_oldest_first_from_one_with_size_and_time(
    server: LogServer,
) -> None:
    disk = files(1000, 5000, 90, 0)
    gcs = Station(server, disk)
    assert gcs.request_list() == []
    entries = gcs.mine(gcs.run(), "LOG_ENTRY")
    assert [(e.id, e.num_logs, e.last_log_num) for e in entries] == [
        (i, 4, 4) for i in (1, 2, 3, 4)
    ]
    assert [e.size for e in entries] == [len(c) for c in disk.values()]
    assert [e.time_utc for e in entries] == [TIME_UTC + i for i in range(4)]


def test_a_list_of_part_of_the_range(server: LogServer) -> None:
    gcs = Station(server, files(1, 2, 3, 4, 5))
    gcs.request_list(2, 3)
    assert [e.id for e in gcs.mine(gcs.run(), "LOG_ENTRY")] == [2, 3]
    gcs.request_list(4, 100)
    assert [e.id for e in gcs.mine(gcs.run(), "LOG_ENTRY")] == [4, 5]


def test_an_empty_directory_is_one_entry_with_no_logs(server: LogServer) -> None:
    (entry, peer), *rest = Station(server, {}).request_list()
    assert rest == [] and peer == "gcs"
    assert (entry.id, entry.num_logs, entry.last_log_num, entry.size) == (0, 0, 0, 0)


def test_a_range_with_no_log_in_it_says_so(server: LogServer) -> None:
    gcs = Station(server, files(1, 2))
    assert texts(gcs.request_list(3, ALL)) == ["no logs 3..65535 (logs 1..2)"]
    assert texts(gcs.request_list(2, 1)) == ["no logs 2..1 (logs 1..2)"]
    assert not server.busy


# ---- downloading ---------------------------------------------------------------------------
@pytest.mark.parametrize("size", [0, 1, 89, 90, 91, 180, 5_000, READ_CHUNK + 7])
def test_a_download_is_the_file_byte_for_byte_and_ends_as_the_spec_says(
    server: LogServer, size: int
) -> None:
    disk = files(7, size)
    gcs = Station(server, disk)
    gcs.request_list()
    gcs.run()
    gcs.request_data(2)
    packets = gcs.mine(gcs.run(), "LOG_DATA")
    assert reassemble(packets) == disk[list(disk)[1]]
    assert all(p.id == 2 for p in packets)
    assert all(p.count == DATA_LEN for p in packets[:-1])
    assert packets[-1].count < DATA_LEN, "a short packet ends the log"
    if size % DATA_LEN == 0:
        assert packets[-1].count == 0 and packets[-1].ofs == size
    assert gcs.reads == -(-size // READ_CHUNK), "the disk read in chunks, each once"


def test_a_range_is_sent_from_its_offset_for_its_count(server: LogServer) -> None:
    disk = files(1000)
    content = next(iter(disk.values()))
    gcs = Station(server, disk)
    gcs.request_data(1, 180, 270)
    packets = gcs.mine(gcs.run(), "LOG_DATA")
    assert [(p.ofs, p.count) for p in packets] == [(180, 90), (270, 90), (360, 90)]
    assert b"".join(bytes(p.data[: p.count]) for p in packets) == content[180:450]
    gcs.request_data(1, 950, 30)
    (packet,) = gcs.mine(gcs.run(), "LOG_DATA")
    assert (packet.ofs, packet.count, bytes(packet.data[:30])) == (950, 30, content[950:980])


def test_an_offset_past_the_end_is_answered_by_an_empty_packet(server: LogServer) -> None:
    gcs = Station(server, files(100))
    for ofs in (100, 101, 2**32 - 1):
        gcs.request_data(1, ofs)
        (packet,) = gcs.mine(gcs.run(), "LOG_DATA")
        assert (packet.ofs, packet.count) == (ofs, 0)
    gcs.request_data(1, 0, 0)
    (packet,) = gcs.mine(gcs.run(), "LOG_DATA")
    assert (packet.ofs, packet.count) == (0, 0), "a count of 0: nothing, at once"


def test_ranges_for_the_same_log_queue_and_another_log_replaces_them(server: LogServer) -> None:
    disk = files(900, 900)
    gcs = Station(server, disk)
    for gap in (90, 450, 810):  # what MAVProxy asks for the gaps it has
        gcs.request_data(1, gap, 90)
    assert [p.ofs for p in gcs.mine(gcs.run(), "LOG_DATA")] == [90, 450, 810]
    gcs.request_data(1, 0)
    gcs.request_data(2, 0, 180)
    assert [(p.id, p.ofs) for p in gcs.mine(gcs.run(), "LOG_DATA")] == [(2, 0), (2, 90)]


def test_ranges_queued_are_bounded(server: LogServer) -> None:
    gcs = Station(server, files(100_000))
    for n in range(MAX_RANGES + 10):
        gcs.request_data(1, n * DATA_LEN, DATA_LEN)
    assert len(gcs.mine(gcs.run(), "LOG_DATA")) == MAX_RANGES


def test_an_id_not_listed_is_refused_with_a_reason_and_ends_the_transfer(
    server: LogServer,
) -> None:
    gcs = Station(server, files(10_000, 20))
    gcs.request_data(1)
    for log_id in (0, 3, 65535):
        out = gcs.request_data(log_id)
        assert texts(out) == [f"no log {log_id} (logs 1..2)"]
        assert not server.busy
    empty = Station(server, {}, peer="other")
    assert texts(empty.request_data(1)) == ["no log 1 (no logs listed)"]


def test_ids_are_those_of_the_listing_the_peer_was_sent(server: LogServer) -> None:
    disk = files(10, 20)
    first, second = list(disk)
    gcs = Station(server, disk)
    gcs.request_list()
    gcs.run()
    del disk[first]  # the oldest deleted by someone else, and a new log started
    disk["run-20270101-000000.csv"] = b"new"
    gcs.request_data(2)
    assert reassemble(gcs.mine(gcs.run(), "LOG_DATA")) == disk[second], "log 2 as listed"
    newcomer = Station(server, disk, peer="new")
    newcomer.request_data(2)
    assert reassemble(newcomer.mine(newcomer.run(), "LOG_DATA")) == b"new", "its own listing"


def test_a_log_being_written_is_sent_as_far_as_it_was_listed(server: LogServer) -> None:
    disk = files(500, 300)
    gcs = Station(server, disk)
    gcs.writing = 1
    gcs.request_list()
    gcs.run()
    listed = disk[list(disk)[1]]
    disk[list(disk)[1]] = listed + b"written since"
    gcs.request_data(2)
    assert reassemble(gcs.mine(gcs.run(), "LOG_DATA")) == listed


def test_request_end_stops_the_transfer_and_the_list(server: LogServer) -> None:
    gcs = Station(server, files(*[100_000] * 3))
    gcs.request_data(1)
    gcs.poll()
    gcs.request_list()
    gcs.send(mavlink2.MAVLink_log_request_end_message(*VEHICLE))
    assert not server.busy and gcs.poll() == []


def test_a_read_that_fails_or_comes_short_ends_the_transfer_with_a_reason(
    server: LogServer,
) -> None:
    disk = files(1000)
    name = next(iter(disk))
    gcs = Station(server, disk)
    gcs.request_data(1)
    server.poll(0.0, lambda peer: True)
    (read,) = server.take_reads()
    out = server.supply(read, None, "read failed (No such file or directory)")
    assert [m.text for m, _ in out] == [
        f"log 1 {name}: read failed (No such file or directory)"[:50],
        f"log 1 {name}: read failed (No such file or directory)"[50:],
    ]
    assert not server.busy
    gcs.request_data(1)
    server.poll(0.0, lambda peer: True)
    (read,) = server.take_reads()
    out = server.supply(read, disk[name][:400])
    assert "shorter than listed (400 of 1000 bytes)" in "".join(m.text for m, _ in out)
    assert not server.busy


def test_bytes_for_a_transfer_that_ended_meanwhile_are_ignored(server: LogServer) -> None:
    disk = files(1000, 1000)
    gcs = Station(server, disk)
    gcs.request_data(1)
    server.poll(0.0, lambda peer: True)
    (stale,) = server.take_reads()
    gcs.request_data(2)
    assert server.supply(stale, disk[stale.name][: stale.length]) == []
    packets = gcs.mine(gcs.run(), "LOG_DATA")
    assert {p.id for p in packets} == {2}
    assert reassemble(packets) == disk[list(disk)[1]]


# ---- bounds --------------------------------------------------------------------------------
def test_everything_sent_comes_out_of_one_budget_shared_in_turn(server: LogServer) -> None:
    disk = files(100_000, 100_000)
    one, two = Station(server, disk, "one"), Station(server, disk, "two")
    one.request_data(1)
    two.request_data(2)
    one.poll()  # the reads
    first = one.poll()
    assert len(first) == BURST, "at most a burst at once"
    assert {p for _, p in first} == {"one", "two"}
    assert abs(sum(p == "one" for _, p in first) - BURST / 2) <= 1, "in turn"
    assert one.poll() == [], "nothing more at the same instant"
    one.now_s = 0.5
    assert len(one.poll()) == BURST, "the budget refills only up to a burst"
    sent = 0
    for _ in range(100):
        one.now_s += 0.01
        sent += len(one.poll())
    assert sent == pytest.approx(MESSAGES_PER_S * 1.0, abs=1)


def test_downloads_at_once_are_bounded(server: LogServer) -> None:
    disk = files(100_000)
    stations = [Station(server, disk, f"gcs{i}") for i in range(MAX_TRANSFERS + 1)]
    for station in stations[:-1]:
        assert station.request_data(1) == []
    assert texts(stations[-1].request_data(1)) == [
        f"log 1 not sent: {MAX_TRANSFERS} downloads under way"
    ]


def test_a_peer_no_longer_heard_gets_nothing_more(server: LogServer) -> None:
    gcs = Station(server, files(100_000, 10))
    gcs.request_data(1)
    gcs.request_list()
    assert gcs.poll(alive=lambda peer: peer != "gcs") == []
    assert not server.busy


def test_a_message_that_needs_a_listing_must_come_with_one(server: LogServer) -> None:
    rx = mavlink2.MAVLink(None)
    tx = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    for msg in (
        mavlink2.MAVLink_log_request_list_message(*VEHICLE, 0, ALL),
        mavlink2.MAVLink_log_erase_message(*VEHICLE),
        mavlink2.MAVLink_log_request_data_message(*VEHICLE, 1, 0, WHOLE),
    ):
        (decoded,) = rx.parse_buffer(bytes(msg.pack(tx)))
        with pytest.raises(AutopilotError, match="needs the log directory's listing"):
            server.handle(decoded, "gcs")
    (other,) = rx.parse_buffer(bytes(mavlink2.MAVLink_log_entry_message(1, 1, 1, 0, 0).pack(tx)))
    assert server.handle(other, "gcs") == []


# ---- erasing -------------------------------------------------------------------------------
def test_an_erase_names_every_log_but_those_being_written_and_says_what_it_did(
    server: LogServer,
) -> None:
    disk = files(10, 20, 30, 40)
    names = list(disk)
    gcs = Station(server, disk)
    gcs.writing = 2
    gcs.request_list()
    gcs.run()
    assert gcs.send(mavlink2.MAVLink_log_erase_message(*VEHICLE)) == []
    erase = server.take_erase()
    assert erase is not None and server.take_erase() is None
    assert erase.names == tuple(names[:2]) and erase.kept == tuple(names[2:])
    out = server.erased(erase, (names[0],), ((names[1], "Permission denied"),))
    assert {p for _, p in out} == {BROADCAST}
    said = "".join(m.text for m, _ in out)
    assert said.startswith(f"logs erased: 1; kept 2 being written: {names[2]}, {names[3]}")
    assert f"log {names[1]} not erased: Permission denied" in said
    assert server.needs_listing(
        mavlink2.MAVLink_log_request_data_message(*VEHICLE, 1, 0, 1), "gcs"
    ), "the ids changed: a download takes a fresh listing"


def test_a_second_erase_before_the_first_was_taken_is_refused(server: LogServer) -> None:
    gcs = Station(server, files(10))
    gcs.send(mavlink2.MAVLink_log_erase_message(*VEHICLE))
    assert texts(gcs.send(mavlink2.MAVLink_log_erase_message(*VEHICLE))) == [
        "logs: an erase is under way"
    ]
