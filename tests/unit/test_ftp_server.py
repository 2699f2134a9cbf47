"""The vehicle side of MAVLink FTP, driven with real MAVLink 2 frames, in-process.

Every request is packed by a ground station's pymavlink encoder and decoded by the vehicle's, and
every reply goes back the same way and is read with the spec's payload layout (here, not the
server's own decoder). The packed parameter file is checked against MAVProxy's own parser
(``MAVProxy.modules.lib.param_ftp``) and the parameter protocol's PARAM_VALUEs; the CRC against
the definition ArduPilot's ground stations check it with. Time is the ``now_s`` argument.
"""

from __future__ import annotations

import struct
from collections.abc import Hashable
from dataclasses import dataclass
from typing import Any

import pytest
from MAVProxy.modules.lib.param_ftp import ftp_param_decode

from autopilot.config import VehicleConfig
from autopilot.core.vehicle.params import ParamTable
from autopilot.mavlink import param_pck
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.ftp_server import (
    DATA_LEN,
    MAX_BURST,
    MAX_SESSIONS,
    REPLIES_PER_S,
    REPLY_BURST,
    SESSION_EXPIRY_S,
    SESSION_IDLE_S,
    FtpServer,
)
from autopilot.mavlink.param_pck import PackedParam
from autopilot.mavlink.param_server import ParamServer, Proposal

VEHICLE = (1, 1)
GCS = (255, 190)
ACK, NAK = 128, 129
OP = {
    name.removeprefix("MAV_FTP_OPCODE_"): value
    for name, value in vars(mavlink2).items()
    if name.startswith("MAV_FTP_OPCODE_")
}
ERR = {
    name.removeprefix("MAV_FTP_ERR_"): value
    for name, value in vars(mavlink2).items()
    if name.startswith("MAV_FTP_ERR_")
}
WRITES = (
    "CREATEFILE",
    "WRITEFILE",
    "REMOVEFILE",
    "CREATEDIRECTORY",
    "REMOVEDIRECTORY",
    "OPENFILEWO",
    "TRUNCATEFILE",
    "RENAME",
)
EINVAL = 22
PARAMS = "@PARAM/param.pck"
FLOAT32_PARAM = "MPC_RW"
CHANGED_VALUE = 2.0


@dataclass(frozen=True)
class Reply:
    """One FTP payload as the spec lays it out."""

    seq: int
    session: int
    opcode: int
    size: int
    req_opcode: int
    burst_complete: int
    offset: int
    data: bytes
    target: tuple[int, int]

    @property
    def error(self) -> int:
        assert self.opcode == NAK, self
        return self.data[0]


