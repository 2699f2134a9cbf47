"""MAVLink 2 signing on ground-station links: the verifier alone, then the real daemon.

End to end, a pymavlink ground station holding the key (``setup_signing``) flies against the
daemon and the lockstep SITL, and a second socket plays the attacker: unsigned, wrongly keyed,
forged far-future and replayed frames. Each attacker frame goes first and a genuine signed
command after it over the same daemon socket, so when the genuine answer is in, the attacker's
frame has already been judged: no waiting for a silence.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from autopilot.errors import LinkError
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.signing import (
    MAX_STREAMS,
    NEW_STREAM_WINDOW,
    TIMESTAMP_MAX,
    UNITS_PER_S,
    SigningState,
    Verdict,
    signature_of,
    strip_signature,
)
from autopilot.service.stores import KEY_FILE, TIMESTAMP_FILE, SigningStore, load_key, write_key
from autopilot_tools.ground.missionfile import load_mission
from tests.support import CONFIG_PATH, ROOT
from tests.support.flight import Flight, Station, flight
from tests.support.signing import (
    GCS_ID,
    GCS_LINK_ID,
    KEY,
    arm_message,
    now_stamp,
    signed_frame,
    unsigned_frame,
)

WRONG_KEY = bytes(range(1, 33))
TANK_TEST = ROOT / "configs" / "missions" / "tank_test.yaml"
SIGNED = ("--gcs-signing", "required")
PERSIST_TIMEOUT_S = 20.0
"""Longer than the daemon's 5 s save period, with room for a loaded machine."""
LAGGING_ID = (250, 190)
LAGGING_LINK_ID = 9
LAG_START_MARGIN = 2 * UNITS_PER_S
"""The lagging station starts this much inside the new-stream minute (58 s behind)."""
LAG_PAST = UNITS_PER_S
"""How far past a minute behind the vehicle's saved timestamp must be before it is tested."""
HEARD_EVERY_S = 0.5
ANSWER_TIMEOUT_S = 5.0


# ---- the verifier ------------------------------------------------------------------------
def test_good_signature_accepted_then_its_replay_refused() -> None:
    state = SigningState(KEY, timestamp=now_stamp())
    frame = signed_frame(arm_message(), KEY, now_stamp())
    assert state.verify(frame, 76) is Verdict.ACCEPTED
    assert state.verify(frame, 76) is Verdict.REPLAYED
    newer = signed_frame(arm_message(), KEY, now_stamp() + 10)
    assert state.verify(newer, 76) is Verdict.ACCEPTED


def test_unsigned_wrong_key_and_stale_new_streams_refused() -> None:
    state = SigningState(KEY, timestamp=now_stamp())
    assert state.verify(unsigned_frame(arm_message()), 76) is Verdict.UNSIGNED
    radio = mavlink2.MAVLink_radio_status_message(200, 190, 90, 80, 30, 0, 0)
    assert state.verify(unsigned_frame(radio), radio.id) is Verdict.UNSIGNED_ALLOWED
    assert state.verify(signed_frame(arm_message(), WRONG_KEY, now_stamp()), 76) is (
        Verdict.BAD_SIGNATURE
    )
    old = now_stamp() - NEW_STREAM_WINDOW - 1000
    assert state.verify(signed_frame(arm_message(), KEY, old), 76) is Verdict.STALE
    assert state.streams == {}, "nothing refused leaves a stream behind"


def test_a_forged_far_future_frame_does_not_lock_the_stream_out() -> None:
    state = SigningState(KEY, timestamp=now_stamp())
    forged = bytearray(signed_frame(arm_message(), KEY, TIMESTAMP_MAX - 1))
    forged[-1] ^= 0xFF  # no key: the signature is garbage, the timestamp says year 2104
    assert state.verify(forged, 76) is Verdict.BAD_SIGNATURE
    assert state.timestamp < TIMESTAMP_MAX - 1 and state.streams == {}
    genuine = signed_frame(arm_message(), KEY, now_stamp())
    assert state.verify(genuine, 76) is Verdict.ACCEPTED


