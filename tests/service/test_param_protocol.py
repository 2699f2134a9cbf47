"""The parameter protocol on the vehicle: changes that compose, echoes of what is in force and
persisted, and the replies to reads and lists.

The sans-IO server first, then the real daemon and lockstep SITL over UDP.
"""

from __future__ import annotations

import contextlib
import json
import shutil
import signal
import subprocess
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from autopilot.config import VehicleConfig
from autopilot.core.vehicle.params import ParamTable
from autopilot.mavlink.dialect import delphin as mavlink2
from autopilot.mavlink.param_server import (
    LIST_INTERVAL_S,
    LIST_VALUES_PER_S,
    MAX_PENDING_LISTS,
    Batch,
    ParamServer,
    Proposal,
    Refusal,
)
from autopilot.service.stores import ParamStore, SigningStore
from tests.support.flight import Flight, Station, flight
from tests.support.tlogs import tlog_records

BURST = {
    "MPC_NP": 70.0,
    "MPC_NC": 10.0,
    "MPC_RW": 0.75,
    "MPC_RO": 40.0,
    "MPC_WDEPTH": 1.5,
    "MPC_WPITCH": 0.5,
    "MPC_MAXITER": 3000.0,
    "LIM_UMIN_F": 0.5,
    "LIM_UMIN_R": 0.625,
    "LIM_UMAX_F": 9.0,
    "LIM_UMAX_R": 9.5,
    "LIM_DUMIN_F": -1.5,
    "LIM_DUMIN_R": -1.75,
    "LIM_DUMAX_F": 1.5,
    "LIM_DUMAX_R": 1.75,
    "FS_SENS_TOUT": 0.75,
    "FS_GCS_ACTION": 1.0,
    "FS_GCS_TOUT": 7.0,
    "FS_SOLVER_MAX": 4.0,
    "FS_SAT_TOUT": 12.0,
}
"""Twenty parameters, each off its default, valid together, exact in float32."""
ECHO_TIMEOUT_S = 30.0
PARAM_FILE = "params.json"
PARAM_VALUE_ID = mavlink2.MAVLINK_MSG_ID_PARAM_VALUE
TLOG_STAMP_TOL_S = 0.01
"""The tlog stamps each frame when it is written, a little after it was made."""


def float32(value: float) -> float:
    return float(np.float32(value))


# ---- the server alone ----------------------------------------------------------------------
@pytest.fixture
def server(config: VehicleConfig) -> ParamServer:
    table = ParamTable(config)
    return ParamServer(table, table.defaults())


def propose(server: ParamServer, name: str, value: float) -> Proposal:
    outcome = server.propose(name, value)
    assert isinstance(outcome, Proposal), outcome
    server.accept(outcome)
    return outcome


def test_pending_changes_compose_and_one_batch_carries_them_all(server: ParamServer) -> None:
    before = dict(server.values)
    propose(server, "MPC_NP", 70.0)
    propose(server, "FS_GCS_ACTION", 1.0)
    propose(server, "FS_GCS_TOUT", before["FS_GCS_TOUT"])  # a no-op after real changes
    assert server.values == before, "nothing in force before it is applied"
    batch = server.take_batch()
    assert batch is not None and server.take_batch() is None
    assert batch.values == {**before, "MPC_NP": 70.0, "FS_GCS_ACTION": 1.0}
    assert batch.names == ("MPC_NP", "FS_GCS_ACTION", "FS_GCS_TOUT")
    echoed = {str(m.param_id): float(m.param_value) for m in server.commit(batch)}
    assert echoed == {"MPC_NP": 70.0, "FS_GCS_ACTION": 1.0, "FS_GCS_TOUT": before["FS_GCS_TOUT"]}
    assert server.values == batch.values


def test_a_change_proposed_while_a_batch_is_applied_builds_on_it(server: ParamServer) -> None:
    propose(server, "MPC_NP", 70.0)
    first = server.take_batch()
    assert first is not None
    propose(server, "MPC_NC", 12.0)
    server.commit(first)
    second = server.take_batch()
    assert second is not None and second.values["MPC_NP"] == 70.0
    server.commit(second)
    assert (server.values["MPC_NP"], server.values["MPC_NC"]) == (70.0, 12.0)


def test_a_check_is_made_against_the_pending_values(server: ParamServer) -> None:
    propose(server, "MPC_NP", 20.0)
    refusal = server.propose("MPC_NC", 25.0)  # fine against Np 60 in force, not against 20
    assert isinstance(refusal, Refusal) and "exceeds prediction horizon Np=20" in refusal.reason
    assert float(refusal.reply.param_value) == server.values["MPC_NC"], "the value in force"