class Station:
    """A ground station talking to the server through real frames."""

    def __init__(self, server: FtpServer, peer: Hashable = "gcs", ids: tuple[int, int] = GCS):
        self.server = server
        self.peer = peer
        self.tx = mavlink2.MAVLink(None, srcSystem=ids[0], srcComponent=ids[1])
        self.vehicle_rx = mavlink2.MAVLink(None)
        self.vehicle_tx = mavlink2.MAVLink(None, srcSystem=VEHICLE[0], srcComponent=VEHICLE[1])
        self.rx = mavlink2.MAVLink(None)
        self.seq = 0
        self.now_s = 0.0

    def request(
        self,
        opcode: int,
        data: bytes = b"",
        *,
        session: int = 7,
        size: int | None = None,
        offset: int = 0,
        seq: int | None = None,
    ) -> list[Reply]:
        self.seq = self.seq + 1 if seq is None else seq
        head = struct.pack(
            "<HBBBBBBI",
            self.seq,
            session,
            opcode,
            len(data) if size is None else size,
            0,
            0,
            0,
            offset,
        )
        payload = list((head + data).ljust(251, b"\0"))
        frame = mavlink2.MAVLink_file_transfer_protocol_message(0, *VEHICLE, payload)
        (msg,) = self.vehicle_rx.parse_buffer(bytes(frame.pack(self.tx)))
        replies = []
        for reply, peer in self.server.handle(msg, self.peer, self.now_s):
            assert peer == self.peer, "every reply goes to the asker"
            (decoded,) = self.rx.parse_buffer(bytes(reply.pack(self.vehicle_tx)))
            raw = bytes(decoded.payload)
            fields = struct.unpack_from("<HBBBBBBI", raw)
            seq, sess, op, size_, req, burst, _, ofs = fields
            target = (decoded.target_system, decoded.target_component)
            replies.append(
                Reply(seq, sess, op, size_, req, burst, ofs, raw[12 : 12 + size_], target)
            )
        return replies

    def one(self, opcode: int, data: bytes = b"", **kwargs: Any) -> Reply:
        (reply,) = self.request(opcode, data, **kwargs)
        return reply

    def open(self, path: str = PARAMS, session: int = 7) -> Reply:
        return self.one(OP["OPENFILERO"], path.encode(), session=session)

    def download(self, path: str = PARAMS, session: int = 7, chunk: int = DATA_LEN) -> bytes:
        opened = self.open(path, session)
        assert opened.opcode == ACK, opened
        (size,) = struct.unpack("<I", opened.data)
        content = b""
        while True:
            self.now_s += REPLY_BURST / REPLIES_PER_S  # the budget refilled: not the point here
            replies = self.request(
                OP["BURSTREADFILE"], session=session, size=chunk, offset=len(content)
            )
            for reply in replies:
                if reply.opcode == NAK:
                    assert reply.error == ERR["EOF"]
                    assert len(content) == size
                    return content
                assert reply.offset == len(content)
                content += reply.data
            if replies[-1].burst_complete and replies[-1].size < chunk:
                assert len(content) == size
                return content


@pytest.fixture
def params(config: VehicleConfig) -> ParamServer:
    """The service's parameter server, on the config's values (no state directory)."""
    table = ParamTable(config)
    return ParamServer(table, table.defaults())


@pytest.fixture
def server(params: ParamServer) -> FtpServer:
    return FtpServer(lambda defaults: param_pck.pack(params.in_force(), defaults))


@pytest.fixture
def gcs(server: FtpServer) -> Station:
    return Station(server)


def listed_values(params: ParamServer) -> dict[str, float]:
    """What PARAM_REQUEST_LIST answers, as a ground station decodes it."""
    rx = mavlink2.MAVLink(None)
    tx = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    values = {}
    for msg in params.all_values():
        (decoded,) = rx.parse_buffer(bytes(msg.pack(tx)))
        values[decoded.param_id] = decoded.param_value
    return values


# ---- the packed parameter file -------------------------------------------------------------
def test_the_packed_file_decodes_in_mavproxy_to_the_values_param_request_list_sends(
    gcs: Station, params: ParamServer
) -> None:
    content = gcs.download()
    decoded = ftp_param_decode(content)
    assert decoded is not None and decoded.defaults is None
    got = {name.decode(): value for name, value, _ in decoded.params}
    assert list(got) == params.names, "in the parameter protocol's index order"
    assert got == listed_values(params)


def test_with_defaults_only_changed_parameters_carry_their_default(
    server: FtpServer, params: ParamServer
) -> None:
    default = params.values[FLOAT32_PARAM]
    proposal = params.propose(FLOAT32_PARAM, CHANGED_VALUE)
    assert isinstance(proposal, Proposal)
    params.accept(proposal)
    batch = params.take_batch()
    assert batch is not None
    params.commit(batch)
    content = Station(server).download(f"{PARAMS}?withdefaults=1")
    assert struct.unpack_from("<H", content)[0] == param_pck.MAGIC_WITH_DEFAULTS
    decoded = ftp_param_decode(content)
    assert decoded is not None and decoded.defaults is not None
    values = {n.decode(): v for n, v, _ in decoded.params}
    defaults = {n.decode(): v for n, v, _ in decoded.defaults}
    assert values == listed_values(params)
    assert values[FLOAT32_PARAM] == CHANGED_VALUE and defaults[FLOAT32_PARAM] == default
    flagged = [n for n in values if values[n] != defaults[n]]
    assert flagged == [FLOAT32_PARAM]