def test_pymavlinks_own_check_is_locked_out_by_that_frame() -> None:
    """Why the daemon does not use pymavlink's check_signature: the flaw, pinned."""
    receiver = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    receiver.signing.secret_key = KEY
    receiver.signing.timestamp = now_stamp()
    forged = bytearray(signed_frame(arm_message(), KEY, TIMESTAMP_MAX - 1))
    forged[-1] ^= 0xFF
    with pytest.raises(mavlink2.MAVError):
        receiver.decode(bytearray(forged))
    genuine = bytearray(signed_frame(arm_message(), KEY, now_stamp()))
    try:
        receiver.decode(genuine)
    except mavlink2.MAVError:
        return  # locked out, as documented in autopilot/mavlink/signing.py
    pytest.skip("this pymavlink no longer records a timestamp before checking the signature")


def test_a_full_stream_table_makes_room_for_a_new_key_holder_without_a_replay() -> None:
    state = SigningState(KEY, timestamp=now_stamp())
    start = now_stamp()
    first = [signed_frame(arm_message(), KEY, start + i, source=(100 + i, 1)) for i in range(64)]
    for frame in first:
        assert state.verify(frame, 76) is Verdict.ACCEPTED
    assert len(state.streams) == MAX_STREAMS
    newcomer = signed_frame(arm_message(), KEY, now_stamp() + 100, source=(250, 190))
    assert state.verify(newcomer, 76) is Verdict.ACCEPTED, "a full table locks no one out"
    assert len(state.streams) == MAX_STREAMS
    assert (GCS_LINK_ID, 100, 1) not in state.streams, "the stream heard longest ago made room"
    assert state.verify(first[0], 76) is not Verdict.ACCEPTED, "its frames are not new again"
    again = signed_frame(arm_message(), KEY, now_stamp() + 200, source=(100, 1))
    assert state.verify(again, 76) is Verdict.ACCEPTED, "the evicted station itself carries on"


def test_a_live_stream_lagging_the_local_timestamp_is_never_forgotten(tmp_path: Path) -> None:
    """The spec's one-minute rule is for new streams: a key holder that does not adopt the
    vehicle's timestamps goes on however far behind it falls, across a save and a restart."""
    write_key(tmp_path / KEY_FILE, KEY)
    store = SigningStore(tmp_path)
    state = store.load(time.time())
    start = now_stamp() - NEW_STREAM_WINDOW // 2
    lagging = [signed_frame(arm_message(), KEY, start + i, source=(9, 9)) for i in range(4)]
    assert state.verify(lagging[0], 76) is Verdict.ACCEPTED
    state.timestamp += 10 * NEW_STREAM_WINDOW  # ten minutes on: another key holder ahead
    assert state.verify(lagging[1], 76) is Verdict.ACCEPTED, "live: obeyed however far behind"
    store.save(state)
    again = store.load(time.time())
    assert again.streams == {(GCS_LINK_ID, 9, 9): start + 1}
    assert again.verify(lagging[1], 76) is Verdict.REPLAYED, "its frames stay old"
    assert again.verify(lagging[2], 76) is Verdict.ACCEPTED, "and it carries on after a restart"
    stranger = signed_frame(arm_message(), KEY, start + 3, source=(10, 10))
    assert again.verify(stranger, 76) is Verdict.STALE, "a new stream that far behind is not"


def test_outgoing_timestamps_increase_and_follow_the_clock() -> None:
    state = SigningState(KEY, timestamp=0)
    first = state.next_timestamp(time.time())
    assert abs(first - now_stamp()) < NEW_STREAM_WINDOW
    assert state.next_timestamp(time.time() - 3600) == first + 1


def test_stripped_frames_parse_as_unsigned_with_the_same_fields() -> None:
    msg = arm_message()
    frame = signed_frame(msg, KEY, now_stamp())
    stripped = strip_signature(frame)
    assert len(stripped) == len(frame) - 13
    decoded = mavlink2.MAVLink(None).decode(bytearray(stripped))
    assert decoded.to_dict() == msg.to_dict()
    assert signature_of(KEY, frame) == frame[-6:]


def test_timestamps_persist_and_start_no_earlier_than_stored(tmp_path: Path) -> None:
    write_key(tmp_path / KEY_FILE, KEY)
    store = SigningStore(tmp_path)
    state = store.load(time.time())
    future = now_stamp() + 100 * NEW_STREAM_WINDOW
    assert state.verify(signed_frame(arm_message(), KEY, future), 76) is Verdict.ACCEPTED
    store.save(state)
    again = store.load(time.time())
    assert again.timestamp >= future, "the stored timestamp, not the clock"
    assert again.streams == {(GCS_LINK_ID, *GCS_ID): future}