def test_an_abandoned_batch_echoes_what_is_in_force_and_later_changes_are_rebased(
    server: ParamServer,
) -> None:
    before = dict(server.values)
    propose(server, "MPC_NP", 20.0)
    batch = server.take_batch()
    assert isinstance(batch, Batch)
    propose(server, "MPC_NC", 15.0)  # valid on Np 20 … and on the Np 60 left in force
    propose(server, "MPC_RW", 2.0)
    echoed, refused = server.abandon(batch)
    assert [(str(m.param_id), float(m.param_value)) for m in echoed] == [
        ("MPC_NP", before["MPC_NP"])
    ]
    assert refused == []
    rebased = server.take_batch()
    assert rebased is not None
    assert rebased.values == {**before, "MPC_NC": 15.0, "MPC_RW": 2.0}


def test_a_pending_change_that_no_longer_fits_is_refused_when_rebased(server: ParamServer) -> None:
    before = dict(server.values)
    propose(server, "LIM_UMAX_F", 15.0)
    batch = server.take_batch()
    assert batch is not None
    propose(server, "LIM_UMIN_F", 12.0)  # below the pending u_max 15, above the 10 in force
    echoed, refused = server.abandon(batch)
    assert [str(m.param_id) for m in echoed] == ["LIM_UMAX_F"]
    assert [(str(r.reply.param_id), float(r.reply.param_value)) for r in refused] == [
        ("LIM_UMIN_F", before["LIM_UMIN_F"])
    ]
    assert "u_min 12 N exceeds u_max 10 N" in refused[0].reason
    assert server.take_batch() is None


def test_list_requests_coalesce_one_list_per_peer_per_interval(server: ParamServer) -> None:
    count = len(server.names)
    assert server.request_list("gcs", 0.0)
    first = server.list_values(0.0)
    assert [m.param_index for _, m in first] == list(range(count)), (
        "an idle vehicle answers at once"
    )
    for _ in range(20):  # packed or repeated: one more list, after the interval
        assert server.request_list("gcs", 0.01)
    assert server.list_values(LIST_INTERVAL_S - 0.01) == []
    again = server.list_values(LIST_INTERVAL_S + 0.5)
    assert [m.param_index for _, m in again] == list(range(count))
    assert server.list_values(10.0) == []


def test_lists_for_many_peers_share_one_rate(server: ParamServer) -> None:
    for peer in range(MAX_PENDING_LISTS + 5):
        server.request_list(peer, 0.0)
    sent = 0
    t = 0.0
    # Long enough for every pending list at the shared rate, with 2 s to spare.
    duration_s = MAX_PENDING_LISTS * len(server.names) / LIST_VALUES_PER_S + 2.0
    while t < duration_s:
        sent += len(server.list_values(t))
        t += 0.02
    assert sent <= len(server.names) + LIST_VALUES_PER_S * duration_s, "bounded whatever asks"
    assert sent >= MAX_PENDING_LISTS * len(server.names), "and every pending list is served"


def test_stale_temporaries_of_an_interrupted_save_are_removed_at_start(
    config: VehicleConfig, tmp_path: Path
) -> None:
    stale = [tmp_path / ".params.json.k2j3l4.tmp", tmp_path / ".signing-timestamps.json.x1.tmp"]
    for path in stale:
        path.write_text("{half a fi")
    unrelated = tmp_path / "notes.tmp"
    unrelated.write_text("kept")
    ParamStore(tmp_path).load(ParamTable(config))
    SigningStore(tmp_path)
    assert not stale[0].exists(), "the parameter store's own leftovers are removed"
    assert not stale[1].exists(), "and the signing store's"
    assert unrelated.exists()


# ---- the real daemon -------------------------------------------------------------------------
def collect_echoes(f: Flight, wanted: dict[str, float]) -> dict[str, float]:
    """PARAM_VALUEs until every wanted parameter was last echoed with its wanted value."""
    last: dict[str, float] = {}
    done = lambda: all(last.get(n) == float32(v) for n, v in wanted.items())  # noqa: E731
    deadline_s = ECHO_TIMEOUT_S
    while not done():
        msg = f.gcs.wait("PARAM_VALUE", deadline_s)
        assert msg is not None, f"echoes {last}, wanted {wanted}; log:\n{f.daemon.log()}"
        last[str(msg.param_id)] = float(msg.param_value)
    return last


def send_sets(f: Flight, values: dict[str, float]) -> None:
    for name, value in values.items():  # back to back: 0 ms apart
        f.gcs.mav.param_set_send(
            f.gcs.target_system,
            f.gcs.target_component,
            name.encode("ascii"),
            value,
            mavlink2.MAV_PARAM_TYPE_REAL32,
        )


def persisted(tmp_path: Path) -> dict[str, float]:
    return dict(json.loads((tmp_path / "state" / PARAM_FILE).read_text()))


def in_force(f: Flight, names: dict[str, float]) -> dict[str, float]:
    got = f.gcs.params()
    return {n: got[n] for n in names}


def test_twenty_param_sets_0_ms_apart_are_all_in_force_echoed_and_persisted_after_sigkill(
    tmp_path: Path,
) -> None:
    wanted = {n: float32(v) for n, v in BURST.items()}
    with flight(tmp_path) as f:
        send_sets(f, BURST)
        collect_echoes(f, BURST)
        assert in_force(f, BURST) == wanted
        assert {n: float32(v) for n, v in persisted(tmp_path).items() if n in BURST} == wanted
        f.daemon.stop(signal.SIGKILL)
        f.sitl.stop()
    with flight(tmp_path) as f:
        assert in_force(f, BURST) == wanted, "after a SIGKILL restart too"
        f.stop()
    assert "Traceback" not in f.daemon.log()