def test_names_share_their_prefix_up_to_fifteen_bytes() -> None:
    names = ["ABCDEFGHIJKLMNOP", "ABCDEFGHIJKLMNOQ", "ABCDEFGHIJKLMNOQ", "B", "BB", "A"]
    params = [PackedParam(n, i % 2 == 0, float(i), float(i)) for i, n in enumerate(names)]
    content = param_pck.pack(params, with_defaults=False)
    decoded = ftp_param_decode(content)
    assert decoded is not None
    assert [(n.decode(), v) for n, v, _ in decoded.params] == [
        (n, float(i)) for i, n in enumerate(names)
    ]
    assert content[6 + 2 + 16 + 4 + 1] == 15 | (1 - 1) << 4, "15 shared, one new byte"


def test_a_name_the_format_cannot_hold_is_refused() -> None:
    for name in ("", "A" * 17):
        with pytest.raises(ValueError, match="parameter name"):
            param_pck.pack([PackedParam(name, False, 0.0, 0.0)], with_defaults=False)


def test_a_new_session_sees_a_change_and_an_open_one_keeps_its_set(
    server: FtpServer, params: ParamServer
) -> None:
    gcs = Station(server)
    assert gcs.open(session=1).opcode == ACK
    first = gcs.one(OP["READFILE"], session=1, size=DATA_LEN)
    params.values[FLOAT32_PARAM] = CHANGED_VALUE  # as a committed batch leaves it
    again = gcs.one(OP["READFILE"], session=1, size=DATA_LEN, offset=0)
    assert again.data == first.data, "one session reads one set"
    fresh = ftp_param_decode(Station(server, peer="other").download(session=2))
    assert fresh is not None
    assert {n.decode(): v for n, v, _ in fresh.params}[FLOAT32_PARAM] == CHANGED_VALUE


# ---- opening, reading, sessions ------------------------------------------------------------
def test_open_acknowledges_with_the_session_the_size_and_the_next_sequence_number(
    gcs: Station, params: ParamServer
) -> None:
    reply = gcs.one(OP["OPENFILERO"], PARAMS.encode(), session=42, seq=1000)
    size = len(param_pck.pack(params.in_force(), False))
    assert reply == Reply(1001, 42, ACK, 4, OP["OPENFILERO"], 0, 0, struct.pack("<I", size), GCS)
    assert gcs.open("/" + PARAMS, session=43).opcode == ACK, "a leading slash is the same file"
    nul = gcs.one(OP["OPENFILERO"], PARAMS.encode() + b"\0", session=44)
    assert nul.opcode == ACK, "the name may carry its NUL"


def test_a_burst_sends_the_file_and_marks_its_end(gcs: Station, params: ParamServer) -> None:
    content = param_pck.pack(params.in_force(), False)
    assert len(content) % DATA_LEN, "the file does not end on a packet boundary"
    gcs.open()
    replies = gcs.request(OP["BURSTREADFILE"], size=DATA_LEN, seq=10)
    assert b"".join(r.data for r in replies) == content
    assert [r.seq for r in replies] == list(range(11, 11 + len(replies)))
    assert [r.burst_complete for r in replies] == [0] * (len(replies) - 1) + [1]
    assert all(r.opcode == ACK and r.req_opcode == OP["BURSTREADFILE"] for r in replies)