def test_key_file_forms_and_permissions(tmp_path: Path) -> None:
    path = tmp_path / KEY_FILE
    write_key(path, KEY)
    assert load_key(path) == KEY
    path.write_bytes(KEY)
    assert load_key(path) == KEY
    path.chmod(0o644)
    with pytest.raises(LinkError, match="chmod 600"):
        load_key(path)
    path.chmod(0o600)
    path.write_text("not a key\n")
    with pytest.raises(LinkError, match="64 hex digits") as caught:
        load_key(path)
    assert "not a key" not in str(caught.value)


def test_required_signing_without_a_key_stops_before_any_link_opens(tmp_path: Path) -> None:
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "autopilot",
            "--config",
            str(CONFIG_PATH),
            "--state-dir",
            str(tmp_path),
            "--gcs-signing",
            "required",
        ],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
        check=False,
    )
    assert proc.returncode == 2
    assert str(tmp_path / KEY_FILE) in proc.stderr and "Traceback" not in proc.stderr


# ---- the real daemon ---------------------------------------------------------------------
class Attacker:
    """A second socket sending raw frames to the daemon's ground-station port."""

    def __init__(self, f: Flight) -> None:
        (address,) = f.gcs.conn.clients
        self.daemon = (address[0], int(address[1]))
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)

    def send(self, frame: bytes) -> None:
        self.sock.sendto(frame, self.daemon)

    def heard(self) -> set[str]:
        decoder = mavlink2.MAVLink(None)
        kinds: set[str] = set()
        while True:
            try:
                data, _ = self.sock.recvfrom(65536)
            except BlockingIOError:
                return kinds
            kinds |= {m.get_type() for m in decoder.parse_buffer(data) or []}

    def close(self) -> None:
        self.sock.close()


def _keyed(tmp_path: Path) -> None:
    write_key(tmp_path / "state" / KEY_FILE, KEY)


def _sign_gcs(f: Flight) -> None:
    f.gcs.setup_signing(KEY, link_id=GCS_LINK_ID)


def _answered_after(f: Flight) -> None:
    """A genuine signed command after the attacker's frames: once acknowledged, they were judged."""
    assert f.gcs.command(mavlink2.MAV_CMD_NAV_LAND) == mavlink2.MAV_RESULT_UNSUPPORTED


def test_signed_accepted_unsigned_and_wrong_key_refused(tmp_path: Path) -> None:
    _keyed(tmp_path)
    items = load_mission(TANK_TEST)
    with flight(tmp_path, daemon_extra=SIGNED) as f:
        _sign_gcs(f)
        gcs = f.gcs
        assert gcs.upload(items) == mavlink2.MAV_MISSION_ACCEPTED
        assert gcs.set_param("FS_GCS_TOUT", 7.0) == 7.0
        params = gcs.params()
        attacker = Attacker(f)
        clear = mavlink2.MAVLink_mission_clear_all_message(1, 1, 0)
        param = mavlink2.MAVLink_param_set_message(1, 1, b"FS_GCS_TOUT", 99.0, 9)
        listing = mavlink2.MAVLink_param_request_list_message(1, 1)
        for msg in (arm_message(), clear, param, listing):
            attacker.send(unsigned_frame(msg, (254, 1)))
            attacker.send(signed_frame(msg, WRONG_KEY, now_stamp(), link_id=3, source=(254, 1)))
        _answered_after(f)
        assert attacker.heard().isdisjoint({"COMMAND_ACK", "MISSION_ACK", "PARAM_VALUE"})
        assert gcs.download() == items and gcs.params() == params
        hb = f.wait_status(mavlink2.MAV_STATE_STANDBY)
        assert not hb.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
        assert gcs.arm(True) == mavlink2.MAV_RESULT_ACCEPTED, "the signed ground station still can"
        assert gcs.arm(False) == mavlink2.MAV_RESULT_ACCEPTED
        attacker.close()
        f.stop()
    log = f.daemon.log()
    assert "refusing unsigned frames" in log and "refusing bad signature frames" in log
    assert KEY.hex() not in log and "Traceback" not in log