def test_a_no_op_param_set_right_after_a_change_keeps_the_change(tmp_path: Path) -> None:
    with flight(tmp_path) as f:
        default_tout = f.gcs.params()["FS_GCS_TOUT"]
        sets = {"FS_GCS_ACTION": 1.0, "FS_GCS_TOUT": default_tout, "MPC_NC": 12.0}
        send_sets(f, sets)
        collect_echoes(f, sets)
        assert in_force(f, sets) == sets
        f.stop()


def test_a_refused_param_set_is_echoed_to_every_ground_station(tmp_path: Path) -> None:
    with flight(tmp_path) as f:
        other = Station(f)
        other.heartbeat()
        assert other.wait("HEARTBEAT", 10.0) is not None, "the second station is served"
        before = f.gcs.params()["MPC_NP"]
        other.heartbeat()  # still there: a station heard from in the last 5 s gets broadcasts
        assert f.gcs.set_param("MPC_NP", 1e9) == before, "refused: the old value comes back"
        echo = other.wait("PARAM_VALUE", 10.0, lambda m: m.param_id == "MPC_NP")
        assert echo is not None and float(echo.param_value) == before, "broadcast, as the spec says"
        other.close()
        f.stop()


def test_an_unknown_or_out_of_range_read_is_answered_with_a_statustext(tmp_path: Path) -> None:
    with flight(tmp_path) as f:
        count = len(f.gcs.params())
        for param_id, index, words in (
            ("NO_SUCH_PARAM", -1, "no parameter NO_SUCH_PARAM"),
            ("", count, f"no parameter index {count}"),
            ("", 32767, "no parameter index 32767"),
        ):
            f.gcs.mav.param_request_read_send(
                f.gcs.target_system, f.gcs.target_component, param_id.encode("ascii"), index
            )
            f.wait_text(words, 10.0)
        f.stop()


def test_twenty_list_requests_get_one_list_now_and_one_a_second_later(
    tmp_path: Path,
) -> None:
    """The amplifier bounded: a peer gets one list per second, however the requests come."""
    with flight(tmp_path) as f:
        request = mavlink2.MAVLink_param_request_list_message(1, 1)
        for _ in range(20):  # 0 ms apart; packed into one datagram they would cost the same
            f.gcs.conn.write(bytes(request.pack(f.gcs.mav)))
        heard: list[int] = []
        count = None
        while count is None or len(heard) < 2 * count:
            msg = f.gcs.wait("PARAM_VALUE", 10.0)
            assert msg is not None, f"{len(heard)} values; log:\n{f.daemon.log()}"
            heard.append(int(msg.param_index))
            count = int(msg.param_count)
        assert sorted(heard) == sorted(2 * list(range(count)))
        f.stop()
    sent = [
        t
        for t, frame in tlog_records(f.tlog())
        if frame[0] == 0xFD
        and int.from_bytes(frame[7:10], "little") == PARAM_VALUE_ID
        and frame[5:7] == bytes([1, 1])
    ]
    assert len(sent) == 2 * count, "two lists in all, not twenty"
    assert sent[count] - sent[count - 1] >= LIST_INTERVAL_S - TLOG_STAMP_TOL_S


@contextlib.contextmanager
def read_only(directory: Path) -> Iterator[None]:
    """The directory made unwritable for the daemon: mode 555, or immutable when run as root."""
    directory.chmod(0o555)
    probe = directory / ".probe"
    chattr = shutil.which("chattr")
    immutable = False
    try:
        try:
            probe.write_text("")
        except OSError:
            pass
        else:
            probe.unlink()
            made = chattr and subprocess.run(
                [chattr, "+i", directory], capture_output=True, check=False
            )
            immutable = bool(made) and made.returncode == 0
            if not immutable:
                pytest.skip("cannot make a directory unwritable here (root, no chattr)")
        yield
    finally:
        if immutable:
            subprocess.run([str(chattr), "-i", directory], capture_output=True, check=True)
        directory.chmod(0o755)


def test_on_a_read_only_state_directory_a_change_is_refused_not_confirmed(tmp_path: Path) -> None:
    with flight(tmp_path) as f:
        before = f.gcs.params()["MPC_RW"]
        with read_only(tmp_path / "state"):
            assert f.gcs.set_param("MPC_RW", 3.0) == before, "never confirmed unless persisted"
            text = f.wait_text("not saved", 10.0)
            assert "MPC_RW" in text
            assert f.gcs.params()["MPC_RW"] == before, "and not in force either"
        assert f.gcs.set_param("MPC_RW", 3.0) == 3.0, "once writable again it is saved"
        f.stop()
    assert persisted(tmp_path)["MPC_RW"] == 3.0