def test_a_burst_ending_on_a_packet_boundary_ends_with_eof(
    gcs: Station, params: ParamServer
) -> None:
    content = param_pck.pack(params.in_force(), False)
    chunk = next(c for c in range(DATA_LEN, 0, -1) if len(content) % c == 0 and len(content) > c)
    gcs.open()
    replies = gcs.request(OP["BURSTREADFILE"], size=chunk)
    assert b"".join(r.data for r in replies[:-1]) == content
    assert replies[-1].opcode == NAK and replies[-1].error == ERR["EOF"]
    assert replies[-1].offset == len(content)


def test_a_burst_is_at_most_max_burst_packets_and_says_so(gcs: Station) -> None:
    gcs.open()
    replies = gcs.request(OP["BURSTREADFILE"], size=1, offset=3)
    assert len(replies) == MAX_BURST and replies[-1].burst_complete == 1
    assert [r.offset for r in replies] == list(range(3, 3 + MAX_BURST))
    assert gcs.download(session=8, chunk=5) == gcs.download(session=9), "continued bursts"


def test_a_burst_of_size_zero_uses_whole_packets(gcs: Station, params: ParamServer) -> None:
    gcs.open()
    replies = gcs.request(OP["BURSTREADFILE"], size=0)
    assert replies[0].size == DATA_LEN
    assert b"".join(r.data for r in replies) == param_pck.pack(params.in_force(), False)


def test_read_file_reads_from_its_offset_and_nak_eof_past_the_end(
    gcs: Station, params: ParamServer
) -> None:
    content = param_pck.pack(params.in_force(), False)
    gcs.open()
    reply = gcs.one(OP["READFILE"], size=10, offset=5)
    assert (reply.opcode, reply.offset, reply.data) == (ACK, 5, content[5:15])
    tail = gcs.one(OP["READFILE"], size=DATA_LEN, offset=len(content) - 3)
    assert tail.data == content[-3:], "a short read says how much it read"
    for offset in (len(content), len(content) + 1, 2**32 - 1):
        past = gcs.one(OP["READFILE"], size=10, offset=offset)
        assert past.error == ERR["EOF"] and past.offset == offset
        assert gcs.one(OP["BURSTREADFILE"], size=10, offset=offset).error == ERR["EOF"]


def test_sizes_the_payload_cannot_hold_and_empty_reads_are_invalid(gcs: Station) -> None:
    gcs.open()
    assert gcs.one(OP["READFILE"], size=0).error == ERR["INVALIDDATASIZE"]
    for opcode in (OP["READFILE"], OP["BURSTREADFILE"], OP["OPENFILERO"], OP["NONE"]):
        assert gcs.one(opcode, size=DATA_LEN + 1).error == ERR["INVALIDDATASIZE"]


def test_reads_need_the_askers_own_open_session(server: FtpServer) -> None:
    gcs, other = Station(server), Station(server, peer="other")
    same_address_other_ids = Station(server, ids=(254, 190))
    assert gcs.open(session=3).opcode == ACK
    for station, session in ((gcs, 4), (other, 3), (same_address_other_ids, 3)):
        for opcode in (OP["READFILE"], OP["BURSTREADFILE"]):
            reply = station.one(opcode, session=session, size=10)
            assert reply.error == ERR["INVALIDSESSION"], (station.peer, session)
    assert gcs.one(OP["READFILE"], session=3, size=10).opcode == ACK


def test_terminate_closes_one_session_and_reset_all_of_the_senders(server: FtpServer) -> None:
    gcs, other = Station(server), Station(server, peer="other")
    for session in (1, 2, 3):
        gcs.open(session=session)
    other.open(session=1)
    reply = gcs.one(OP["TERMINATESESSION"], session=1)
    assert (reply.opcode, reply.session, reply.req_opcode) == (ACK, 1, OP["TERMINATESESSION"])
    assert gcs.one(OP["READFILE"], session=1, size=1).error == ERR["INVALIDSESSION"]
    assert gcs.one(OP["TERMINATESESSION"], session=1).error == ERR["INVALIDSESSION"]
    assert gcs.one(OP["RESETSESSION"], session=0).opcode == ACK
    for session in (2, 3):
        assert gcs.one(OP["READFILE"], session=session, size=1).error == ERR["INVALIDSESSION"]
    assert other.one(OP["READFILE"], session=1, size=1).opcode == ACK, "not another's sessions"
    assert server.open_sessions == 1