def test_forged_far_future_frame_does_not_lock_the_ground_station_out(tmp_path: Path) -> None:
    _keyed(tmp_path)
    with flight(tmp_path, daemon_extra=SIGNED) as f:
        _sign_gcs(f)
        attacker = Attacker(f)
        forged = bytearray(signed_frame(arm_message(), KEY, TIMESTAMP_MAX - 1))
        forged[-6:] = os.urandom(6)  # the genuine stream's (link, system, component), no key
        attacker.send(bytes(forged))
        _answered_after(f)
        assert f.gcs.arm(True) == mavlink2.MAV_RESULT_ACCEPTED
        assert f.gcs.arm(False) == mavlink2.MAV_RESULT_ACCEPTED
        attacker.close()
        f.stop()
    stored = json.loads((tmp_path / "state" / TIMESTAMP_FILE).read_text())
    assert stored["timestamp"] < TIMESTAMP_MAX - 1, "the forged timestamp was never adopted"


def _stream_saved(tmp_path: Path, stamp: int) -> bool:
    try:
        stored = json.loads((tmp_path / "state" / TIMESTAMP_FILE).read_text())
    except (OSError, ValueError):
        return False
    return [GCS_LINK_ID, *GCS_ID, stamp] in stored["streams"] or any(
        s[:3] == [GCS_LINK_ID, *GCS_ID] and s[3] >= stamp for s in stored["streams"]
    )


@pytest.mark.parametrize("stop", ["sigterm", "sigkill"])
def test_a_frame_captured_before_a_restart_is_refused_after_it(tmp_path: Path, stop: str) -> None:
    _keyed(tmp_path)
    request = mavlink2.MAVLink_command_long_message(
        1,
        1,
        mavlink2.MAV_CMD_REQUEST_MESSAGE,
        0,
        float(mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION),
        0,
        0,
        0,
        0,
        0,
        0,
    )
    with flight(tmp_path, daemon_extra=SIGNED) as f:
        _sign_gcs(f)
        captured = bytes(request.pack(f.gcs.mav))  # signed with the ground station's stream
        stamp = int.from_bytes(captured[-12:-6], "little")
        f.gcs.conn.write(captured)
        assert f.gcs.wait("AUTOPILOT_VERSION", 5.0) is not None, "accepted the first time"
        if stop == "sigkill":
            deadline = time.monotonic() + PERSIST_TIMEOUT_S
            while not _stream_saved(tmp_path, stamp) and time.monotonic() < deadline:
                f.gcs.wait("HEARTBEAT", 1.0)  # the save is periodic; wait for it, bounded
            assert _stream_saved(tmp_path, stamp), "timestamps saved while running"
            f.daemon.stop(signal.SIGKILL)
        f.stop() if stop == "sigterm" else f.sitl.stop()
    with flight(tmp_path, daemon_extra=SIGNED) as f:
        _sign_gcs(f)
        heard: list[str] = []
        f.gcs.on_message = lambda m: heard.append(m.get_type())
        f.gcs.conn.write(captured)  # the replay, first
        _answered_after(f)
        assert "AUTOPILOT_VERSION" not in heard, "the replay was refused"
        f.stop()
    assert "refusing timestamp not newer than its stream's frames" in f.daemon.log()


@pytest.mark.parametrize("stop", ["sigterm", "sigkill"])
def test_a_full_stream_table_does_not_lock_out_a_new_keyed_station(
    tmp_path: Path, stop: str
) -> None:
    _keyed(tmp_path)
    with flight(tmp_path, daemon_extra=SIGNED) as f:
        holder = Attacker(f)  # a key holder with many streams: other stations, old and new
        for system_id in range(100, 100 + MAX_STREAMS):
            hb = mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
            holder.send(signed_frame(hb, KEY, now_stamp(), source=(system_id, 190)))
        _sign_gcs(f)
        _answered_after(f)
        if stop == "sigkill":
            deadline = time.monotonic() + PERSIST_TIMEOUT_S
            while not _stream_saved(tmp_path, 0) and time.monotonic() < deadline:
                f.gcs.wait("HEARTBEAT", 1.0)
            f.daemon.stop(signal.SIGKILL)
        f.stop() if stop == "sigterm" else f.sitl.stop()
        holder.close()
    stored = json.loads((tmp_path / "state" / TIMESTAMP_FILE).read_text())
    assert len(stored["streams"]) == MAX_STREAMS, "the table was full when it was saved"
    with flight(tmp_path, daemon_extra=SIGNED) as f:
        f.gcs.setup_signing(KEY, link_id=GCS_LINK_ID + 1)  # a new stream
        _answered_after(f)
        f.stop()


def _stored_timestamps(tmp_path: Path) -> dict[str, Any] | None:
    try:
        stored = json.loads((tmp_path / "state" / TIMESTAMP_FILE).read_text())
    except (OSError, ValueError):
        return None
    return stored if isinstance(stored, dict) else None