def test_one_file_per_session(gcs: Station) -> None:
    assert gcs.open(session=5).opcode == ACK
    assert gcs.open(session=5).error == ERR["FAIL"]


def test_a_path_that_is_not_a_file_here_is_not_found(gcs: Station) -> None:
    for path in ("@PARAM/other.pck", "@PARAM", "/", "logs/run.csv", "@PARAM/param.pck/x"):
        assert gcs.open(path).error == ERR["FILENOTFOUND"], path
    assert gcs.one(OP["OPENFILERO"], "@PARAM/päram".encode()).error == ERR["FILENOTFOUND"]
    empty = gcs.one(OP["OPENFILERO"], b"", size=0)
    assert empty.error == ERR["INVALIDDATASIZE"]
    inner_nul = gcs.one(OP["OPENFILERO"], b"@PARAM\0param.pck")
    assert inner_nul.error == ERR["INVALIDDATASIZE"]
    assert gcs.server.open_sessions == 0


def test_an_option_other_than_withdefaults_fails_with_einval(gcs: Station) -> None:
    for path in (f"{PARAMS}?start=3", f"{PARAMS}?withdefaults=2", f"{PARAMS}?count=1"):
        reply = gcs.open(path)
        assert (reply.error, reply.data[1]) == (ERR["FAILERRNO"], EINVAL), path
    assert gcs.open(f"{PARAMS}?withdefaults=0").opcode == ACK


def test_sessions_are_bounded_and_an_idle_one_gives_way(server: FtpServer) -> None:
    stations = [Station(server, peer=f"gcs{i}") for i in range(MAX_SESSIONS + 1)]
    for station in stations[:MAX_SESSIONS]:
        assert station.open().opcode == ACK
    late = stations[-1]
    assert late.open().error == ERR["NOSESSIONSAVAILABLE"]
    for station in stations[1:MAX_SESSIONS]:
        station.now_s = SESSION_IDLE_S
        assert station.one(OP["READFILE"], size=1).opcode == ACK  # busy, not idle
    late.now_s = SESSION_IDLE_S + 0.001
    assert late.open().opcode == ACK, "the session idle longest made room"
    first = stations[0]
    first.now_s = late.now_s
    assert first.one(OP["READFILE"], size=1).error == ERR["INVALIDSESSION"]


def test_an_abandoned_session_is_closed(server: FtpServer) -> None:
    gcs = Station(server)
    gcs.open()
    gcs.now_s = SESSION_EXPIRY_S + 0.001
    assert gcs.one(OP["NONE"]).opcode == ACK
    assert server.open_sessions == 0


# ---- the other operations ------------------------------------------------------------------
def test_listing_the_tree(gcs: Station, params: ParamServer) -> None:
    root = gcs.one(OP["LISTDIRECTORY"], b"/")
    assert (root.opcode, root.data) == (ACK, b"D@PARAM\0")
    assert gcs.one(OP["LISTDIRECTORY"], b"").error == ERR["INVALIDDATASIZE"]
    size = len(param_pck.pack(params.in_force(), False))
    for path in (b"@PARAM", b"/@PARAM/", b"@PARAM/"):
        listing = gcs.one(OP["LISTDIRECTORY"], path)
        assert listing.data == f"Fparam.pck\t{size}\0".encode(), path
    end = gcs.one(OP["LISTDIRECTORY"], b"@PARAM", offset=1)
    assert (end.error, end.offset) == (ERR["EOF"], 1)
    assert gcs.one(OP["LISTDIRECTORY"], b"/logs").error == ERR["FILENOTFOUND"]


def crc32_ardupilot(data: bytes) -> int:
    """ArduPilot's crc_crc32 from a zero seed, bit by bit (what MAVProxy's crclocal mirrors)."""
    crc = 0
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ (0xEDB88320 if crc & 1 else 0)
    return crc


def test_crc_of_the_parameter_file(gcs: Station, params: ParamServer) -> None:
    reply = gcs.one(OP["CALCFILECRC"], PARAMS.encode())
    content = param_pck.pack(params.in_force(), False)
    assert (reply.opcode, reply.size) == (ACK, 4)
    assert struct.unpack("<I", reply.data)[0] == crc32_ardupilot(content)
    assert gcs.one(OP["CALCFILECRC"], b"@PARAM/x").error == ERR["FILENOTFOUND"]


def test_none_is_acknowledged(gcs: Station) -> None:
    reply = gcs.one(OP["NONE"], seq=65535)
    assert (reply.opcode, reply.seq, reply.req_opcode) == (ACK, 0, OP["NONE"])


@pytest.mark.parametrize("name", WRITES)
def test_every_write_is_refused_the_tree_is_read_only(gcs: Station, name: str) -> None:
    reply = gcs.one(OP[name], PARAMS.encode())
    assert (reply.error, reply.req_opcode) == (ERR["FILEPROTECTED"], OP[name])


@pytest.mark.parametrize("opcode", [16, 17, 100, 127, 130, 255])
def test_an_unknown_opcode_is_nak_unknown_command(gcs: Station, opcode: int) -> None:
    reply = gcs.one(opcode, b"/")
    assert (reply.error, reply.req_opcode, reply.size) == (ERR["UNKNOWNCOMMAND"], opcode, 1)


def test_an_ack_or_nak_sent_to_the_vehicle_is_not_answered(gcs: Station) -> None:
    assert gcs.request(ACK) == [] and gcs.request(NAK, b"\x01") == []


def test_a_repeated_request_gets_the_same_replies_not_a_second_execution(gcs: Station) -> None:
    first = gcs.open(session=9)
    again = gcs.one(OP["OPENFILERO"], PARAMS.encode(), session=9, seq=gcs.seq)
    assert again == first, "the open's ACK again, not Fail for an open session"
    burst = gcs.request(OP["BURSTREADFILE"], session=9, size=DATA_LEN)
    assert gcs.request(OP["BURSTREADFILE"], session=9, size=DATA_LEN, seq=gcs.seq) == burst
    assert gcs.open(session=9).error == ERR["FAIL"], "a new sequence number is a new request"


def test_a_request_repeated_after_the_session_expired_is_a_new_one(gcs: Station) -> None:
    first = gcs.open(session=9)
    gcs.now_s = SESSION_EXPIRY_S + 0.001  # the session and its last reply are forgotten
    again = gcs.one(OP["OPENFILERO"], PARAMS.encode(), session=9, seq=gcs.seq)  # same bytes
    assert again == first and gcs.server.open_sessions == 1, "opened again, not replayed"


def test_replies_come_out_of_one_budget_for_every_peer(server: FtpServer) -> None:
    stations = [Station(server, peer=f"gcs{i}") for i in range(int(REPLY_BURST) + 1)]
    for station in stations[:-1]:
        assert station.one(OP["NONE"]).opcode == ACK
    assert stations[-1].request(OP["NONE"]) == [], "dropped as if lost: the client asks again"
    stations[-1].now_s = 1.0 / REPLIES_PER_S
    assert stations[-1].one(OP["NONE"]).opcode == ACK
    gcs = stations[0]
    gcs.now_s = stations[-1].now_s + 3.0 / REPLIES_PER_S
    gcs.open()
    short = gcs.request(OP["BURSTREADFILE"], size=1)
    assert len(short) == 2 and short[-1].burst_complete == 1, "the burst ends where it must"