def test_a_keyed_station_lagging_more_than_a_minute_is_obeyed_while_it_is_heard(
    tmp_path: Path,
) -> None:
    """A station that signs correctly but does not adopt the vehicle's timestamps (its own
    stay where they started, one more per frame), heard every 0.5 s: it starts 58 s behind the
    vehicle, within the new-stream minute, and falls further behind with every second. Once
    the vehicle has saved its timestamps more than a minute ahead of the station's, the station
    is still obeyed: a live stream is never forgotten for lagging (were it forgotten at that
    save, its next frame would be a new stream more than a minute behind, and refused)."""
    _keyed(tmp_path)
    with flight(tmp_path, daemon_extra=SIGNED) as f:
        _sign_gcs(f)
        station = Station(f, system_id=LAGGING_ID[0])
        stamps = iter(range(now_stamp() - NEW_STREAM_WINDOW + LAG_START_MARGIN, TIMESTAMP_MAX))
        last = 0

        def send(msg: Any) -> None:
            nonlocal last
            last = next(stamps)
            frame = signed_frame(msg, KEY, last, link_id=LAGGING_LINK_ID, source=LAGGING_ID)
            station.sock.sendto(frame, station.daemon)

        heartbeat = mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
        deadline = time.monotonic() + PERSIST_TIMEOUT_S
        while time.monotonic() < deadline:
            send(heartbeat)
            station.wait("HEARTBEAT", HEARD_EVERY_S)  # paces the station, as it hears us
            stored = _stored_timestamps(tmp_path)
            if stored is not None and stored["timestamp"] > last + NEW_STREAM_WINDOW + LAG_PAST:
                break
        else:
            pytest.fail("the vehicle saved no timestamps a minute ahead of the station's")
        send(
            mavlink2.MAVLink_command_long_message(
                1, 1, mavlink2.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0
            )
        )
        ack = station.wait("COMMAND_ACK", ANSWER_TIMEOUT_S)
        assert ack is not None, f"the lagging station was refused; log:\n{f.daemon.log()}"
        assert ack.result == mavlink2.MAV_RESULT_UNSUPPORTED
        streams = {tuple(s[:3]) for s in stored["streams"]}
        assert (LAGGING_LINK_ID, *LAGGING_ID) in streams, "saved as a live stream"
        station.close()
        f.stop()
    assert "new stream more than a minute behind" not in f.daemon.log()


def test_the_ground_station_is_not_locked_out_by_a_forged_frame_in_the_vehicles_name(
    tmp_path: Path,
) -> None:
    """autopilot_tools.ground.gcs checks the vehicle's signatures as the vehicle checks theirs."""
    _keyed(tmp_path)
    with flight(tmp_path, daemon_extra=SIGNED) as f:
        _sign_gcs(f)
        assert f.gcs.wait_heartbeat().get_signed()
        forger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        hb = mavlink2.MAVLink_heartbeat_message(12, 0, 0, 0, 3, 3)
        for link_id in range(4):  # the vehicle's stream on any of its links, no key
            forged = bytearray(signed_frame(hb, KEY, TIMESTAMP_MAX - 1, link_id, (1, 1)))
            forged[-6:] = os.urandom(6)
            forger.sendto(bytes(forged), ("127.0.0.1", f.gcs.port))  # queued before what follows
        assert f.gcs.wait_heartbeat(5.0).get_signed(), "the vehicle is still heard"
        assert f.gcs.command(mavlink2.MAV_CMD_NAV_LAND) == mavlink2.MAV_RESULT_UNSUPPORTED
        forger.close()
        f.stop()


def test_outgoing_frames_are_signed_and_the_tlog_holds_none(tmp_path: Path) -> None:
    _keyed(tmp_path)
    with flight(tmp_path, daemon_extra=SIGNED) as f:
        _sign_gcs(f)
        hb = f.gcs.wait_heartbeat()
        assert hb.get_signed(), "pymavlink checked our signature with the key"
        f.stop()
    data = f.tlog().read_bytes()
    offset = signed = 0
    while offset < len(data):
        frame = data[offset + 8 :]
        length = (12 + frame[1] + (13 if frame[2] & 1 else 0)) if frame[0] == 0xFD else 8 + frame[1]
        signed += frame[0] == 0xFD and frame[2] & 1
        offset += 8 + length
    assert signed == 0, "signatures are removed before frames reach the tlog"
